"""The plan of ``run`` (one cell) and of ``compare`` (plain, ``--robustness``, ``--seeds``) from their
flags: every check of compare's flags in one place, then the same method variants, pairs and seeds
as the equivalent sweep spec, so that both give equal cells."""

from __future__ import annotations

from pathlib import Path

from vprbench.cli._options import PairChoice
from vprbench.core.errors import UserError
from vprbench.run.plan import Plan


def compare_plan(
    names: list[str],
    choice: PairChoice,
    *,
    robustness: bool = False,
    seeds: str | list[int] | None = None,
    repeats: int = 1,
    warmup: int = 1,
    no_cache: bool = False,
    recall_at: tuple[int, ...] = (1, 5, 10),
    checked: bool = False,
    n_query: int | None = None,
) -> Plan:
    """The plan of ``compare --method NAME... [--robustness] [--seeds SEEDS]``: ``--set`` routed as
    for every command (each method the keys it has, the dataset the rest), ``--seed`` also seeding
    the dataset and the query resampling where it differs from their defaults (as the runs of a
    plain compare do), and ``--seeds`` (its text, or the seeds parsed) None: one run per method with
    ``--seed``. The plan's ``source`` is the equivalent sweep spec (its ``raw`` the TOML that says
    the same). ``checked``: the caller made an instance of each method with its options
    (``_prepare``); ``n_query``: the query's length, where the caller built the pair."""
    from vprbench.cli._prepare import route_set_options
    from vprbench.data.pairing import dataset_option_defaults
    from vprbench.sweep.conditions import with_conditions
    from vprbench.sweep.planning import spec_plan
    from vprbench.sweep.spec import Spec
    from vprbench.sweep.spec_parse import method_variants, pair_specs, parse_seeds

    keys = dataset_option_defaults(choice.dataset_name, choice.reference, choice.query)
    per_method, dataset_over = route_set_options(names, choice, keys)
    for key in ("seed", "resample_seed"):
        if key in keys and key not in dataset_over and keys[key] != choice.seed:
            dataset_over[key] = choice.seed
    methods = []
    for i, name in enumerate(names):
        entry = {"name": name, "options": per_method[name]}
        methods += method_variants(entry, i, choice.device, checked)
    entry = {
        "dataset": choice.dataset_name,
        "root": choice.root,
        "reference": choice.reference,
        "query": choice.query,
        "tolerance": choice.tolerance,
        "ground_truth": choice.ground_truth,
        "clip_ground_truth": bool(choice.clip_ground_truth),
        "options": dataset_over,
    }
    entry = {k: v for k, v in entry.items() if v is not None}
    pairs = pair_specs(entry, 0, Path.cwd())
    if robustness:
        pairs = with_conditions(pairs, n_query)
    seed_list = [choice.seed] if seeds is None else parse_seeds(seeds) if isinstance(seeds, str) else seeds
    sweep = {"seeds": seed_list, "repeats": repeats, "warmup": warmup, "cache": not no_cache}
    sweep.update(recall_at=list(recall_at), **({"robustness": True} if robustness else {}))
    raw = {
        "sweep": sweep,
        "method": [{"name": m.name, "options": m.options} for m in methods],
        "pair": [entry],
    }
    spec = Spec(
        methods, pairs, seed_list, repeats, warmup, not no_cache, "compare", "", raw, tuple(recall_at)
    )
    return spec_plan(spec, one_run_per_method=seeds is None, seed=choice.seed)


def run_plan(
    name: str,
    choice: PairChoice,
    *,
    threads: int | None = None,
    stream: bool | None = None,
    repeats: int = 1,
    warmup: int = 1,
    no_cache: bool = False,
    recall_at: tuple[int, ...] = (1, 5, 10),
) -> Plan:
    """The plan of ``run --method NAME``: the one cell of a one-method :func:`compare_plan` (after
    ``_prepare`` made the method's instance), with ``--threads`` and ``--stream`` as given (the one
    run chooses its threads itself when None)."""
    from dataclasses import replace

    flags = {"repeats": repeats, "warmup": warmup, "no_cache": no_cache, "recall_at": recall_at}
    plan = compare_plan([name], choice, checked=True, **flags)
    return replace(plan, settings=replace(plan.settings, threads=threads, stream=stream))


