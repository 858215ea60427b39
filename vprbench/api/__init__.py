"""The plugin kit: everything a method or dataset plugin imports, from one place.

A minimal method needs one line, ``from vprbench.api import MatchResult, Method, Option,
register_method``; the built-in plugins in ``vprbench/methods/`` and ``vprbench/datasets/`` import
vprbench only from here, from ``vprbench.api.<module>`` for a helper of one kind of method, and from
the pure kernels of ``vprbench.algorithms``. The modules of this package are what a method is:
``method`` (Method, MatchResult), ``patchnorm``, ``sequence`` (the SeqSLAM back end), ``torchtrain``,
``learned_method``, ``external_base``, ``command``, ``seqsearch``, ``streaming``, ``descriptor_match``.
Nothing here does work at import time.
"""

from __future__ import annotations

from vprbench.algorithms.resize import Preprocess
from vprbench.api.descriptor_match import match_descriptor_sets, topk_of_rows
from vprbench.api.external_base import ExternalMethod, metric_option, shared_options, simple_descriptors
from vprbench.api.learned_method import (
    LEARNED_OPTIONS,
    GeMFCMethod,
    LearnedMethod,
    gem_fc_options,
    input_size,
)
from vprbench.api.method import KEEP_SCORES_LIMIT, MatchResult, Method, rank_width
from vprbench.api.patchnorm import PATCH_NORMALISED_OPTIONS, PatchNormalised
from vprbench.api.seqsearch import DifferenceRows
from vprbench.api.sequence import SequenceBackEnd, sequence_options
from vprbench.api.streaming import best_outside
from vprbench.api.torchtrain import TRAIN_OPTIONS, FlyNetSoftmax, TorchMethod
from vprbench.core.errors import UserError
from vprbench.core.options import Option
from vprbench.core.registry import register_dataset, register_method
from vprbench.core.suggest import did_you_mean
from vprbench.data.cache import traverse_cache_key
from vprbench.data.dataset import Dataset
from vprbench.data.hloc_features import is_hloc_spec, load_hloc_descriptors
from vprbench.data.precomputed import is_object_npy, read_precomputed
from vprbench.data.traverse import IMAGE_SUFFIXES, Traverse, natural_key, read_image
from vprbench.data.weights import MIXVPR_FILE
from vprbench.groundtruth.groundtruth import GroundTruth, load_ground_truth, vprbench_reference_sets
from vprbench.groundtruth.gtfiles import read_npz_matrix, read_plain_npy

__all__ = [
    # a method
    "Method",
    "MatchResult",
    "Option",
    "Preprocess",
    "UserError",
    "register_method",
    "KEEP_SCORES_LIMIT",
    "rank_width",
    "best_outside",
    "match_descriptor_sets",
    "topk_of_rows",
    # base classes and their options
    "PatchNormalised",
    "PATCH_NORMALISED_OPTIONS",
    "SequenceBackEnd",
    "sequence_options",
    "DifferenceRows",
    "TorchMethod",
    "FlyNetSoftmax",
    "TRAIN_OPTIONS",
    "LearnedMethod",
    "GeMFCMethod",
    "LEARNED_OPTIONS",
    "gem_fc_options",
    "input_size",
    "ExternalMethod",
    "metric_option",
    "shared_options",
    "simple_descriptors",
    # a dataset
    "Dataset",
    "Traverse",
    "GroundTruth",
    "register_dataset",
    "load_ground_truth",
    "vprbench_reference_sets",
    "read_npz_matrix",
    "read_plain_npy",
    "read_image",
    "natural_key",
    "IMAGE_SUFFIXES",
    "did_you_mean",
    # inputs other tools wrote
    "traverse_cache_key",
    "is_hloc_spec",
    "load_hloc_descriptors",
    "is_object_npy",
    "read_precomputed",
    "MIXVPR_FILE",
]
