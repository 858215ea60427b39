"""Multi-Process Fusion (Hausler, Jacobson & Milford, RA-L 2019), re-implemented in numpy."""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from vprbench.algorithms import backbones, mpf_processes, viterbi
from vprbench.api import MatchResult, Method, Option, Preprocess, register_method


@register_method
class MPF(Method):
    """Multi-Process Fusion: several image processing methods fused per frame, then an HMM search.

    Processes (``processes``; ``auto`` = ``cnn,cnnd,hog,sad`` when ``weights`` are given, else ``hog,sad``):

    - ``sad``: grey 64 x 32 thumbnails, 8 x 8 min-max patch normalisation (0..255), mean absolute
      difference.
    - ``hog``: grey 640 x 320 frames, HOG with 32 x 32 cells, 2 x 2-cell blocks at a one-cell stride, 9
      unsigned bins and L2-Hys (6156 dims, the layout of MATLAB's ``extractHOGFeatures``; written in numpy,
      as OpenCV 5 has no HOGDescriptor; votes are split between orientation bins but not between cells),
      cosine distance.
    - ``cnn``: per channel of the ``layer`` map of ``arch`` (default VGG-16 conv5_3 + ReLU, from a local
      torchvision state_dict ``weights``; input ``cnn_size`` squared), the max over the map and over its
      four quadrants (5C dims), z-scored per dimension with the reference's mean and population std for
      references and a running mean/std over the queries seen so far for queries (``normalise``); cosine
      distance.
    - ``cnnd``: the (row, column) of each channel's maximum; distance = mean Euclidean distance between
      those locations.

    Per query and process, the distances d to all references become observations
    ``O = (max d - d) / (max d - min d) - epsilon``, floored to ``epsilon`` (0.001) below ``obs_thresh``
    (0.5). Per query, the process whose best match disagrees most with the others' (within ``Rwindow``) is
    dropped (:func:`~vprbench.algorithms.mpf_processes.find_worst`; ties: cnn, cnnd, hog, sad; nothing is
    dropped when all agree or none do, so with two processes, never). The fused log-observation is the sum
    of the kept processes' ``log O``.

    Sequence search (:mod:`vprbench.algorithms.viterbi`): per query, a banded log-domain Viterbi over the
    last ``max_seq_length`` (20) queries, free moves of 0..5 references per query (the vehicle stays or
    moves forward up to 5 places; ``t_off`` = 0.001 otherwise), shortened at the most negative per-frame
    quality step if it is at least ``Qt`` (0.1), never below ``min_seq_length`` (5). The match is the state
    at the current query on the best path; the score row of S is the final Viterbi log-probability; the
    confidence is minus the path quality (smaller = more distinctive).

    Deviations from the authors' MATLAB code: no HybridNet/Places365 Caffe weights (use a torchvision VGG-16
    or ResNet state_dict; without weights only hog and sad run); conv5_3 is the VGG-16 layer (the code's
    layer 24 is conv4_3 in MATLAB's numbering, although its comment says conv-5); frames are decoded once at
    ``hog_width`` x ``hog_height`` with area filtering and the SAD and CNN inputs are resized from that (the
    code resizes each from the original with Lanczos, and MATLAB's antialiasing is matched by area filtering
    here); no dataset-specific initial crop (the code crops 20 rows at the top and 60 at the bottom for St
    Lucia); SAD values are not saturated at 127 (the code stores 0..255 values in int8); float64 instead of
    the code's int16 fixed point (which saturates over long sequences); the worst-process choice of each
    frame is used for that frame (the code offsets it when the sequence is shortened); a flat distance row
    gives epsilon observations instead of NaN; matching starts once ``min_seq_length`` queries are seen,
    over the frames available (the code waits for ``max_seq_length`` + 1 queries: set
    ``wait_full_window=true``); ``Rwindow`` defaults to 10, the paper's Nordland value (the code's default
    is 20, for St Lucia); the PR curve sweeps every confidence instead of 59 fixed thresholds.
    """

    name = "mpf"
    about = (
        "Multi-Process Fusion: SAD and HOG (and CNN conv5 features with `--set weights=FILE`) fused per "
        "frame, the most disagreeing process dropped, log-domain Viterbi over the last 20 queries (moves "
        "0–5 places)"
    )
    temporal = "yes (0–5 places per query)"
    list_order = 70
    summary = "Multi-Process Fusion: SAD + HOG (+ CNN with local weights), worst dropped, HMM search"
    #: its sad process is an exact uint8 SAD (`vprbench info` names the kernel)
    exact_sad = True
    sequential = True
    seeded = False
    options = {
        "processes": Option("auto", "'auto' or a comma list of cnn, cnnd, hog, sad"),
        **backbones.BACKBONE_OPTIONS,
        "Rwindow": Option(10, "agreement and quality window, references either side", low=0, high=100_000),
        **mpf_processes.PROCESS_OPTIONS,
        **viterbi.SEQUENCE_OPTIONS,
    }

    def check_config(self) -> None:
        processes = mpf_processes.select_processes(self.opts.processes, bool(self.opts.weights))
        if set(processes) & set(mpf_processes.CNN_PROCESSES):
            backbones.check_layer(self.opts.arch, self.opts.layer, "mpf")
        viterbi.check_sequence_options("mpf", **self.section(viterbi.SEQUENCE_OPTIONS))
        mpf_processes.check_process_options("mpf", **self.section(mpf_processes.PROCESS_OPTIONS))

    def section(self, table: dict[str, Option]) -> dict[str, Any]:
        """This method's values of the options in ``table``."""
        return {key: self.config[key] for key in table}

    @functools.cached_property
    def processes(self) -> tuple[str, ...]:
        return mpf_processes.select_processes(self.opts.processes, bool(self.opts.weights))

    @property
    def uses_cnn(self) -> bool:
        return any(p in mpf_processes.CNN_PROCESSES for p in self.processes)

    @functools.cached_property
    def network(self):
        return backbones.load_backbone(self.opts.arch, self.opts.layer, self.opts.weights, self.opts.device)

    def setup(self) -> None:
        if self.uses_cnn:
            self.network  # noqa: B018 (load the weights before any frame is decoded)

    def preprocess(self) -> Preprocess:
        return Preprocess(self.opts.hog_width, self.opts.hog_height, not self.uses_cnn, "area")

    def min_length(self) -> int:
        o = self.opts
        return viterbi.first_query(o.min_seq_length, o.max_seq_length, o.wait_full_window) + 1

    def max_unmatched(self, n_query: int) -> int:
        return min(n_query, self.min_length() - 1)

    def extract(self, images: np.ndarray, traverse, role: str) -> dict[str, np.ndarray]:
        import cv2

        o = self.opts
        grey = images if images.ndim == 3 else np.stack([cv2.cvtColor(i, cv2.COLOR_BGR2GRAY) for i in images])
        feats: dict[str, np.ndarray] = {}
        if "sad" in self.processes:
            with self.timer("sad"):
                feats["sad"] = mpf_processes.sad_process(grey, o.sad_width, o.sad_height, o.sad_patch)
        if "hog" in self.processes:
            with self.timer("hog"):
                feats["hog"] = mpf_processes.hog_features(grey, o.hog_cell)
        if self.uses_cnn:
            with self.timer("cnn"):
                feats.update(mpf_processes.cnn_processes(self.network, images, o.cnn_size, o.batch, o.device))
                if o.normalise:
                    feats["cnn"] = mpf_processes.zscore(feats["cnn"], role)
        return feats

    def match(self, reference_features, query_features) -> MatchResult:
        o = self.opts
        with self.timer("difference"):
            pairs = [(p, query_features[p], reference_features[p]) for p in self.processes]
            distances = [mpf_processes.process_distance(*pair) for pair in pairs]
        with self.timer("fusion"):
            fused = mpf_processes.fused_observations(distances, o.epsilon, o.obs_thresh, o.Rwindow)
        with self.timer("sequence"):
            search = self.section(viterbi.SEQUENCE_OPTIONS)
            scores, _, quality, valid = viterbi.sequence_search(fused, o.Rwindow, **search)
        return MatchResult.from_scores(scores, confidence=-quality, valid=valid)

    def model_size(self, n_ref: int) -> dict[str, int]:
        if not self.uses_cnn:
            return {"params": 0, "layers": 0, "neurons": 0}
        return backbones.backbone_size(backbones.build_backbone(self.opts.arch, self.opts.layer))
