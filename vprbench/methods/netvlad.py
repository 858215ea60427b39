"""NetVLAD (Arandjelovic et al., CVPR 2016): VGG-16 + NetVLAD + PCA-whitening, from hloc's Pitts30k struct."""

from __future__ import annotations

from typing import Any

from vprbench.api import LEARNED_OPTIONS, LearnedMethod, Option, input_size, register_method


@register_method
class NetVLAD(LearnedMethod):
    """NetVLAD VGG-16 Pitts30k, read from hloc's MATLAB struct ``Pitts30K_struct.mat``
    (https://cvg-data.inf.ethz.ch/hloc/netvlad/Pitts30K_struct.mat; exported from the authors'
    MatConvNet model) or from a torch state_dict with hloc's names (``backbone.N``,
    ``netvlad.score_proj.weight``, ``netvlad.centers``, ``whiten.*``, optionally
    ``preprocess.mean``: the RGB average image).

    VGG-16 conv5_3 (before its ReLU), L2 per location, NetVLAD with ``clusters`` (64) soft-assigned
    centres, intra-normalisation, L2, then the PCA-whitening to ``whiten_dim`` (4096; 0 = the raw
    32768-d descriptor) and L2; cosine nearest neighbour. Input: RGB on 0..255 minus the model's
    average image (from the .mat; torchvision's ImageNet mean for a torch file without one), at
    ``width`` x ``height`` (default 640 x 480, the Pittsburgh image size).
    """

    name = "netvlad"
    about = (
        "NetVLAD (CVPR 2016): VGG-16 conv5_3 + NetVLAD (64 clusters) + PCA-whitening to 4 096, from "
        "hloc's `Pitts30K_struct.mat` or a torch state_dict with hloc's names; cosine (see \"Learned "
        'baselines")'
    )
    size_note = "15 / 149 002 048 / 8 384"
    list_order = 100
    summary = "NetVLAD (CVPR 2016): VGG-16 + NetVLAD + whitening from hloc's Pitts30K_struct.mat (cosine NN)"
    paper = (
        "Arandjelovic, Gronat, Torii, Pajdla, Sivic: NetVLAD: CNN architecture for weakly supervised "
        "place recognition, CVPR 2016"
    )
    options = {
        "clusters": Option(64, "NetVLAD clusters K", low=1, high=1024),
        "whiten_dim": Option(4096, "PCA-whitening output size (0 = none)", low=0, high=65536),
        **input_size(640, 480),
        **LEARNED_OPTIONS,
    }

    def build(self):
        from vprbench.algorithms.vpr_nets import NetVLADNet

        return NetVLADNet(self.opts.clusters, self.opts.whiten_dim)

    def release_file(self) -> str:
        return "Pitts30K_struct.mat"

    def expected(self) -> str:
        whiten = f", whitening to {self.opts.whiten_dim}" if self.opts.whiten_dim else ", no whitening"
        return f"NetVLAD VGG-16 with {self.opts.clusters} clusters{whiten}"

    def read_weights(self, path: str, net) -> dict[str, Any]:
        from vprbench.algorithms.vpr_nets import netvlad_state_from_mat
        from vprbench.algorithms.weights_io import read_mat, read_state

        if path.lower().endswith(".mat"):
            try:
                state, mean = netvlad_state_from_mat(read_mat(path))
            except (KeyError, AttributeError, IndexError, TypeError, ValueError) as exc:
                from vprbench.api import UserError

                raise UserError(
                    f"weights: {path!r} is not a MatConvNet NetVLAD struct as hloc reads it "
                    f"({type(exc).__name__}: {str(exc)[:120]}); expected {self.expected()}"
                ) from None
        else:
            state = read_state(path)
            mean = state.pop("preprocess.mean", None)
            mean = None if mean is None else tuple(float(m) for m in mean.reshape(-1)[:3])
        if mean is not None:
            net.set_mean(mean)
        if not hasattr(net, "whiten") and path.lower().endswith(".mat"):  # whiten_dim=0: the raw descriptor
            state = {k: v for k, v in state.items() if not k.startswith("whiten.")}
        return state

    @classmethod
    def tiny_config(cls) -> dict[str, Any]:
        return {"clusters": 4, "whiten_dim": 32, "width": 32, "height": 32, "batch": 64}
