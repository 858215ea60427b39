"""Running one method on one pair: decode, warm up, time the repeats, evaluate."""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

from vprbench.api.method import MatchResult, Method, rank_width, ranking_width
from vprbench.api.streaming import (
    check_can_split,
    match_streamed,
    query_block_count,
    ticking_map,
    use_streaming,
)
from vprbench.core.registry import method_class
from vprbench.core.threads import applied_counts, set_torch_threads, thread_policy
from vprbench.core.timing import StageTimer, load_average, peak_rss_mb, reset_peak_rss, rss_mb, summarise
from vprbench.data.images import load_traverse
from vprbench.data.traverse import DatasetPair
from vprbench.results.evaluate import DEFAULT_RECALL_AT, SPEC_VERSION, PRCurve, evaluate
from vprbench.results.exports import descriptor_pair, export_k, export_settings

ProgressFactory = Callable[[str, int], Callable[[int], None]]


@dataclass(frozen=True)
class RunSettings:
    """How every run of a command is made (``--seed``, ``--repeats``, ``--warmup``, ``--no-cache``,
    ``--recall-at``, ``--threads``, ``--stream``): settled once by the command line, handed to each
    run; the method options and ``--device`` are each method's config, ``--top-k`` the exports'."""

    seed: int = 0
    repeats: int = 1
    warmup: int = 1
    use_cache: bool = True
    recall_at: tuple[int, ...] = DEFAULT_RECALL_AT
    #: a count, a record of :func:`vprbench.core.threads.resolve_threads`, or None (chosen per run)
    threads: int | dict[str, Any] | None = None
    stream: bool | None = None


@dataclass
class RunResult:
    """Everything a run folder is written from."""

    method: Method
    pair: DatasetPair
    result: MatchResult
    metrics: dict[str, Any]
    curve: PRCurve
    correct: np.ndarray
    timing: dict[str, Any]
    model: dict[str, int]
    settings: dict[str, Any] = field(default_factory=dict)
    #: load averages (1, 5, 15 min) when the run started and ended: config.json's provenance
    load: dict[str, Any] = field(default_factory=dict)
    #: (reference, query) float32 descriptors for descriptors/, when the method has them
    descriptors: tuple[np.ndarray, np.ndarray] | None = None
    #: the multi-match PR curve (None when the method does not keep S)
    multi_curve: PRCurve | None = None


def _load_images(
    method: Method, pair: DatasetPair, use_cache: bool, progress: ProgressFactory | None
) -> tuple[Any, Any, float]:
    prep = method.preprocess()
    if prep is None:
        return None, None, 0.0
    start = time.perf_counter()
    images = []
    for role, trav in (("reference", pair.reference), ("query", pair.query)):
        tick = progress(f"decoding {role} ({trav.name})", len(trav)) if progress else None
        images.append(load_traverse(trav, prep, use_cache=use_cache, progress=tick))
    return images[0], images[1], time.perf_counter() - start


def run_method(
    method_name: str,
    config: dict[str, Any],
    pair: DatasetPair,
    settings: RunSettings | None = None,
    progress: ProgressFactory | None = None,
    first: Method | None = None,
    blocks: int | None = None,
    executor: Any = None,
    **fields: Any,
) -> RunResult:
    """Run ``method_name`` with ``config`` on ``pair`` by ``settings`` (:class:`RunSettings`, any of
    whose fields ``fields`` replaces, e.g. ``warmup=0``): ``warmup`` untimed and ``repeats`` timed runs.

    Each repeat builds a fresh method instance from the same seed, so training is timed every time
    and the results are identical; the metrics come from the last repeat. Methods rank the top K of
    the exports (:func:`vprbench.results.exports.export_k`, ``--top-k``) or the largest recall@K, whichever
    is larger, so both are exact without S. Torch, BLAS, OpenCV and vprbench's own pools use
    ``threads`` threads (a count, a record of :func:`vprbench.core.threads.resolve_threads` chosen once for
    several runs, or None: chosen now), recorded in ``settings["threads"]``.

    Images are decoded (and resized) once, before the passes, and every pass reuses them; each pass
    (warm-up or timed) builds, trains and matches anew, because training is part of the timed
    ``extract`` stage.

    ``stream``: True scores S in blocks and keeps each query's top-K only
    (:func:`vprbench.api.streaming.match_streamed`; a method that cannot is a UserError), False keeps
    the method's own ``match``, None (default) streams where the method can and S would exceed
    ``KEEP_SCORES_LIMIT`` entries. ``settings["scores"]`` records which.

    ``first``: the instance of the first pass, made by the caller from the same ``config`` and
    ``seed`` (the command line makes it while it checks the options and the memory), so that a
    method is instantiated once per pass and never once more for its checks.

    ``blocks`` (``--blocks``) splits the queries into that many blocks and ``executor`` (a
    :class:`vprbench.sweep.dask_pair.DaskBlocks`: ``--workers``/``--scheduler``) scores them
    elsewhere; either streams S (the method must score blocks) and gives the result of the same
    run in this process. ``settings["query_blocks"]`` records the count.
    """
    settings = replace(settings or RunSettings(), **fields)
    exports = export_settings()
    k = export_k(settings.recall_at, exports)
    with ranking_width(max(k, *settings.recall_at)), thread_policy(settings.threads) as policy:
        run = _run(
            method_name,
            config,
            pair,
            settings,
            progress,
            k,
            exports,
            policy["threads"],
            first,
            blocks,
            executor,
        )
        run.settings["threads"] = policy | applied_counts()
        return run


