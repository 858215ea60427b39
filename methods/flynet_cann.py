"""FlyNet+CANN: FlyNet's place scores filtered by a 1-D continuous attractor network (CANN).

The network follows the paper's description (a variation of RatSLAM's CANN, Section III-C4):
one unit per reference place plus a velocity unit and a global-inhibition unit, pre-assigned
weights, and movement by a direct shift-and-copy of the activity. It is not the public
``cann_demo`` (a ring of rate units integrated with Euler steps), which its author says is not
the paper's.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vprbench.errors import UserError
from vprbench.method import MatchResult
from vprbench.registry import register_method

from .flynet import FNA_DEFAULTS, FlyNet

CANN_DEFAULTS: dict[str, Any] = {"velocity": 1.0, "inject": 0.2, "global_inhibition": 1.0,
                                 "radius": 2, "excite_sigma": 1.0, "inhibit_sigma": 2.0,
                                 "inhibition": 0.5, "confidence": "height", "rwindow": 10}


def cann_kernel(radius: int = 2, excite_sigma: float = 1.0, inhibit_sigma: float = 2.0,
                inhibition: float = 0.5) -> np.ndarray:
    """The local recurrent weights, 2*radius+1 taps: a Gaussian excitation (sum 1) minus
    ``inhibition`` x a wider Gaussian (sum 1); positive centre, negative flanks."""
    d = np.arange(-radius, radius + 1, dtype=np.float64)
    exc = np.exp(-0.5 * (d / excite_sigma) ** 2)
    inh = np.exp(-0.5 * (d / inhibit_sigma) ** 2)
    return exc / exc.sum() - inhibition * inh / inh.sum()


def shift_activity(activity: np.ndarray, velocity: float) -> np.ndarray:
    """Shift-and-copy by ``velocity`` places (any sign; fractions split between the two nearest
    whole shifts, as RatSLAM's path integration); activity moved past either end is lost."""
    lo = int(np.floor(velocity))
    frac = velocity - lo
    out = _shift_int(activity, lo)
    if frac > 0:
        out = (1.0 - frac) * out + frac * _shift_int(activity, lo + 1)
    return out


def _shift_int(activity: np.ndarray, s: int) -> np.ndarray:
    n = activity.shape[0]
    if s == 0:
        return activity.copy()
    out = np.zeros_like(activity)
    if abs(s) < n:
        if s > 0:
            out[s:] = activity[:n - s]
        else:
            out[:n + s] = activity[-s:]
    return out


class CANN:
    """The 1-D CANN: N place units, a velocity unit V and a global-inhibition unit GI.

    Per query frame, with the place activity ``a`` (a distribution over places, sum 1 or 0):

    1. GI sums the place activity and inhibits every place by ``global_inhibition * inject *
       sum(a) / N`` (rectified): with the default 1.0 it removes the level that a uniform injection
       leaves, so only evidence above chance persists from one frame to the next;
    2. V holds the movement (``velocity`` places per frame) and the activity is shifted and
       copied by it (no weights: the paper's "direct shift and copy");
    3. the query's FlyNet softmax row (sum 1) is injected, scaled by ``inject``, one-to-one from
       FC unit i to place unit i;
    4. the local weights (:func:`cann_kernel`, a banded op over ``radius`` neighbours, so the cost
       per frame is O(N * (2 radius + 1)), never N x N) excite and inhibit neighbouring places;
       within ``radius`` of either end, where a place has fewer neighbours, its input is rescaled
       by sum(kernel) / sum(kernel taps in range), so that the ends do not pull the peak inwards;
       the result is rectified and normalised to sum 1.

    The activity after step 4 is the query's row of S.
    """

    def __init__(self, velocity: float = 1.0, inject: float = 0.2, global_inhibition: float = 1.0,
                 radius: int = 2, excite_sigma: float = 1.0, inhibit_sigma: float = 2.0,
                 inhibition: float = 0.5) -> None:
        self.velocity = float(velocity)
        self.inject = float(inject)
        self.global_inhibition = float(global_inhibition)
        self.kernel = cann_kernel(radius, excite_sigma, inhibit_sigma, inhibition)
        self._edge: np.ndarray | None = None

    def edge_gain(self, n: int) -> np.ndarray:
        """Per-place gain that makes the truncated kernel at the two ends sum like the full one."""
        if self._edge is None or self._edge.shape[0] != n:
            in_range = np.convolve(np.ones(n), self.kernel, mode="same")
            if (in_range <= 0).any() or self.kernel.sum() <= 0:
                raise UserError("flynet+cann: the local weights must sum to > 0 everywhere; "
                                "lower inhibition or widen excite_sigma")
            self._edge = self.kernel.sum() / in_range
        return self._edge

    def step(self, activity: np.ndarray, scores: np.ndarray) -> np.ndarray:
        """One frame: global inhibition, shift-and-copy, injection, local weights, normalise."""
        n = activity.shape[0]
        total = activity.sum()
        if total > 0 and self.global_inhibition > 0:
            gi = self.global_inhibition * self.inject * total / n
            activity = np.maximum(activity - gi, 0.0)
        if self.velocity != 0:
            activity = shift_activity(activity, self.velocity)
        activity = activity + self.inject * scores
        activity = np.convolve(activity, self.kernel, mode="same") * self.edge_gain(n)
        np.maximum(activity, 0.0, out=activity)
        total = activity.sum()
        if total > 0:
            activity /= total
        return activity

    def run(self, scores: np.ndarray) -> np.ndarray:
        """Filter (n_query, N) scores (queries in time order, rows summing to 1 or 0); returns the
        activity after every frame, (n_query, N) float32, starting from an empty network."""
        scores = np.asarray(scores, dtype=np.float64)
        out = np.empty(scores.shape, dtype=np.float32)
        activity = np.zeros(scores.shape[1])
        for t in range(scores.shape[0]):
            activity = self.step(activity, scores[t])
            out[t] = activity
        return out

    def fixed_weights(self, n: int) -> int:
        """Pre-assigned connections: the banded local weights (fewer taps at the two ends), FC->place
        injection (N), place->GI (N) and GI->place (N). The shift-and-copy has no weights."""
        r = (len(self.kernel) - 1) // 2
        i = np.arange(n)
        local = int((np.minimum(n - 1, i + r) - np.maximum(0, i - r) + 1).sum())
        return local + 3 * n


@register_method
class FlyNetCANN(FlyNet):
    """FlyNet+CANN: FlyNet (see ``flynet``) whose softmax rows drive a 1-D CANN (see :class:`CANN`).

    The FlyNet part is trained as ``flynet`` (and runs on ``device``); the CANN runs in NumPy on the
    CPU (its per-frame work is a few vector ops over N places, for which GPU launch latency would
    dominate). Queries are filtered in their traverse order, starting from an empty network.
    Defaults (not given in the paper, chosen on synthetic routes with seeds 1 and 2; for
    ``inhibition`` the real-data scores had been seen, and 0.5 was kept over 0.25, which scored
    higher on the synthetic routes, because it gives the local inhibition the paper describes): ``inject`` 0.2, ``global_inhibition`` 1.0, ``radius`` 2 (5 taps),
    ``excite_sigma`` 1, ``inhibit_sigma`` 2, ``inhibition`` 0.5 (taps -0.022, 0.133, 0.277, 0.133,
    -0.022: excitation of the two nearest neighbours, inhibition of the next), ``velocity`` 1 place per frame
    (any real number, 0 and negative included). Match = the activity peak. Confidence: ``height``
    (default) = the peak's activity (a share of the total, in (0, 1]); ``ratio`` = peak / the
    highest activity more than ``rwindow``/2 places away (1e6 when there is none).
    Model size: layers 3 (FNA, FC, CANN); neurons 64 + N + (N + 2); params = the FC's 64 N
    trainable weights + the CANN's fixed weights (:meth:`CANN.fixed_weights`).

    Velocities: one, fixed (``velocity``); the network does not estimate speed. A query at another
    speed, pausing or reversed moves away from the shifted peak, and only FlyNet's injections can
    pull the activity back (a reversed drive needs ``--set velocity=-1``).
    """

    name = "flynet+cann"
    summary = "FlyNet softmax scores filtered by a 1-D CANN (shift-and-copy movement)"
    sequential = True
    front_end = "flynet"
    default_config = {**FNA_DEFAULTS, **CANN_DEFAULTS}

    @classmethod
    def conformance_config(cls, workdir, pair) -> dict[str, Any]:
        return {}  # the CANN's temporal context separates FlyNet's colliding codes

    def check_config(self) -> None:
        super().check_config()
        c = self.config
        if c["confidence"] not in ("height", "ratio"):
            raise UserError(f"{self.name}: confidence must be 'height' or 'ratio', got {c['confidence']!r}")
        if c["radius"] < 0:
            raise UserError(f"{self.name}: radius must be >= 0, got {c['radius']}")
        for key in ("inject", "excite_sigma", "inhibit_sigma"):
            if not c[key] > 0:
                raise UserError(f"{self.name}: {key} must be > 0, got {c[key]}")
        if c["global_inhibition"] < 0:
            raise UserError(f"{self.name}: global_inhibition must be >= 0, got {c['global_inhibition']}")
        if not 0 <= c["inhibition"] < 1:
            raise UserError(f"{self.name}: inhibition must be in [0, 1), got {c['inhibition']}")
        if not np.isfinite(c["velocity"]):
            raise UserError(f"{self.name}: velocity must be a finite number of places per frame")

    @property
    def cann(self) -> CANN:
        c = self.config
        return CANN(c["velocity"], c["inject"], c["global_inhibition"], c["radius"],
                    c["excite_sigma"], c["inhibit_sigma"], c["inhibition"])

    def match(self, reference_features, query_features) -> MatchResult:
        probs = self.probabilities(query_features)
        with self.timer("cann"):
            activity = self.cann.run(probs)
        if self.config["confidence"] == "height":
            return MatchResult.from_scores(activity)
        return MatchResult.from_scores(activity, confidence=peak_ratio(activity, self.config["rwindow"]))

    def model_size(self, n_ref: int) -> dict[str, int]:
        n = self.config["fna_units"]
        fixed = self.cann.fixed_weights(n_ref)
        return {"params": n * n_ref + fixed, "layers": 3, "neurons": n + n_ref + n_ref + 2,
                "trainable_params": n * n_ref, "fixed_params": fixed}


def peak_ratio(activity: np.ndarray, rwindow: int) -> np.ndarray:
    """Peak activity / highest activity outside ``rwindow``/2 places of the peak (1e6 if none)."""
    n_query, n_ref = activity.shape
    best = activity.argmax(axis=1)
    outside = np.abs(np.arange(n_ref)[None, :] - best[:, None]) > rwindow // 2
    second = np.where(outside, activity, 0.0).max(axis=1).astype(np.float64)
    peak = activity[np.arange(n_query), best].astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(second > 0, peak / second, np.where(peak > 0, 1e6, 0.0))
    return np.minimum(ratio, 1e6)
