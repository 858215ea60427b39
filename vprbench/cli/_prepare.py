"""What ``run`` and ``compare`` settle before any image is decoded: the settings, the options of
every method and the dataset, the pair, and every output location against every input."""

from __future__ import annotations

import functools
import os
from pathlib import Path
from typing import Any, Callable

import click

from vprbench.cli._options import PairChoice
from vprbench.core.errors import UserError
from vprbench.data.pairing import (
    _arg_inputs,
    _pair_inputs,
    dataset_option_defaults,
    method_config,
    resolve_pair,
)


def handle_errors(func: Callable) -> Callable:
    """A command wrapper that shows a :class:`UserError` as click's one-line error (exit 2)."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except UserError as exc:
            raise click.ClickException(str(exc)) from None

    return wrapper


def route_set_options(
    names, choice: PairChoice, dataset_keys: dict | None = None
) -> tuple[dict[str, dict], dict]:
    """Route ``--set`` options: each method gets the keys it has (a ``method.`` key must belong to
    at least one), the dataset and the query resampling the rest (``dataset_keys``: their defaults,
    when the caller has them); the one routing of ``run``, ``compare`` and ``compare
    --seeds/--workers``. Returns (each method's keys, the dataset's)."""
    from vprbench.core.config import parse_set_options, split_set_options
    from vprbench.core.registry import method_class

    defaults = {name: method_class(name).default_config for name in names}
    union: dict[str, Any] = {}
    for name in names:
        union.update(defaults[name])
    which = f"method {names[0]!r}" if len(names) == 1 else f"any of the compared methods ({', '.join(names)})"
    if dataset_keys is None:
        dataset_keys = dataset_option_defaults(choice.dataset_name, choice.reference, choice.query)
    method_over, dataset_over = split_set_options(
        parse_set_options(choice.set_options), union, dataset_keys, methods=which
    )
    per_method = {name: {k: v for k, v in method_over.items() if k in defaults[name]} for name in names}
    return per_method, dataset_over


def _configs_and_pair(names, choice: PairChoice):
    """The configurations (:func:`route_set_options`) and the pair: shared by ``run`` and
    ``compare``. ``--seed`` also seeds the dataset (its ``seed`` option, e.g. synthetic's world) and
    the query resampling (``resample_seed``) unless those are set with ``--set``."""
    c = choice
    dataset_keys = dataset_option_defaults(c.dataset_name, c.reference, c.query)
    per_method, dataset_over = route_set_options(names, choice, dataset_keys)
    for key in ("seed", "resample_seed"):
        if key in dataset_keys:
            dataset_over.setdefault(key, c.seed)
    configs = {name: method_config(name, per_method[name], c.device) for name in names}
    pair = resolve_pair(
        c.dataset_name,
        c.root,
        c.reference,
        c.query,
        c.tolerance,
        c.ground_truth,
        c.clip_ground_truth,
        dataset_over,
    )
    return configs, pair


def _check_run_settings(seed: int, tolerance: float | None) -> None:
    """Seed and tolerance, before anything is read (the tolerance's unit is checked with the pair)."""
    from vprbench.api.method import check_seed
    from vprbench.data.dataset import check_tolerance

    check_seed(seed, "--seed", "--seed 0")
    if tolerance is not None:
        check_tolerance(tolerance, "frames or metres")


def _check_model_files(configs: dict[str, dict], force: bool, inputs: list, out: Path) -> None:
    """``save_model`` paths follow the output rules: new, or (--force) a model file vprbench wrote."""
    from vprbench.core.output import check_new_file
    from vprbench.core.result_marker import is_vprbench_npz

    seen: dict[str, str] = {}
    for name, config in configs.items():
        path = config.get("save_model")
        if not path or not isinstance(path, str):
            continue
        key = os.path.realpath(path)
        if key in seen:
            raise UserError(
                f"--set save_model={path}: both {seen[key]!r} and {name!r} would write it; "
                "run them one at a time with a path each"
            )
        seen[key] = name
        check_new_file(path, force, inputs, recognise=is_vprbench_npz, what="save_model", outputs=[out])


def _check_chosen_output(out: Path, force: bool, inputs: list) -> None:
    """:func:`~vprbench.core.output_checks.check_output` of the first free name at ``out`` that
    vprbench chose: a name another run filled between the choice and the check (two runs started
    in the same second) moves the check to the next free one, as the writer then moves the result."""
    from vprbench.core.output import first_free
    from vprbench.core.output_checks import check_output

    while True:
        candidate = first_free(out)
        try:
            check_output(candidate, force, inputs)
            return
        except UserError:
            if not os.path.lexists(candidate):  # a real refusal, not a name taken meanwhile
                raise


def _prepare(
    out: Path,
    force: bool,
    names,
    choice: PairChoice,
    runs: int = 1,
    query_factor: int = 1,
    k: int = 10,
    chosen: bool = False,
    stream: bool | None = None,
):
    """Resolve configurations and pair, then check the output once against every input (the one
    :func:`~vprbench.core.output_checks.check_output` of the command: the writer is told it was
    done), the ``save_model`` paths, the free space for ``runs`` run folders (queries up to
    ``query_factor`` times longer, ``k`` retrievals each) and the memory: all before any image is
    decoded. A name vprbench ``chosen`` (no --output) that another run took meanwhile is no error:
    the check looks at the next free name beside it, where the result will go
    (:class:`vprbench.core.output.FreeName`). Each method is instantiated here once (its options and
    seed checked), and that instance is the first pass of its run (``run_method(first=...)``).
    Returns (configs, pair, inputs, the id of the result --force may replace, the instances)."""
    from vprbench.core.output_checks import check_free_space, check_output, result_id
    from vprbench.core.registry import method_class
    from vprbench.results.exports import run_size_estimate

    configs, pair = _configs_and_pair(names, choice)
    inputs = _arg_inputs(choice.root, choice.reference, choice.query, choice.ground_truth)
    inputs += _pair_inputs(pair, configs)
    if chosen:
        _check_chosen_output(out, force, inputs)
    else:
        check_output(out, force, inputs)
    _check_model_files(configs, force, inputs, out)
    size = run_size_estimate(len(pair.query) * query_factor, len(pair.reference), k)
    check_free_space(out, runs * size)
    methods = {name: method_class(name)(seed=choice.seed, **configs[name]) for name in names}
    check_memory(configs, len(pair.query) * query_factor, len(pair.reference), stream, methods)
    return configs, pair, inputs, result_id(out), methods


def check_memory(
    configs: dict[str, dict],
    n_query: int,
    n_ref: int,
    stream: bool | None = None,
    methods: dict[str, Any] | None = None,
) -> None:
    """Refuse, before any allocation, a method whose run cannot fit in the memory this machine has
    available (``MemAvailable``), by the one estimate of :func:`vprbench.api.streaming.estimate_memory`
    (S whole, or streamed: ``stream`` as ``--stream``); one line that says how much and why.
    ``methods``: instances already made (their frame size is read from them, none is made here)."""
    from vprbench.api.streaming import estimate_memory
    from vprbench.core.registry import method_class
    from vprbench.sweep.engine import frame_bytes, mem_available

    for name, config in configs.items():
        made = (methods or {}).get(name)
        cls = method_class(name) if made is None else type(made)
        estimate = estimate_memory(cls, n_query, n_ref, frame_bytes(name, config, made), stream)
        available = mem_available()
        if available is None or estimate.bytes <= available:
            continue
        if estimate.scores == "dense" and cls.streams:
            fix = "drop --no-stream (streamed, the scores take one block)"
        elif estimate.scores == "dense":
            fix = (
                f"use a shorter pair (e.g. --set dataset.length=...): {name} does not stream its scores "
                f"(vprbench info {name}: streams: no), so S is held whole"
            )
        else:
            fix = "use a shorter pair (e.g. --set dataset.length=...) or a machine with more memory"
        raise UserError(
            f"method {name} needs about {estimate.describe()} for {n_query} queries x "
            f"{n_ref} references, but {available / 2**30:.1f} GiB are available; {fix}"
        )