def _run(
    method_name, config, pair, settings: RunSettings, progress, k, exports, threads, first, blocks, executor
):
    seed, repeats, warmup, use_cache = settings.seed, settings.repeats, settings.warmup, settings.use_cache
    recall_at, stream = settings.recall_at, settings.stream
    cls = method_class(method_name)
    if first is not None and (type(first) is not cls or first.seed != seed):
        raise ValueError(f"first pass instance {first!r} is not method {method_name!r} with seed {seed}")
    split = blocks is not None or executor is not None
    if split:
        check_can_split(cls)
    streamed = split or use_streaming(cls, len(pair.query), len(pair.reference), stream)
    n_blocks = None
    load_start = load_average()
    per_run_peak = reset_peak_rss()
    rss_start = rss_mb()
    sync = _sync_for(config.get("device", cls.default_config.get("device", "cpu")))
    if first is None:
        probe = cls(seed=seed, timer=StageTimer(sync=sync), **config)
    else:
        probe = first
        probe.timer = StageTimer(sync=sync)
    probe.setup()
    probe.check_pair_lengths(len(pair.reference), len(pair.query))
    ref_images, query_images, decode_s = _load_images(probe, pair, use_cache, progress)
    samples: dict[str, list[float]] = {}
    result = None
    method = probe
    total = warmup + repeats
    tick = progress(f"running {probe.label}", total) if progress else None
    for i in range(total):
        if i == 0:
            method = probe
        else:
            method = cls(seed=seed, timer=StageTimer(sync=sync), **config)
            method.setup()
        set_torch_threads(threads)  # where the method imported torch since the pools were set
        timer = method.timer
        with timer("extract"):
            ref_feats = method.extract(ref_images, pair.reference, "reference")
            method.fit(ref_feats)
            query_feats = method.extract(query_images, pair.query, "query")
        with timer("match"):
            if streamed:
                bq = _block_query(method, ref_feats, query_feats, blocks, executor)
                n_blocks = query_block_count(method, ref_feats, query_feats, bq)
                # a bar of query blocks per pass (a large pair takes minutes)
                bar = progress(f"scoring {method.label} in blocks", n_blocks) if progress else None
                mapper = executor.map_blocks(bar) if executor is not None else bar and ticking_map(bar)
                result = match_streamed(
                    method, ref_feats, query_feats, k=rank_width(), block_query=bq, map_blocks=mapper
                )
            else:
                result = method.match(ref_feats, query_feats)
        if i >= warmup:
            for stage, seconds in timer.times.items():
                samples.setdefault(stage, []).append(seconds)
        if tick:
            tick(1)
    assert result is not None
    result.validate(len(pair.query), len(pair.reference), method.label)
    result.mark_unmatched()
    descriptors = None
    if exports.descriptors:
        descriptors = descriptor_pair(method, ref_feats, query_feats, len(pair.reference), len(pair.query))
    curves: dict[str, PRCurve] = {}
    metrics, curve, correct = evaluate(result, pair.ground_truth, recall_at, curves)
    stages = {stage: summarise(values) for stage, values in samples.items()}
    extract_s, match_s = stages["extract"]["median"], stages["match"]["median"]
    timing = {
        "extract_s": extract_s,
        "match_s": match_s,
        "per_query_s": (extract_s + match_s) / max(len(pair.query), 1),
        "extract_per_frame_s": extract_s / max(len(pair.reference) + len(pair.query), 1),
        "decode_s": decode_s,
        "peak_rss_mb": peak_rss_mb(),
        "peak_rss_scope": "this run" if per_run_peak else "process",
        "rss_start_mb": rss_start,
        "repeats": repeats,
        "warmup": warmup,
        "spread": {k: {s: v for s, v in stages[k].items() if s != "median"} for k in ("extract", "match")},
        "stages": stages,
    }
    return RunResult(
        method,
        pair,
        result,
        metrics,
        curve,
        correct,
        timing,
        model=method.model_size(len(pair.reference)),
        settings={
            "seed": seed,
            "repeats": repeats,
            "warmup": warmup,
            "cache": use_cache,
            "recall_at": list(recall_at),
            "metric_spec": SPEC_VERSION,
            "top_k": k,
            "descriptors": descriptors is not None,
            "scores": "streamed" if streamed else ("dense" if result.scores is not None else "own blocks"),
            **({"query_blocks": n_blocks} if split else {}),
        },
        load={"start": load_start, "end": load_average()},
        descriptors=descriptors,
        multi_curve=curves.get("multi"),
    )


def _block_query(
    method: Method, ref_feats: Any, query_feats: Any, blocks: int | None, executor: Any
) -> int | None:
    """Queries per block: ``blocks`` blocks, else the executor's choice, else the default."""
    n_query = method.feature_count(query_feats)
    if blocks is not None:
        return max(1, -(-n_query // max(1, int(blocks))))
    if executor is not None:
        return executor.block_query(method, n_query, method.feature_count(ref_feats))
    return None


def _sync_for(device: Any) -> Callable[[], None] | None:
    """``torch.cuda.synchronize`` for methods running on a GPU, so the clock sees finished work."""
    if str(device).startswith("cuda"):
        import torch

        return torch.cuda.synchronize
    return None