def check_compare(method_names, robustness, choice, threads, stream, blocks, sweep: dict):
    """Every check of ``compare``'s flags, in one place, before anything is read: returns the
    methods, the --blocks cluster ({} without), the --robustness seeds (None without --seeds) and
    the executor's options (None: a compare folder from this process; else a sweep folder, or with
    --robustness the Dask cluster of --workers/--scheduler), taking --workers/--scheduler out of
    ``sweep`` when --blocks uses them."""
    from vprbench.cli._pair_cluster import check_split
    from vprbench.cli._prepare import _check_run_settings
    from vprbench.core.registry import list_methods, method_class

    _check_run_settings(choice.seed, choice.tolerance)
    # --blocks with --workers/--scheduler: each run's query blocks on the cluster, not a sweep
    cluster = {} if blocks is None else blocks_cluster(sweep, robustness)
    twice = sorted({n for n in method_names if method_names.count(n) > 1})
    if twice:
        raise UserError(
            f"--method {twice[0]} is given more than once; a compare runs each method once, under one "
            "label: give each method once (to compare settings of one method, use vprbench sweep with "
            "variants)"
        )
    names = list(dict.fromkeys(method_names)) or [
        n for n in list_methods() if method_class(n).in_default_compare
    ]
    check_split(stream, blocks, cluster.get("workers"), cluster.get("scheduler"), names)
    parallel = any(v is not None for k, v in sweep.items() if k not in ("scheduler_timeout", "oversubscribe"))
    if threads is not None and (robustness or parallel):
        raise UserError(
            f"--threads {threads} applies to a plain compare's runs; with --robustness or --seeds, "
            "--workers, --scheduler the runs choose their own (each worker its share of the cores): "
            "drop --threads"
        )
    if stream is not None and (robustness or parallel):
        flag = "--stream" if stream else "--no-stream"
        raise UserError(
            f"{flag} applies to a plain compare's runs; with --robustness or --seeds, --workers, "
            "--scheduler each run streams where its method can and S is large: drop " + flag
        )
    seeds = None
    if robustness:
        from vprbench.cli.robustness import robustness_seeds
        from vprbench.run.robustness import method_set

        names = method_set(names)
        seeds = robustness_seeds(**sweep)
    on_cluster = sweep.get("workers") is not None or bool(sweep.get("scheduler"))
    if not (on_cluster or (parallel and not robustness)):
        return names, cluster, seeds, None
    from vprbench.sweep.engine import SweepOptions, check_parallel

    executor = SweepOptions(sweep.get("workers"), sweep.get("scheduler"))
    executor.oversubscribe = bool(sweep.get("oversubscribe"))
    if sweep.get("scheduler_timeout") is not None:
        executor.scheduler_timeout = sweep["scheduler_timeout"]
    if robustness:  # (the sweep engine checks its own)
        check_parallel(executor)
    return names, cluster, seeds, executor


def blocks_cluster(sweep: dict, robustness: bool) -> dict:
    """``compare --blocks``: take --workers/--scheduler/--scheduler-timeout out of ``sweep`` (they
    then split each run's queries instead of running a sweep); {} without a cluster."""
    workers, scheduler = sweep.get("workers"), sweep.get("scheduler")
    if robustness or sweep.get("seeds") or sweep.get("bootstrap"):
        raise UserError(
            "--blocks splits one pair's queries into blocks (on --workers/--scheduler if given); "
            "--robustness, --seeds and --bootstrap run whole runs: drop --blocks or those"
        )
    if workers is None and not scheduler:
        return {}
    timeout = sweep.pop("scheduler_timeout", None)
    for key in ("workers", "scheduler", "oversubscribe"):
        sweep.pop(key, None)
    return {"workers": workers, "scheduler": scheduler, "timeout": timeout}
