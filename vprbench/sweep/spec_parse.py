"""Sweep specs from TOML: parsing and checking a spec into a :class:`~vprbench.sweep.spec.Spec`.

:func:`load_spec` reads a spec file (refusing what is missing, too large or not TOML) and
:func:`parse_spec` checks its tables, key by key, into method variants (:func:`method_variants`:
each ``[[method]]`` entry's options, grid and variants, checked against the method's options),
pairs (:func:`pair_specs`: each ``[[pair]]`` entry's grid, dataset options and query resamplings,
relative paths from the spec's folder; with ``robustness`` one pair per condition) and seeds
(:func:`parse_seeds`). Every mistake is one :class:`~vprbench.core.errors.UserError` naming the
table and key. The command line's ``compare`` builds its plan through the same functions.

The format (see ``benchmarks/sweep_example.toml`` for a commented example)::

    [sweep]                 # all optional
    seeds = "0-4"           # or [0, 1, 2], "0,1,2", or one integer
    repeats = 1             # timed runs per cell (timings: medians over them)
    warmup = 0              # untimed runs before them
    cache = true            # use the preprocessed-image cache
    recall_at = [1, 5, 10]  # the K of recall@K (recall@1 always)
    device = "cpu"          # for methods that take a device
    robustness = false      # every pair also under the standard query resamplings

    [[method]]
    name = "seqslam"
    options = { vmax = 1.2 }        # the same for every variant
    grid = { ds = [10, 20] }        # one variant per combination: seqslam[ds=10,...], seqslam[ds=20,...]
    # variants = [{ ds = 10 }, { ds = 20, vmin = 0.8 }]   # or an explicit list

    [[pair]]
    name = "summer-winter"          # optional: the label in reports
    dataset = "nordland-100"
    reference = "summer"
    query = "winter"
    tolerance = 2                   # optional: the dataset's default
    options = { length = 100 }      # dataset options, the query resamplings (speed, ...) included
    grid = { speed = [1, 2] }       # one pair per combination
    # robustness = true             # this pair also under the standard query resamplings
    # root = "../data/gardens_point_walking"   # relative paths: from the spec file's folder
    # ground_truth = "gt.npy"
    # clip_ground_truth = false
"""

from __future__ import annotations

import itertools
import re
from pathlib import Path
from typing import Any

from vprbench.api.method import check_seed
from vprbench.core.errors import UserError
from vprbench.results.evaluate import DEFAULT_RECALL_AT, parse_recall_at
from vprbench.sweep.limits import check_seed_count, check_variant_count
from vprbench.sweep.spec import MethodVariant, PairSpec, Spec

#: the keys each table of a spec may have
SWEEP_KEYS = ("seeds", "seed", "repeats", "warmup", "cache", "device", "name", "recall_at", "robustness")
METHOD_KEYS = ("name", "options", "grid", "variants")
PAIR_KEYS = (
    "name",
    "dataset",
    "root",
    "reference",
    "query",
    "tolerance",
    "ground_truth",
    "clip_ground_truth",
    "options",
    "grid",
    "robustness",
)


def parse_seeds(value: Any) -> list[int]:
    """Seeds from ``"0-4"``, ``"0,1,2"``, ``"0-2,7"``, a list of integers or one integer."""
    if isinstance(value, bool):
        raise UserError(f"seeds: expected integers such as 0-4 or 0,1,2, got {value!r}")
    if isinstance(value, int):
        items: list[Any] = [value]
    elif isinstance(value, (list, tuple)):
        items = list(value)
    elif isinstance(value, str):
        items = []
        for part in filter(None, (p.strip() for p in value.split(","))):
            m = re.fullmatch(r"(\d+)\s*-\s*(\d+)", part)
            if m:
                lo, hi = int(m.group(1)), int(m.group(2))
                if hi < lo:
                    raise UserError(f"seeds: range {part!r} runs backwards; write {hi}-{lo}")
                check_seed_count(hi - lo + 1 + len(items), part)
                items.extend(range(lo, hi + 1))
            elif part.isdigit():
                items.append(int(part))
            else:
                raise UserError(f"seeds: expected integers such as 0-4 or 0,1,2, got {part!r}")
    else:
        raise UserError(f"seeds: expected integers such as 0-4 or 0,1,2, got {value!r}")
    check_seed_count(len(items), "")
    seeds = []
    for s in items:
        seed = check_seed(s, "seeds: each seed", 'seeds = "0-4"')
        if seed not in seeds:
            seeds.append(seed)
    if not seeds:
        raise UserError('seeds: give at least one seed, e.g. seeds = "0-4"')
    return seeds


