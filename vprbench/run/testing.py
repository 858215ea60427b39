"""The conformance checks every method and dataset must pass, importable by any plugin package.

Each check is a plain function ``check(name, workdir)`` that raises ``AssertionError`` with a
message when the plugin breaks the contract. Three ways to run them:

- ``vprbench check NAME...`` from the command line;
- in a plugin package's own pytest suite::

      from vprbench.run.testing import conformance_test
      test_conformance = conformance_test(methods=["my-method"], datasets=["my-data"])

- :func:`run_checks` from Python, which returns one :class:`CheckResult` per check.

Methods are run on the embedded Nordland-100 pair (no files needed): an easy pair (query =
reference) and a hard one (60 winter queries against 100 summer references, so a transposed S
shows). A method that needs files writes them in its ``conformance_config``.
"""

from __future__ import annotations

import functools
import json
import tempfile
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from vprbench.api.method import Method
from vprbench.core.config import config_name
from vprbench.core.errors import UserError
from vprbench.core.registry import dataset_class, method_class
from vprbench.data.dataset import Dataset
from vprbench.data.traverse import DatasetPair
from vprbench.groundtruth.groundtruth import GroundTruth

Check = Callable[[str, Path], None]


@dataclass
class CheckResult:
    """The outcome of one check on one plugin: ``error`` is None when it passed."""

    kind: str
    name: str
    check: str
    error: str | None

    @property
    def passed(self) -> bool:
        return self.error is None


# ---- pairs ----------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=1)
def easy_pair() -> DatasetPair:
    """Query = reference (real frames): every matched query must be exactly right."""
    from vprbench.core.registry import get_dataset

    ref = get_dataset("nordland-100").traverse("summer")
    return DatasetPair("nordland-100", ref, ref, GroundTruth.frame_tolerance(len(ref), len(ref), 0))


@functools.lru_cache(maxsize=1)
def hard_pair() -> DatasetPair:
    """Summer references against 60 winter queries: n_query != n_ref catches a transposed S."""
    from vprbench.core.registry import get_dataset

    data = get_dataset("nordland-100")
    ref, qry = data.traverse("summer"), data.traverse("winter").subset(range(20, 80))
    gt = GroundTruth.frame_tolerance(len(qry), len(ref), 2, query_to_ref=qry.original_index)
    return DatasetPair("nordland-100", ref, qry, gt)


def _run(name: str, pair: DatasetPair, workdir: Path, seed: int):
    from vprbench.run.runner import run_method

    config = method_class(name).conformance_config(workdir, pair)
    return run_method(name, config, pair, seed=seed, warmup=0)


# ---- method checks --------------------------------------------------------------------------------


def method_declares_itself(name: str, workdir: Path) -> None:
    cls = method_class(name)
    assert issubclass(cls, Method) and cls.name == name, f"{cls!r} is not a Method named {name!r}"
    info = cls.describe()
    assert info["summary"] and info["doc"], "a method documents itself (summary and docstring)"
    assert {"extract", "match"} <= set(info["stages"]), "stages include extract and match"
    json.dumps(info["defaults"])
    assert all(not isinstance(v, dict) for v in info["defaults"].values()), "options are flat"
    size = cls().model_size(1000)
    assert set(size) >= {"params", "layers", "neurons"}, "model_size gives params, layers, neurons"
    assert all(isinstance(v, int) and v >= 0 for v in size.values()), "model sizes are ints >= 0"


def method_config_round_trip(name: str, workdir: Path) -> None:
    cls = method_class(name)
    method = cls(seed=3)
    again = cls(seed=3, **json.loads(json.dumps(method.config)))
    assert again.config == method.config and again.label == method.label == name, "config round trip"
    for key, default in sorted(cls.default_config.items()):
        if isinstance(default, bool):
            changed = cls(**{key: not default})
            assert changed.label == config_name(name, changed.config, cls.default_config) != name
            break
    try:
        cls(**{"no_such_option_": 1})
    except UserError:
        pass
    else:
        raise AssertionError("an unknown option must be a UserError")


def method_result_shape_and_determinism(name: str, workdir: Path) -> None:
    pair = hard_pair()
    first, second = _run(name, pair, workdir, 7), _run(name, pair, workdir, 7)
    n_query, n_ref = len(pair.query), len(pair.reference)
    res = first.result
    assert res.best.shape == (n_query,) and res.confidence.shape == (n_query,), "one match per query"
    if res.scores is not None:
        assert res.scores.shape == (n_query, n_ref), f"S is {res.scores.shape}, expected {(n_query, n_ref)}"
        matched = res.best >= 0
        assert np.isfinite(res.scores[matched]).all(), "S is finite in the rows of matched queries"
        assert (res.scores[~matched] == -np.inf).all(), "S is -inf in the rows of unmatched queries"
    assert np.array_equal(res.best, second.result.best), "same seed, same matches"
    assert np.array_equal(res.confidence, second.result.confidence), "same seed, same confidences"
    assert np.isfinite(res.confidence[res.best >= 0]).all(), "matched queries have finite confidence"
    assert (res.confidence[res.best < 0] == -np.inf).all(), "unmatched queries have confidence -inf"
    for key in ("auc_pr", "recall_at_1", "max_f1"):
        assert 0.0 <= first.metrics[key] <= 1.0, f"{key} in [0, 1]"
    assert first.timing["extract_s"] > 0 and first.timing["match_s"] > 0, "stages are timed"
    if not method_class(name).seeded:
        other = _run(name, pair, workdir, 8)
        assert np.array_equal(res.best, other.result.best), "seeded = False, yet the seed changed matches"


