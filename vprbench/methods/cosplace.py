"""CosPlace (Berton, Masone, Caputo, CVPR 2022): backbone + GeM + FC trained on SF-XL, released files."""

from __future__ import annotations

from vprbench.api import LEARNED_OPTIONS, GeMFCMethod, gem_fc_options, input_size, register_method


@register_method
class CosPlace(GeMFCMethod):
    """CosPlace's GeoLocalizationNet from a released ``<Backbone>_<dim>_cosplace.pth``.

    ``backbone`` (vgg16, resnet18/50/101/152) and ``dim`` pick the file (default ResNet-50, 2048:
    ``ResNet50_2048_cosplace.pth`` from https://github.com/gmberton/CosPlace/releases/tag/v1.0).
    The torchvision backbone without avgpool/fc (VGG-16: conv5_3 before its ReLU), L2 over channels,
    GeM (learned p), FC to ``dim``, L2; cosine nearest neighbour. Frames are resized to
    ``width`` x ``height`` (default 512 x 512, SF-XL's image size), RGB, ImageNet mean/std.
    """

    name = "cosplace"
    about = (
        "CosPlace (CVPR 2022): ResNet-18/50/101/152 or VGG-16 + GeM + FC + L2 from a released "
        "`<Backbone>_<dim>_cosplace.pth` (default ResNet-50, 2 048); cosine"
    )
    size_note = "54 / 27 704 385 / 28 608"
    list_order = 110
    summary = "CosPlace (CVPR 2022): ResNet/VGG-16 + GeM + FC from its released .pth (cosine NN)"
    paper = (
        "Berton, Masone, Caputo: Rethinking Visual Geo-localization for Large-Scale Applications, CVPR 2022"
    )
    options = {**gem_fc_options(2048), **input_size(512, 512), **LEARNED_OPTIONS}