def _check_keys(where: str, table: Any, allowed: tuple[str, ...]) -> dict:
    if not isinstance(table, dict):
        raise UserError(f"{where}: expected a table, got {type(table).__name__}")
    unknown = [k for k in table if k not in allowed]
    if unknown:
        raise UserError(f"{where}: unknown key {unknown[0]!r}; valid keys: {', '.join(allowed)}")
    return table


def _check_table(where: str, table: Any) -> dict:
    """``table`` when it is a TOML table (absent: empty); keys are checked by the caller."""
    if table is None:
        return {}
    if not isinstance(table, dict):
        raise UserError(f"{where}: expected a table such as {{ key = value }}, got {_shown(table)}")
    return table


def _shown(value: Any) -> str:
    """A value as a message shows it: its repr, cut to 60 characters."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _expand(where: str, base: Any, grid: Any, variants: Any) -> list[dict]:
    """``base`` updated by each combination of ``grid`` and/or each entry of ``variants``."""
    base = dict(_check_table(f"{where}.options", base))
    grid = _check_table(f"{where}.grid", grid)
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise UserError(f"{where}.grid.{key}: expected a non-empty list of values, got {values!r}")
    check_variant_count(where, [len(v) for v in grid.values()], variants)
    combos = [dict(zip(grid, values)) for values in itertools.product(*grid.values())] if grid else [{}]
    if variants is None:
        extra = [{}]
    elif isinstance(variants, list) and variants and all(isinstance(v, dict) for v in variants):
        extra = variants
    else:
        raise UserError(f"{where}.variants: expected a non-empty list of option tables, got {variants!r}")
    return [{**base, **combo, **var} for combo in combos for var in extra]


def method_variants(
    entry: dict, index: int, device: str | None, checked: bool = False
) -> list[MethodVariant]:
    """The variants of one ``[[method]]`` entry, each checked against the method's options (and,
    unless ``checked`` says the caller made an instance of it already, by making one)."""
    from vprbench.core.config import config_name
    from vprbench.core.options import parse_options
    from vprbench.core.registry import list_methods, method_class

    where = f"method #{index + 1}"
    _check_keys(where, entry, METHOD_KEYS)
    name = entry.get("name")
    if not isinstance(name, str) or name not in list_methods():
        from vprbench.core.suggest import did_you_mean

        raise UserError(
            f"{where}: name must be a registered method, got {name!r}{did_you_mean(name, list_methods())}; "
            f"choose one of: {', '.join(list_methods())}"
        )
    cls = method_class(name)
    out = []
    expanded = _expand(f"{where} ({name})", entry.get("options"), entry.get("grid"), entry.get("variants"))
    for options in expanded:
        if device is not None and "device" in cls.default_config:
            options = {"device": device, **options}
        config = parse_options(f"method {name!r}", cls.options, options)
        if not checked:
            cls(seed=0, **config)  # cross-option checks (check_config sets no state)
        out.append(
            MethodVariant(
                name,
                options,
                config,
                config_name(name, config, cls.default_config),
                bool(getattr(cls, "seeded", True)),
            )
        )
    return out


def _path(value: Any, where: str, base: Path) -> str | None:
    if value is None:
        return None
    if not isinstance(value, str) or not value:
        raise UserError(f"{where}: expected a path, got {value!r}")
    path = Path(value).expanduser()
    return str(path if path.is_absolute() else (base / path))


def pair_specs(entry: dict, index: int, base: Path) -> list[PairSpec]:
    """The pairs of one ``[[pair]]`` entry (one per combination of its ``grid``)."""
    from vprbench.core.config import config_name, merge_config
    from vprbench.core.options import parse_options
    from vprbench.core.registry import dataset_class, list_datasets
    from vprbench.data.pairing import DEFAULT_DATASET
    from vprbench.data.resample import RESAMPLE_DEFAULTS

    where = f"pair #{index + 1}"
    _check_keys(where, entry, PAIR_KEYS)
    dataset = entry.get("dataset")
    folders = dataset is None and (entry.get("reference") or entry.get("query"))
    if dataset is None and not folders:
        dataset = DEFAULT_DATASET
    if dataset is not None and dataset not in list_datasets():
        from vprbench.core.suggest import did_you_mean

        raise UserError(
            f"{where}: dataset must be a registered dataset, got {dataset!r}"
            f"{did_you_mean(dataset, list_datasets())}; "
            f"choose one of: {', '.join(list_datasets())}"
        )
    tolerance = entry.get("tolerance")
    if tolerance is not None and (isinstance(tolerance, bool) or not isinstance(tolerance, (int, float))):
        raise UserError(f"{where}: tolerance must be a number, got {tolerance!r}")
    clip = entry.get("clip_ground_truth", False)
    if not isinstance(clip, bool):
        raise UserError(f"{where}: clip_ground_truth must be true or false, got {clip!r}")
    root = _path(entry.get("root"), f"{where}.root", base)
    gt = _path(entry.get("ground_truth"), f"{where}.ground_truth", base)
    ref, qry = entry.get("reference"), entry.get("query")
    if folders:
        ref, qry = _path(ref, f"{where}.reference", base), _path(qry, f"{where}.query", base)
    out = []
    for options in _expand(where, entry.get("options"), entry.get("grid"), None):
        resampling = {k: v for k, v in options.items() if k in RESAMPLE_DEFAULTS}
        own = {k: v for k, v in options.items() if k not in RESAMPLE_DEFAULTS}
        full_resampling = merge_config("resampling", RESAMPLE_DEFAULTS, resampling)
        if folders:
            if own:
                raise UserError(f"{where}: dataset options {sorted(own)} need a named dataset")
            full_own, reference, query = {}, ref, qry
            tol = tolerance
        else:
            cls = dataset_class(dataset)
            unknown = sorted(set(own) - set(cls.options))
            if unknown:
                from vprbench.core.suggest import did_you_mean

                hint = did_you_mean(unknown[0], [*cls.options, *RESAMPLE_DEFAULTS])
                raise UserError(
                    f"{where}: options: dataset {dataset!r} has no option {unknown[0]!r}{hint}; valid: "
                    f"its own ({', '.join(sorted(cls.options)) or 'none'}) and the query resampling's "
                    f"({', '.join(sorted(RESAMPLE_DEFAULTS))})"
                )
            full_own = parse_options(f"dataset {dataset!r}", cls.options, own)
            reference, query = ref or cls.default_reference, qry or cls.default_query
            tol = cls.default_tolerance if tolerance is None else tolerance
        # the key sees paths as the spec writes them, so moving a checkout keeps the keys
        resolved = {
            "dataset": dataset,
            "root": entry.get("root"),
            "reference": entry.get("reference") if folders else reference,
            "query": entry.get("query") if folders else query,
            "tolerance": None if tol is None else float(tol),
            "ground_truth": entry.get("ground_truth"),
            "clip_ground_truth": clip,
            "options": full_own,
            "resampling": full_resampling,
        }
        name = entry.get("name")
        if name is not None and (
            not isinstance(name, str) or not name.strip() or len(name) > 200 or not name.isprintable()
        ):
            raise UserError(
                f"{where}: name must be a short printable text (letters of any script; no control "
                f"characters), got {_shown(name)}"
            )
        varied = {k: options[k] for k in (entry.get("grid") or {})}
        if name is None:
            label = config_name(f"{dataset or 'folders'}:{Path(reference).name}->{Path(query).name}", options)
        else:
            label = config_name(name, varied)
        out.append(PairSpec(label, dataset, root, reference, query, tolerance, gt, clip, options, resolved))
    return out


def parse_spec(data: dict, base: Path, source: str = "", default_name: str = "sweep") -> Spec:
    """A :class:`Spec` from the parsed TOML ``data``; relative paths are taken from ``base``."""
    _check_keys("spec", data, ("sweep", "method", "pair"))
    sweep = _check_keys("[sweep]", data.get("sweep", {}), SWEEP_KEYS)
    if "seeds" in sweep and "seed" in sweep:
        raise UserError("[sweep]: give seeds or seed, not both")
    seeds = parse_seeds(sweep.get("seeds", sweep.get("seed", 0)))
    repeats, warmup = sweep.get("repeats", 1), sweep.get("warmup", 1)
    for key, value, low in (("repeats", repeats, 1), ("warmup", warmup, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise UserError(f"[sweep]: {key} must be an integer >= {low}, got {value!r}")
    cache = sweep.get("cache", True)
    if not isinstance(cache, bool):
        raise UserError(f"[sweep]: cache must be true or false, got {cache!r}")
    device = sweep.get("device")
    methods_raw, pairs_raw = data.get("method"), data.get("pair")
    if not isinstance(methods_raw, list) or not methods_raw:
        raise UserError("the spec names no method: add at least one [[method]] table with a name")
    if not isinstance(pairs_raw, list) or not pairs_raw:
        raise UserError("the spec names no pair: add at least one [[pair]] table (dataset, reference, query)")
    methods = [v for i, e in enumerate(methods_raw) for v in method_variants(e, i, device)]
    from vprbench.sweep.conditions import robustness_flag, with_conditions

    everywhere = robustness_flag(sweep, "[sweep]")
    pairs = []
    for i, entry in enumerate(pairs_raw):
        made = pair_specs(entry, i, base)
        robust = robustness_flag(entry, f"pair #{i + 1}")  # a table: pair_specs refused anything else
        pairs += with_conditions(made) if everywhere or robust else made
    names = [p.name for p in pairs]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup is not None:
        raise UserError(f"two pairs are both labelled {dup!r}; give them different names")
    name = sweep.get("name", default_name)
    if not isinstance(name, str) or not name.strip() or len(name) > 200 or not name.isprintable():
        raise UserError(f"[sweep]: name must be a short printable text, got {_shown(name)}")
    recall_at = parse_recall_at(sweep.get("recall_at", list(DEFAULT_RECALL_AT)))
    return Spec(methods, pairs, seeds, repeats, warmup, cache, name, source, data, recall_at)


#: a spec larger than this is not one (it would only be slow to parse)
MAX_SPEC_BYTES = 1 << 20


def load_spec(path: str | Path) -> Spec:
    """Read and parse a TOML sweep spec."""
    try:
        import tomllib
    except ImportError:  # Python 3.10
        import tomli as tomllib

    path = Path(path)
    if not path.is_file():
        raise UserError(
            f"sweep spec {str(path)!r} does not exist; give a .toml file, at least a [[method]] with a "
            'name and a [[pair]], e.g. [[method]] name = "sad" / [[pair]] dataset = "synthetic" '
            "(every key: the README's Sweeps section)"
        )
    try:
        if path.stat().st_size > MAX_SPEC_BYTES:
            raise UserError(f"sweep spec {str(path)!r} is {path.stat().st_size:,} bytes; a spec is a few KiB")
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise UserError(f"sweep spec {str(path)!r} is not valid TOML: {' '.join(str(exc).split())}") from None
    except RecursionError:
        raise UserError(f"sweep spec {str(path)!r} nests arrays or tables too deeply to be a spec") from None
    except OSError as exc:
        raise UserError(f"cannot read the sweep spec {str(path)!r} ({exc.strerror or exc})") from None
    return parse_spec(data, path.resolve().parent, str(path), path.stem)