def method_recalls_every_place_when_query_is_reference(name: str, workdir: Path) -> None:
    pair = easy_pair()
    run = _run(name, pair, workdir, 0)
    res, n = run.result, len(pair.query)
    matched = res.best >= 0
    assert (res.best[matched] == np.flatnonzero(matched)).all(), "query = reference: exact matches"
    assert (~matched).sum() <= run.method.max_unmatched(n), "no more unmatched queries than declared"
    assert abs(run.metrics["recall_at_1"] - matched.mean()) < 1e-12


def method_takes_resampled_queries(name: str, workdir: Path) -> None:
    """Reverse, pauses and speed 1.5 at once: no crash and a valid result."""
    from vprbench.data.resample import resample_pair

    pair = resample_pair(hard_pair(), {"speed": 1.5, "reverse": True, "pauses": 2, "pause_length": 4})
    run = _run(name, pair, workdir, 0)
    assert run.result.best.shape == (len(pair.query),)
    assert 0.0 <= run.metrics["auc_pr"] <= 1.0


METHOD_CHECKS: tuple[Check, ...] = (
    method_declares_itself,
    method_config_round_trip,
    method_result_shape_and_determinism,
    method_recalls_every_place_when_query_is_reference,
    method_takes_resampled_queries,
)


# ---- dataset checks -------------------------------------------------------------------------------


def _dataset(name: str, workdir: Path) -> Dataset:
    cls = dataset_class(name)
    return cls(**(cls.example(workdir) or {}))


def dataset_declares_itself(name: str, workdir: Path) -> None:
    cls = dataset_class(name)
    info = cls.describe()
    assert info["summary"] and info["needs"] and info["looks_in"], "summary, needs and looks_in are set"
    assert cls.default_reference in cls.traverses and cls.default_query in cls.traverses
    assert cls.tolerance_unit in ("frames", "metres", "file")


def dataset_default_pair_loads(name: str, workdir: Path) -> None:
    from vprbench.algorithms.resize import Preprocess
    from vprbench.data.images import load_traverse

    pair = _dataset(name, workdir).pair()
    assert len(pair.reference) > 0 and len(pair.query) > 0, "both traverses have frames"
    gt = pair.ground_truth
    assert gt.n_query == len(pair.query) and gt.n_ref == len(pair.reference), "ground truth fits the pair"
    assert gt.has_positive.any(), "some query has a true reference"
    if not dataset_class(name).has_images:
        assert pair.query.descriptors and pair.reference.descriptors, "descriptors are given"
        json.dumps(pair.config, default=str)
        return
    images = load_traverse(pair.query, Preprocess(width=16, height=8, interpolation="area"))
    assert images.shape == (len(pair.query), 8, 16) and images.dtype == np.uint8
    json.dumps(pair.config, default=str)


def dataset_unknown_traverse_is_a_user_error(name: str, workdir: Path) -> None:
    try:
        _dataset(name, workdir).pair(reference="no-such-traverse")
    except UserError as exc:
        assert "no traverse" in str(exc), f"message should say 'no traverse': {exc}"
    else:
        raise AssertionError("an unknown traverse must be a UserError")


DATASET_CHECKS: tuple[Check, ...] = (
    dataset_declares_itself,
    dataset_default_pair_loads,
    dataset_unknown_traverse_is_a_user_error,
)


# ---- running --------------------------------------------------------------------------------------


def checks_for(
    methods: list[str] | tuple[str, ...] = (), datasets: list[str] | tuple[str, ...] = ()
) -> list[tuple[str, str, Check]]:
    """``(kind, name, check)`` for every check of the named plugins (names are validated)."""
    for name in methods:
        method_class(name)  # an unknown name is a UserError that lists the choices
    for name in datasets:
        dataset_class(name)
    return [("method", n, c) for n in methods for c in METHOD_CHECKS] + [
        ("dataset", n, c) for n in datasets for c in DATASET_CHECKS
    ]


def run_checks(
    methods: list[str] | tuple[str, ...] = (),
    datasets: list[str] | tuple[str, ...] = (),
    on_result: Callable[[CheckResult], None] | None = None,
) -> list[CheckResult]:
    """Run every check of the named plugins, each in a fresh scratch folder; never raises for a failure."""
    results = []
    for kind, name, check in checks_for(methods, datasets):
        with tempfile.TemporaryDirectory(prefix="vprbench-check-") as tmp:
            try:
                check(name, Path(tmp))
                error = None
            except AssertionError as exc:
                error = str(exc) or "assertion failed: " + traceback.format_exc(limit=-1).strip()
            except Exception as exc:  # a crash is a failed check, reported with its type
                error = f"{type(exc).__name__}: {exc}"
        result = CheckResult(kind, name, check.__name__, error)
        results.append(result)
        if on_result:
            on_result(result)
    return results


def conformance_test(
    methods: list[str] | tuple[str, ...] = (), datasets: list[str] | tuple[str, ...] = ()
) -> Any:
    """A pytest test function, parametrised over every check of the named plugins.

    Assign it in a test module: ``test_conformance = conformance_test(methods=["my-method"])``.
    """
    import pytest

    cases = checks_for(methods, datasets)

    @pytest.mark.parametrize("kind,name,check", cases, ids=[f"{k}:{n}:{c.__name__}" for k, n, c in cases])
    def test_conformance(kind: str, name: str, check: Check, tmp_path: Path) -> None:
        check(name, tmp_path)

    return test_conformance
