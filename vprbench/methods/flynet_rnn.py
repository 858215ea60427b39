"""FlyNet+RNN (Chancán et al., RA-L 2020): FNA codes of a window of frames through a vanilla RNN.

The FNA is :mod:`vprbench.algorithms.fna`; the network, its training and the model files are
:mod:`vprbench.api.torchtrain`.
"""

from __future__ import annotations

import numpy as np

from vprbench.algorithms.fna import FNA_OPTIONS
from vprbench.api import TRAIN_OPTIONS, MatchResult, Option, TorchMethod, register_method
from vprbench.api.torchtrain import PRECISIONS, causal_windows, check_precision, rnn_classifier, train_rnn


@register_method
class FlyNetRNN(TorchMethod):
    """FlyNet+RNN: FNA -> FC(F) -> vanilla RNN (512, tanh) over a window -> FC(N) softmax.

    The FNA is FlyNet's (same options). ``fc_units`` F: 0 (default) = one unit per reference place
    (1 000 for the paper's N = 1 000, Table I); the FC output is linear (no activation) into
    ``torch.nn.RNN(F, rnn_units)``. Query t is classified from the window of ``window`` (10)
    consecutive frames ending at t (causal; the first frames are padded by repeating frame 0), from
    the RNN's last hidden state. Training: every reference place t is one class, its input the
    reference window ending at t; all N windows as one full batch, Adam (``lr`` 0.001),
    cross-entropy, ``epochs`` (200) steps, end to end (FC, RNN and output FC), in fp32 (or, opt-in,
    ``precision=bf16``: the matrix products in bf16, refused on CPUs without native bf16). Weights
    are initialised with torch's defaults under ``torch.manual_seed(seed)`` inside
    ``torch.random.fork_rng`` (the global RNG is left as it was). S = softmax; confidence = max.

    Velocities: none searched. The RNN learns reference windows at one place per frame; a query
    at another speed, pausing or reversed shows it windows it was never trained on.
    """

    name = "flynet+rnn"
    about = (
        "FNA → FC(N) → vanilla RNN(512, tanh) over the 10 frames ending at the query → FC(N) softmax, "
        "trained end to end on reference windows"
    )
    temporal = "yes (none searched)"
    size_note = "4 / 1 352 168 / 2 576"
    list_order = 50
    summary = "FNA + FC + vanilla RNN(512) over a window of frames + FC softmax"
    sequential = True
    front_end = "flynet"
    options = {
        **FNA_OPTIONS,
        **TRAIN_OPTIONS,
        "fc_units": Option(
            0, "FC units between the FNA and the RNN (0 = one per reference place)", low=0, high=100_000
        ),
        "rnn_units": Option(512, "hidden units of the vanilla RNN", low=1, high=16_384),
        "window": Option(10, "frames per window (the query and those before it)", low=1, high=10_000),
        "precision": Option(
            "fp32",
            "training's matrix products: fp32 (the paper) or bf16 (CPUs with AMX or AVX512_BF16)",
            choices=PRECISIONS,
        ),
    }
    output_weight_key = "out.weight"
    model_kind = "flynet+rnn"

    def check_config(self) -> None:
        super().check_config()
        check_precision(self.name, self.opts.precision, self.opts.device)

    def _fc_units(self, n_ref: int) -> int:
        return self.opts.fc_units or n_ref

    def extract(self, images, traverse, role):
        return self.codes(images)

    def windows(self, codes: np.ndarray):
        """(N, window, n) float tensor: row t holds frames t-window+1 .. t, edge-padded at the start."""
        return causal_windows(codes, self.opts.window, self.device)

    def fit(self, reference_features) -> None:
        import torch

        n_ref = len(reference_features)
        o = self.opts
        self._net = rnn_classifier(
            o.fna_units, self._fc_units(n_ref), o.rnn_units, n_ref, self.seed, self.device
        )
        loaded = self.loaded_weights(n_ref)
        if loaded is not None:
            self._net.load_state_dict({k: torch.from_numpy(v) for k, v in loaded.items()})
            return
        with self.timer("train"):
            train_rnn(self._net, reference_features, o.window, o.epochs, o.lr, o.precision)
        self.after_fit()

    def weights(self) -> dict[str, np.ndarray]:
        return {k: v.detach().cpu().numpy() for k, v in self._net.state_dict().items()}

    def match(self, reference_features, query_features) -> MatchResult:
        import torch

        self._net.eval()
        with self.timer("rnn"), torch.no_grad():
            logits = torch.cat([self._net(chunk) for chunk in self.windows(query_features).split(1024)])
            probs = torch.softmax(logits, dim=1).cpu().numpy()
        return MatchResult.from_scores(probs)

    def model_size(self, n_ref: int) -> dict[str, int]:
        n, f, h = self.opts.fna_units, self._fc_units(n_ref), self.opts.rnn_units
        params = n * f + (f * h + h * h + 2 * h) + (h * n_ref + n_ref)
        return {
            "params": params,
            "layers": 4,
            "neurons": n + f + h + n_ref,
            "trainable_params": params,
            "fixed_params": 0,
        }
