"""A 1-D continuous attractor network (CANN) over places: FlyNet+CANN's temporal filter.

The network follows the FlyNet paper's description (a variation of RatSLAM's CANN, Section III-C4):
one unit per reference place plus a velocity unit and a global-inhibition unit, pre-assigned
weights, and movement by a direct shift-and-copy of the activity. It is not the public
``cann_demo`` (a ring of rate units integrated with Euler steps), which its author says is not
the paper's. :func:`cann_kernel` gives the local weights, :func:`shift_activity` the movement,
:class:`CANN` the dynamics and :func:`peak_ratio` the peak-versus-second confidence.
"""

from __future__ import annotations

import numpy as np

from vprbench.algorithms.ratio import second_outside, window
from vprbench.core.errors import UserError
from vprbench.core.options import Option

try:  # optional compiled filter (setup.py); the NumPy steps below are the reference
    from vprbench.algorithms import _cann as _cann_kernel
except ImportError:  # pragma: no cover - depends on the build
    _cann_kernel = None

#: which code runs CANN.run by default: "c" (the compiled filter) or "numpy"
KERNEL = "numpy" if _cann_kernel is None else "c"

#: the network's options (the keyword arguments of :class:`CANN`)
CANN_OPTIONS: dict[str, Option] = {
    "velocity": Option(1.0, "places moved per query frame (any sign, fractions split)", low=-1e6, high=1e6),
    "inject": Option(0.2, "scale of the injected FlyNet softmax row", low=1e-12, high=1e6),
    "global_inhibition": Option(1.0, "global inhibition, in units of a uniform injection", low=0.0, high=1e6),
    "radius": Option(2, "local weights reach this many places either side", low=0, high=10_000),
    "excite_sigma": Option(1.0, "width of the Gaussian excitation, places", low=1e-12, high=1e6),
    "inhibit_sigma": Option(2.0, "width of the Gaussian local inhibition, places", low=1e-12, high=1e6),
    "inhibition": Option(
        0.5, "weight of the local inhibition against the excitation, in [0, 1)", low=0.0, high=1.0
    ),
}


def cann_kernel(
    radius: int = 2, excite_sigma: float = 1.0, inhibit_sigma: float = 2.0, inhibition: float = 0.5
) -> np.ndarray:
    """The local recurrent weights, 2*radius+1 taps: a Gaussian excitation (sum 1) minus
    ``inhibition`` x a wider Gaussian (sum 1); positive centre, negative flanks."""
    d = np.arange(-radius, radius + 1, dtype=np.float64)
    exc = np.exp(-0.5 * (d / excite_sigma) ** 2)
    inh = np.exp(-0.5 * (d / inhibit_sigma) ** 2)
    return exc / exc.sum() - inhibition * inh / inh.sum()


def local_weights(activity: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """``np.convolve(activity, kernel, mode="same")`` (zeros beyond either end), as a sum of the
    taps in a fixed order, so that its float64 rounding does not depend on the BLAS (NumPy's
    convolve hands the partial windows at the two ends to BLAS's dot)."""
    n, r = activity.shape[0], (len(kernel) - 1) // 2
    padded = np.zeros(n + 2 * r)
    padded[r : r + n] = activity
    taps = kernel[::-1]
    out = padded[:n] * taps[0]
    for m in range(1, len(taps)):
        out += padded[m : m + n] * taps[m]
    return out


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
            out[s:] = activity[: n - s]
        else:
            out[: n + s] = activity[-s:]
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

    def __init__(
        self,
        velocity: float = 1.0,
        inject: float = 0.2,
        global_inhibition: float = 1.0,
        radius: int = 2,
        excite_sigma: float = 1.0,
        inhibit_sigma: float = 2.0,
        inhibition: float = 0.5,
    ) -> None:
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
                raise UserError(
                    "flynet+cann: the local weights must sum to > 0 everywhere; "
                    "lower inhibition or widen excite_sigma"
                )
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
        activity = local_weights(activity, self.kernel) * self.edge_gain(n)
        np.maximum(activity, 0.0, out=activity)
        total = activity.sum()
        if total > 0:
            activity /= total
        return activity

    def run(self, scores: np.ndarray, kernel: str | None = None) -> np.ndarray:
        """Filter (n_query, N) scores (queries in time order, rows summing to 1 or 0); returns the
        activity after every frame, (n_query, N) float32, starting from an empty network.

        ``kernel="c"`` runs the compiled filter (``_cann.c``: the float64 operations of
        :meth:`step` in the same order, bit-identical) where it is built; ``"numpy"`` runs
        :meth:`step` frame by frame; None takes the module's :data:`KERNEL`."""
        kernel = KERNEL if kernel is None else kernel
        scores = np.asarray(scores)
        if scores.dtype != np.float32:
            scores = scores.astype(np.float64)
        out = np.empty(scores.shape, dtype=np.float32)
        n = scores.shape[1] if scores.ndim == 2 else 0
        if kernel == "c" and _cann_kernel is not None and 0 < len(self.kernel) <= n:
            _cann_kernel.run_f64(
                np.ascontiguousarray(scores),
                out,
                self.kernel,
                self.edge_gain(n),
                self.velocity,
                self.inject,
                self.global_inhibition,
            )
            return out
        activity = np.zeros(scores.shape[1])
        for t in range(scores.shape[0]):
            activity = self.step(activity, scores[t].astype(np.float64))
            out[t] = activity
        return out

    def fixed_weights(self, n: int) -> int:
        """Pre-assigned connections: the banded local weights (fewer taps at the two ends), FC->place
        injection (N), place->GI (N) and GI->place (N). The shift-and-copy has no weights."""
        r = (len(self.kernel) - 1) // 2
        i = np.arange(n)
        local = int((np.minimum(n - 1, i + r) - np.maximum(0, i - r) + 1).sum())
        return local + 3 * n


def peak_ratio(activity: np.ndarray, rwindow: int) -> np.ndarray:
    """Peak activity / highest activity outside ``rwindow``/2 places of the peak (1e6 if none).

    The activity is rectified, so the second best is floored at 0 (also where no place lies
    outside the window); a zero second gives 1e6 over a positive peak and 0 over an empty row.
    """
    n_query, n_ref = activity.shape
    best = activity.argmax(axis=1)
    before, after = window(rwindow, "inclusive")
    second = np.maximum(second_outside(activity, best, before, after, largest=True), 0.0)
    peak = activity[np.arange(n_query), best].astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(second > 0, peak / second, np.where(peak > 0, 1e6, 0.0))
    return np.minimum(ratio, 1e6)
