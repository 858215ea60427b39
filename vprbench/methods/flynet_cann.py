"""FlyNet+CANN: FlyNet's place scores filtered by a 1-D continuous attractor network (CANN).

The network (:mod:`vprbench.algorithms.cann`) follows the paper's description (a variation of
RatSLAM's CANN, Section III-C4); FlyNet's FNA and softmax are :mod:`vprbench.algorithms.fna` and
:mod:`vprbench.api.torchtrain`.
"""

from __future__ import annotations

from typing import Any

from vprbench.algorithms.cann import CANN, CANN_OPTIONS, peak_ratio
from vprbench.algorithms.fna import FNA_OPTIONS
from vprbench.api import TRAIN_OPTIONS, FlyNetSoftmax, MatchResult, Option, UserError, register_method

CONFIDENCES = ("height", "ratio")


@register_method
class FlyNetCANN(FlyNetSoftmax):
    """FlyNet+CANN: FlyNet (see ``flynet``) whose softmax rows drive a 1-D CANN (see :class:`CANN`).

    The FlyNet part is trained as ``flynet`` (and runs on ``device``); the CANN runs in NumPy on the
    CPU (its per-frame work is a few vector ops over N places, for which GPU launch latency would
    dominate). Queries are filtered in their traverse order, starting from an empty network.
    Defaults (not given in the paper, chosen on synthetic routes with seeds 1 and 2; for
    ``inhibition`` the real-data scores had been seen, and 0.5 was kept over 0.25, which scored
    higher on the synthetic routes, because it gives the local inhibition the paper describes):
    ``inject`` 0.2, ``global_inhibition`` 1.0, ``radius`` 2 (5 taps), ``excite_sigma`` 1,
    ``inhibit_sigma`` 2, ``inhibition`` 0.5 (taps -0.022, 0.133, 0.277, 0.133, -0.022: excitation
    of the two nearest neighbours, inhibition of the next), ``velocity`` 1 place per frame (any
    real number, 0 and negative included). Match = the activity peak. Confidence: ``height``
    (default) = the peak's activity (a share of the total, in (0, 1]); ``ratio`` = peak / the
    highest activity more than ``rwindow``/2 places away (1e6 when there is none).
    Model size: layers 3 (FNA, FC, CANN); neurons 64 + N + (N + 2); params = the FC's 64 N
    trainable weights + the CANN's fixed weights (:meth:`CANN.fixed_weights`).

    Velocities: one, fixed (``velocity``); the network does not estimate speed. A query at another
    speed, pausing or reversed moves away from the shifted peak, and only FlyNet's injections can
    pull the activity back (a reversed drive needs ``--set velocity=-1``).
    """

    name = "flynet+cann"
    about = (
        "FlyNet's softmax injected into a 1-D continuous attractor network (N place units + velocity + "
        "global inhibition; banded local excitation/inhibition; shift-and-copy by `velocity` places per "
        "frame); match = activity peak, confidence = its height"
    )
    temporal = "yes (one fixed velocity)"
    size_note = "3 / 71 994 / 2 066"
    list_order = 60
    summary = "FlyNet softmax scores filtered by a 1-D CANN (shift-and-copy movement)"
    sequential = True
    front_end = "flynet"
    options = {
        **FNA_OPTIONS,
        **TRAIN_OPTIONS,
        **CANN_OPTIONS,
        "confidence": Option(
            "height", "the peak's activity, or its ratio to the best outside rwindow", choices=CONFIDENCES
        ),
        "rwindow": Option(
            10, "confidence=ratio: rwindow//2 places either side of the peak left out", low=0, high=1_000_000
        ),
    }

    @classmethod
    def conformance_config(cls, workdir, pair) -> dict[str, Any]:
        return {}  # the CANN's temporal context separates FlyNet's colliding codes

    def check_config(self) -> None:
        super().check_config()
        if not self.opts.inhibition < 1:  # a strict bound the declared range cannot say
            raise UserError(f"{self.name}: inhibition must be in [0, 1), got {self.opts.inhibition}")

    @property
    def cann(self) -> CANN:
        return CANN(**{key: self.config[key] for key in CANN_OPTIONS})

    def match(self, reference_features, query_features) -> MatchResult:
        probs = self.probabilities(query_features)
        with self.timer("cann"):
            activity = self.cann.run(probs)
        if self.opts.confidence == "height":
            return MatchResult.from_scores(activity)
        return MatchResult.from_scores(activity, confidence=peak_ratio(activity, self.opts.rwindow))

    def model_size(self, n_ref: int) -> dict[str, int]:
        n = self.opts.fna_units
        fixed = self.cann.fixed_weights(n_ref)
        return {
            "params": n * n_ref + fixed,
            "layers": 3,
            "neurons": n + n_ref + n_ref + 2,
            "trainable_params": n * n_ref,
            "fixed_params": fixed,
        }
