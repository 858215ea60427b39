"""Multi-Process Fusion (Hausler, Jacobson & Milford, RA-L 2019), re-implemented in numpy."""

from __future__ import annotations

import math

import numpy as np

from vprbench.errors import UserError
from vprbench.images import Preprocess
from vprbench.algorithms.sad import sad_matrix
from vprbench.method import MatchResult, Method
from vprbench.registry import register_method

#: the authors' order, which also breaks ties when choosing the most consistent process
PROCESS_ORDER = ("cnn", "cnnd", "hog", "sad")


@register_method
class MPF(Method):
    """Multi-Process Fusion: several image processing methods fused per frame, then an HMM search.

    Processes (``processes``; ``auto`` = ``cnn,cnnd,hog,sad`` when ``weights`` are given, else
    ``hog,sad``):

    - ``sad``: grey 64 x 32 thumbnails, 8 x 8 min-max patch normalisation (0..255), mean absolute
      difference.
    - ``hog``: grey 640 x 320 frames, HOG with 32 x 32 cells, 2 x 2-cell blocks at a one-cell stride,
      9 unsigned bins and L2-Hys (6156 dims, the layout of MATLAB's ``extractHOGFeatures``; written in
      numpy, as OpenCV 5 has no HOGDescriptor; votes are split between orientation bins but not
      between cells), cosine distance.
    - ``cnn``: per channel of the ``layer`` map of ``arch`` (default VGG-16 conv5_3 + ReLU, from a
      local torchvision state_dict ``weights``; input ``cnn_size`` squared), the max over the map
      and over its four quadrants (5C dims), z-scored per dimension with the reference's mean and
      population std for references and a running mean/std over the queries seen so far for queries
      (``normalise``); cosine distance.
    - ``cnnd``: the (row, column) of each channel's maximum; distance = mean Euclidean distance
      between those locations.

    Per query and process, the distances d to all references become observations
    ``O = (max d - d) / (max d - min d) - epsilon``, floored to ``epsilon`` (0.001) below
    ``obs_thresh`` (0.5). Per query, the process whose best match disagrees most is dropped: each
    process scores one point per other process whose best match lies within ``Rwindow``; the most
    consistent one (ties: cnn, cnnd, hog, sad) is kept as the judge, and of the others the one with
    the lowest observation at the judge's match is dropped; nothing is dropped when all agree or none
    do (so with two processes, never). The fused log-observation is the sum of the kept processes'
    ``log O``.

    Sequence search: for each query, a log-domain Viterbi over the last ``max_seq_length`` (20) queries,
    with reference states and transitions j -> k of probability 1 for ``min_velocity <= k - j <=
    max_velocity`` (0..5 references per query: the vehicle stays or moves forward up to 5 places) and
    ``t_off`` (0.001) otherwise. The sequence is shortened dynamically (never below ``min_seq_length``,
    5): with q(i) the per-frame quality (best fused observation over the best outside +-Rwindow, smaller
    is better), it starts after the most negative step of q if that step is at least ``Qt`` (0.1) in
    size. The match is the state at the current query on the best path; the score row of S is the final
    Viterbi log-probability; the confidence is minus the path quality (mean over the path of its value
    over the best value outside +-Rwindow, smaller = more distinctive in the authors' code). The
    search runs for all queries at once (vectorised over queries and states, O(K) per step thanks to
    the banded transitions instead of the authors' dense K x K max).

    Deviations from the authors' MATLAB code: no HybridNet/Places365 Caffe weights (use a torchvision
    VGG-16 or ResNet state_dict; without weights only hog and sad run); conv5_3 is the VGG-16 layer
    (the code's layer 24 is conv4_3 in MATLAB's numbering, although its comment says conv-5); frames
    are decoded once at ``hog_width`` x ``hog_height`` with area filtering and the SAD and CNN inputs
    are resized from that (the code resizes each from the original with Lanczos, and MATLAB's
    antialiasing is matched by area filtering here); no dataset-specific initial crop (the code crops
    20 rows at the top and 60 at the bottom for St Lucia); SAD values are not saturated at 127 (the
    code stores 0..255 values in int8); float64 instead of the code's int16 fixed point (which
    saturates over long sequences); the worst-process choice of each frame is used for that frame
    (the code offsets it when the sequence is shortened); a flat distance row gives epsilon
    observations instead of NaN; matching starts once ``min_seq_length`` queries are seen, over the
    frames available (the code waits for ``max_seq_length`` + 1 queries: set
    ``wait_full_window=true``); ``Rwindow`` defaults to 10, the paper's Nordland value (the code's
    default is 20, for St Lucia); the PR curve sweeps every confidence instead of 59 fixed thresholds.
    """

    name = "mpf"
    summary = "Multi-Process Fusion: SAD + HOG (+ CNN with local weights), worst dropped, HMM search"
    sequential = True
    default_config = {
        "processes": "auto", "weights": "", "arch": "vgg16", "layer": "", "cnn_size": 224,
        "normalise": True, "batch": 16, "device": "cpu",
        "sad_width": 64, "sad_height": 32, "sad_patch": 8,
        "hog_width": 640, "hog_height": 320, "hog_cell": 32,
        "obs_thresh": 0.5, "epsilon": 0.001, "Rwindow": 10,
        "max_seq_length": 20, "min_seq_length": 5, "min_velocity": 0, "max_velocity": 5,
        "t_off": 0.001, "Qt": 0.1, "wait_full_window": False,
    }

    def check_config(self) -> None:
        c = self.config
        names = PROCESS_ORDER if c["weights"] else ("hog", "sad")
        if c["processes"] != "auto":
            given = [p.strip() for p in str(c["processes"]).split(",") if p.strip()]
            bad = [p for p in given if p not in PROCESS_ORDER]
            if bad or not given:
                raise UserError(f"mpf: processes must be 'auto' or a comma list of {', '.join(PROCESS_ORDER)}, "
                                f"got {c['processes']!r}")
            if {"cnn", "cnnd"} & set(given) and not c["weights"]:
                raise UserError("mpf: the cnn and cnnd processes need local weights: --set weights=FILE "
                                "(a torchvision state_dict), or drop them from processes")
            names = tuple(p for p in PROCESS_ORDER if p in given)
        self.processes = names
        if not 1 <= c["min_seq_length"] <= c["max_seq_length"]:
            raise UserError(f"mpf: need 1 <= min_seq_length <= max_seq_length, got {c['min_seq_length']} "
                            f"and {c['max_seq_length']}")
        if not 0 <= c["min_velocity"] <= c["max_velocity"]:
            raise UserError(f"mpf: need 0 <= min_velocity <= max_velocity, got {c['min_velocity']} and "
                            f"{c['max_velocity']}")
        if not (0 < c["epsilon"] < c["obs_thresh"] < 1 and 0 < c["t_off"] < 1):
            raise UserError("mpf: need 0 < epsilon < obs_thresh < 1 and 0 < t_off < 1")
        if c["hog_width"] % c["hog_cell"] or c["hog_height"] % c["hog_cell"] or c["Rwindow"] < 0:
            raise UserError("mpf: hog_width and hog_height must be multiples of hog_cell; Rwindow >= 0")
        self._model = None
        self._ref_stats: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def uses_cnn(self) -> bool:
        return "cnn" in self.processes or "cnnd" in self.processes

    def preprocess(self) -> Preprocess:
        c = self.config
        return Preprocess(width=c["hog_width"], height=c["hog_height"], grey=not self.uses_cnn,
                          interpolation="area")

    def min_length(self) -> int:
        return self.config["max_seq_length"] + 1 if self.config["wait_full_window"] else \
            self.config["min_seq_length"]

    def max_unmatched(self, n_query: int) -> int:
        return min(n_query, self.min_length() - 1)

    # ---- front end ----------------------------------------------------------------------------

    def extract(self, images: np.ndarray, traverse, role: str) -> dict[str, np.ndarray]:
        import cv2

        c = self.config
        grey = images if images.ndim == 3 else np.stack([cv2.cvtColor(im, cv2.COLOR_BGR2GRAY) for im in images])
        feats: dict[str, np.ndarray] = {}
        if "sad" in self.processes:
            with self.timer("sad"):
                small = np.stack([cv2.resize(im, (c["sad_width"], c["sad_height"]), interpolation=cv2.INTER_AREA)
                                  for im in grey])
                feats["sad"] = minmax_patch_normalise(small, c["sad_patch"]).reshape(len(small), -1)
        if "hog" in self.processes:
            with self.timer("hog"):
                feats["hog"] = hog_features(grey, c["hog_cell"])
        if self.uses_cnn:
            with self.timer("cnn"):
                feats.update(self.cnn_features(images, role))
        return feats

    def cnn_features(self, images: np.ndarray, role: str) -> dict[str, np.ndarray]:
        import cv2
        import torch

        from vprbench.methods.cnn import build_backbone, feature_maps, load_weights, pool

        c = self.config
        if self._model is None:
            model = build_backbone(c["arch"], c["layer"])
            load_weights(model, c["arch"], c["weights"])
            self._model = model.eval().to(c["device"])
        size = c["cnn_size"]
        rgb_in = np.stack([cv2.resize(im, (size, size), interpolation=cv2.INTER_AREA) for im in images])
        maxima, where = [], []
        for maps in feature_maps(self._model, rgb_in, c["batch"], c["device"]):
            maxima.append(pool(maps, "mpf").cpu())
            flat = maps.flatten(2).argmax(dim=2)
            w = maps.shape[3]
            where.append(torch.stack([flat // w, flat % w], dim=2).cpu())
        cnn = torch.cat(maxima).numpy().astype(np.float64)
        if c["normalise"]:
            cnn = self.zscore(cnn, role)
        return {"cnn": cnn, "cnnd": torch.cat(where).numpy().astype(np.float32)}

    def zscore(self, x: np.ndarray, role: str) -> np.ndarray:
        """Reference: the reference's mean and population std. Query: running mean/std over the
        queries seen so far (std 1 for the first); dimensions with std 0 become 0."""
        if role == "reference":
            mean, std = x.mean(axis=0), x.std(axis=0)
            self._ref_stats = (mean, std)
        else:
            count = np.arange(1, len(x) + 1, dtype=np.float64)[:, None]
            mean = np.cumsum(x, axis=0) / count
            var = np.maximum(np.cumsum(x * x, axis=0) / count - mean * mean, 0.0)
            std = np.sqrt(var)
            std[0] = 1.0
        with np.errstate(divide="ignore", invalid="ignore"):
            out = np.where(std > 1e-12 * np.maximum(np.abs(mean), 1.0), (x - mean) / std, 0.0)
        return out

    # ---- matching -----------------------------------------------------------------------------

    def match(self, reference_features, query_features) -> MatchResult:
        c = self.config
        with self.timer("difference"):
            distances = [process_distance(p, query_features[p], reference_features[p]) for p in self.processes]
        with self.timer("fusion"):
            obs = [observations(d, c["epsilon"], c["obs_thresh"]) for d in distances]
            worst = find_worst(obs, c["Rwindow"])
            fused = np.zeros_like(obs[0])
            for m, o in enumerate(obs):
                fused += np.where((worst == m)[:, None], 0.0, np.log(o))
        with self.timer("sequence"):
            scores, best, quality, valid = self.sequence_search(fused)
        return MatchResult.from_scores(scores, confidence=-quality, valid=valid)

    def sequence_search(self, fused: np.ndarray):
        """Per query: the Viterbi path over its recent frames; returns S, best, quality, valid."""
        c = self.config
        n_query, n_ref = fused.shape
        rw, min_len, max_len = c["Rwindow"], c["min_seq_length"], c["max_seq_length"]
        frame_q = ratio_outside(fused, fused.argmax(axis=1), rw)
        scores = fused.copy()
        best = fused.argmax(axis=1)
        quality = np.ones(n_query)
        first = max_len if c["wait_full_window"] else min_len - 1
        queries = np.arange(first, n_query)
        # dynamic length: drop the frames before the most negative quality step if it is >= Qt
        lengths = np.empty(len(queries), dtype=np.int64)
        for i, q in enumerate(queries):
            tau = min(q + 1, max_len)
            steps = np.diff(frame_q[q - tau + 1:q + 1])[:tau - min_len]
            start = int(steps.argmin()) + 1 if steps.size and abs(steps.min()) >= c["Qt"] else 0
            lengths[i] = tau - start
        block = max(1, int(2e7 // max(1, n_ref * max_len)))
        for lo in range(0, len(queries), block):
            qs, ls = queries[lo:lo + block], lengths[lo:lo + block]
            s_rows, b, qual = self.viterbi(fused, qs, ls)
            scores[qs], best[qs], quality[qs] = s_rows, b, qual
        valid = np.zeros(n_query, dtype=bool)
        valid[queries] = True
        return scores, best, quality, valid

    def viterbi(self, fused: np.ndarray, queries: np.ndarray, lengths: np.ndarray):
        """Banded log-domain Viterbi for a block of queries, aligned on their last frame."""
        c = self.config
        n_ref = fused.shape[1]
        steps = int(lengths.max())
        log_off = math.log(c["t_off"])
        shifts = range(c["min_velocity"], c["max_velocity"] + 1)
        rows = np.arange(len(queries))
        deltas = np.empty((steps, len(queries), n_ref))
        back = np.zeros((steps, len(queries), n_ref), dtype=np.int32)
        cols = np.arange(n_ref)
        for s in range(steps):
            frames = queries - (steps - 1 - s)
            obs = fused[np.maximum(frames, 0)]
            starting = (steps - lengths) == s
            if s == 0:
                deltas[0] = obs
                continue
            prev = deltas[s - 1]
            band = np.full(prev.shape, -np.inf)
            band_arg = np.zeros(prev.shape, dtype=np.int32)
            for d in shifts:  # from j = k - d
                if d >= n_ref:
                    continue
                cand = np.full(prev.shape, -np.inf)
                cand[:, d:] = prev[:, :n_ref - d]
                better = cand > band
                band = np.where(better, cand, band)
                band_arg = np.where(better, cols - d, band_arg)
            jump_arg = prev.argmax(axis=1)
            jump = prev[rows, jump_arg][:, None] + log_off
            take_jump = jump > band
            deltas[s] = np.where(take_jump, jump, band) + obs
            back[s] = np.where(take_jump, jump_arg[:, None], band_arg)
            deltas[s][starting] = obs[starting]  # sequences that start at this step
        last = deltas[-1]
        best = last.argmax(axis=1)
        state, total = best.copy(), np.zeros(len(queries))
        for s in range(steps - 1, 0, -1):
            active = (steps - lengths) < s  # frames 2..tau of each query's sequence
            total += np.where(active, ratio_outside(deltas[s], state, c["Rwindow"]), 0.0)
            state = back[s][rows, state]
        return last, best, total / lengths

    def model_size(self, n_ref: int) -> dict[str, int]:
        if not self.uses_cnn:
            return {"params": 0, "layers": 0, "neurons": 0}
        from vprbench.methods.cnn import backbone_size, build_backbone

        return backbone_size(build_backbone(self.config["arch"], self.config["layer"]))


def minmax_patch_normalise(images: np.ndarray, patch: int = 8) -> np.ndarray:
    """Each ``patch`` x ``patch`` block stretched to 0..255 (``round(255 (p - min) / (max - min))``);
    a flat block becomes 0. Float32, same shape. Trailing pixels form smaller blocks."""
    images = np.asarray(images, dtype=np.float32)
    out = np.zeros_like(images)
    _, h, w = images.shape
    for y in range(0, h, patch):
        for x in range(0, w, patch):
            block = images[:, y:y + patch, x:x + patch]
            lo = block.min(axis=(1, 2), keepdims=True)
            span = block.max(axis=(1, 2), keepdims=True) - lo
            with np.errstate(divide="ignore", invalid="ignore"):
                z = np.where(span > 0, np.floor(255.0 * (block - lo) / span + 0.5), 0.0)
            out[:, y:y + patch, x:x + patch] = z
    return out


def hog_features(images: np.ndarray, cell: int = 32, bins: int = 9, chunk: int = 16) -> np.ndarray:
    """Dalal-Triggs HOG of grey frames (N, H, W): central-difference gradients, unsigned orientation
    in ``bins`` bins (linear vote between neighbouring bins, hard vote into ``cell`` x ``cell`` cells),
    2 x 2-cell blocks at a one-cell stride, L2-Hys (clip 0.2). Float32 (N, blocks * 4 * bins)."""
    n, h, w = images.shape
    ny, nx = h // cell, w // cell
    out = []
    for start in range(0, n, chunk):
        im = np.asarray(images[start:start + chunk, :ny * cell, :nx * cell], dtype=np.float32)
        pad = np.pad(im, ((0, 0), (1, 1), (1, 1)), mode="edge")
        gx = pad[:, 1:-1, 2:] - pad[:, 1:-1, :-2]
        gy = pad[:, 2:, 1:-1] - pad[:, :-2, 1:-1]
        mag = np.hypot(gx, gy)
        pos = (np.degrees(np.arctan2(gy, gx)) % 180.0) / (180.0 / bins) - 0.5
        lo = np.floor(pos)
        w_hi = pos - lo
        lo = lo.astype(np.int64) % bins
        m = len(im)
        cells = ((np.arange(m)[:, None, None] * ny + (np.arange(ny * cell) // cell)[None, :, None]) * nx
                 + (np.arange(nx * cell) // cell)[None, None, :]) * bins
        size = m * ny * nx * bins
        hist = (np.bincount((cells + lo).ravel(), (mag * (1.0 - w_hi)).ravel(), size)
                + np.bincount((cells + (lo + 1) % bins).ravel(), (mag * w_hi).ravel(), size))
        hist = hist.reshape(m, ny, nx, bins).astype(np.float32)
        blocks = np.concatenate([hist[:, :-1, :-1], hist[:, :-1, 1:], hist[:, 1:, :-1], hist[:, 1:, 1:]], axis=3)
        blocks = blocks.reshape(len(im), (ny - 1) * (nx - 1), 4 * bins)
        for _ in range(2):  # L2, clip at 0.2, L2 again
            blocks = blocks / np.sqrt((blocks * blocks).sum(axis=2, keepdims=True) + 1e-6)
            blocks = np.minimum(blocks, 0.2) if _ == 0 else blocks
        out.append(blocks.reshape(len(im), -1))
    return np.concatenate(out).astype(np.float32)


def process_distance(process: str, query: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Distance matrix (n_query, n_ref), float64, lower = more similar."""
    if process == "sad":
        return sad_matrix(query, reference).astype(np.float64)
    if process == "cnnd":
        out = np.empty((len(query), len(reference)))
        for start in range(0, len(query), 16):
            diff = query[start:start + 16, None, :, :] - reference[None, :, :, :]
            out[start:start + 16] = np.sqrt((diff * diff).sum(axis=3)).mean(axis=2)
        return out
    from vprbench.methods.external import descriptor_similarity

    return 1.0 - descriptor_similarity(query, reference, "cosine")


def observations(distance: np.ndarray, epsilon: float, threshold: float) -> np.ndarray:
    """``(max - d) / (max - min) - epsilon`` per row, floored to epsilon below ``threshold``."""
    hi = distance.max(axis=1, keepdims=True)
    span = hi - distance.min(axis=1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        o = np.where(span > 0, (hi - distance) / span, 0.0) - epsilon
    return np.where(o < threshold, epsilon, o)


def find_worst(obs: list[np.ndarray], rwindow: int) -> np.ndarray:
    """Per query, the index of the process to drop, or -1 to keep all (see the class docstring)."""
    n_proc = len(obs)
    n_query = obs[0].shape[0]
    if n_proc < 3:
        return np.full(n_query, -1)  # two processes always agree or disagree together
    argmins = np.stack([o.argmax(axis=1) for o in obs])  # highest observation = lowest distance
    close = np.abs(argmins[:, None, :] - argmins[None, :, :]) <= rwindow
    agree = close.sum(axis=1) - 1  # (n_proc, n_query), minus the process itself
    judge = agree.argmax(axis=0)  # first on ties: the authors' order
    rows = np.arange(n_query)
    at_judge = np.stack([o[rows, argmins[judge, rows]] for o in obs])  # (n_proc, n_query)
    at_judge[judge, rows] = np.inf
    worst = at_judge.argmin(axis=0)
    none = (agree == 0).all(axis=0) | (agree == n_proc - 1).all(axis=0)
    return np.where(none, -1, worst)


def ratio_outside(values: np.ndarray, centre: np.ndarray, rwindow: int) -> np.ndarray:
    """Per row: ``values[centre] / max(values outside centre +- rwindow)`` (1 where nothing is outside).

    Values are log-probabilities (negative), so the ratio is small when the centre stands out.
    """
    n_rows, n_cols = values.shape
    rows = np.arange(n_rows)
    outside = np.abs(np.arange(n_cols)[None, :] - centre[:, None]) > rwindow
    second = np.where(outside, values, -np.inf).max(axis=1)
    centre_v = values[rows, centre]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = centre_v / second
    return np.where(np.isfinite(second) & (second != 0) & np.isfinite(ratio), ratio, 1.0)
