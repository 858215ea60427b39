"""EigenPlaces (Berton, Trivigno, Caputo, Masone, ICCV 2023): CosPlace's net, viewpoint-robust training."""

from __future__ import annotations

from vprbench.api import LEARNED_OPTIONS, GeMFCMethod, gem_fc_options, input_size, register_method


@register_method
class EigenPlaces(GeMFCMethod):
    """EigenPlaces' GeoLocalizationNet_ from a released ``<Backbone>_<dim>_eigenplaces.pth``.

    The same network as ``cosplace`` (backbone, L2, GeM, FC to ``dim``, L2), trained for viewpoint
    robustness. Default ResNet-50, 2048: ``ResNet50_2048_eigenplaces.pth`` from
    https://github.com/gmberton/EigenPlaces/releases/tag/v1.0 (published: VGG-16 512, ResNet-18
    256/512, ResNet-50 and ResNet-101 128..2048). Frames are resized to ``width`` x ``height``
    (default 512 x 512), RGB, ImageNet mean/std; cosine nearest neighbour.
    """

    name = "eigenplaces"
    about = (
        "EigenPlaces (ICCV 2023): the same network from a released `<Backbone>_<dim>_eigenplaces.pth` "
        "(default ResNet-50, 2 048); cosine"
    )
    size_note = "54 / 27 704 385 / 28 608"
    list_order = 120
    summary = "EigenPlaces (ICCV 2023): ResNet/VGG-16 + GeM + FC from its released .pth (cosine NN)"
    paper = (
        "Berton, Trivigno, Caputo, Masone: EigenPlaces: Training Viewpoint Robust Models for Visual "
        "Place Recognition, ICCV 2023"
    )
    options = {**gem_fc_options(2048), **input_size(512, 512), **LEARNED_OPTIONS}
