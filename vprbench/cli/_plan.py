"""The plan of ``compare`` (plain, ``--robustness``, ``--seeds``) from its flags: the same method
variants, pairs and seeds as the equivalent sweep spec, so that both give equal cells."""

from __future__ import annotations

from pathlib import Path

from vprbench.cli._options import PairChoice
from vprbench.run.plan import Plan


def compare_plan(
    names: list[str],
    choice: PairChoice,
    *,
    robustness: bool = False,
    seeds: str | None = None,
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
    plain compare do), and ``--seeds`` None: one run per method with ``--seed``. The plan's
    ``source`` is the equivalent sweep spec (its ``raw`` the TOML that says the same). ``checked``:
    the caller made an instance of each method with its options (``_prepare``), ``n_query``: the
    query's length, where the caller built the pair."""
    from vprbench.cli._prepare import route_set_options
    from vprbench.data.pairing import dataset_option_defaults
    from vprbench.sweep.conditions import with_conditions
    from vprbench.sweep.planning import spec_plan
    from vprbench.sweep.spec import Spec, method_variants, pair_specs, parse_seeds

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
    seed_list = parse_seeds(seeds) if seeds is not None else [choice.seed]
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
    return spec_plan(spec, None if seeds is None else seed_list, choice.seed)
