"""From command-line options to a pair and method configurations."""

from __future__ import annotations

import os

from vprbench.core.errors import UserError

DEFAULT_DATASET = "nordland-100"


def resolve_pair(dataset_name, root, reference, query, tolerance, ground_truth, clip, dataset_overrides):
    """The pair the options name, with the query resampled last (so a --ground-truth file is
    resampled with it)."""
    from vprbench.core.registry import get_dataset
    from vprbench.data.dataset import check_tolerance, folder_pair
    from vprbench.data.resample import RESAMPLE_DEFAULTS, resample_pair
    from vprbench.data.traverse import DatasetPair
    from vprbench.groundtruth.groundtruth import load_ground_truth

    resampling = {k: v for k, v in dataset_overrides.items() if k in RESAMPLE_DEFAULTS}
    own = {k: v for k, v in dataset_overrides.items() if k not in RESAMPLE_DEFAULTS}
    if resampling:
        from vprbench.core.config import merge_config

        resampling = merge_config("resampling", RESAMPLE_DEFAULTS, resampling)
    if dataset_name is None and (reference or query):
        _hint_traverse_names(reference, query)
        if not (reference and query):
            raise UserError("give both --reference DIR and --query DIR (or name a --dataset)")
        if own:
            raise UserError(f"dataset options {sorted(own)} need a named --dataset")
        if ground_truth is None and tolerance is None:
            raise UserError(
                "folders given without ground truth: add --tolerance K (index-aligned) or --ground-truth FILE"
            )
        pair = folder_pair(
            reference, query, None if tolerance is None else check_tolerance(tolerance), ground_truth, clip
        )
        return resample_pair(_tolerance_where_used(pair, ground_truth, tolerance), resampling)
    dataset = get_dataset(dataset_name or DEFAULT_DATASET, root=root, **own)
    pair = dataset.pair(reference, query, tolerance)
    if ground_truth is not None:
        gt = load_ground_truth(
            ground_truth, len(pair.query), len(pair.reference), out_of_range="drop" if clip else "error"
        )
        pair = DatasetPair(
            pair.dataset,
            pair.reference,
            pair.query,
            gt,
            config=pair.config | {"ground_truth": gt.description, "ground_truth_file": str(ground_truth)},
        )
    return resample_pair(_tolerance_where_used(pair, ground_truth, tolerance), resampling)


def _hint_traverse_names(reference: str | None, query: str | None) -> None:
    """Without ``--dataset``, ``--reference``/``--query`` name folders: one that is no path but a
    traverse of a dataset (the default one first), e.g. ``--reference summer``, is refused with the
    ``--dataset`` that has it."""
    from vprbench.core.registry import dataset_class, list_datasets

    names = [DEFAULT_DATASET] + [n for n in list_datasets() if n != DEFAULT_DATASET]
    for flag, value in (("--reference", reference), ("--query", query)):
        if not value or os.path.lexists(value):
            continue
        having = [n for n in names if value in (getattr(dataset_class(n), "traverses", ()) or ())]
        if having:
            default = " (the default dataset)" if having[0] == DEFAULT_DATASET else ""
            raise UserError(
                f"{flag} {value!r} is not a folder; without --dataset, --reference and --query name "
                f"image folders. Dataset {having[0]!r}{default} has a traverse {value!r}: "
                f"add --dataset {having[0]}"
            )


def _tolerance_where_used(pair, ground_truth, tolerance):
    """The pair with its recorded tolerance cleared (None) where the ground truth does not use one:
    a ``--ground-truth`` file, or a dataset whose files hold the ground truth. A ``--tolerance``
    given beside a ground-truth file is said to be unused."""
    from_file = ground_truth is not None or pair.config.get("tolerance_unit") == "file"
    if not from_file:
        return pair
    if ground_truth is not None and tolerance is not None:
        import warnings

        warnings.warn(
            f"--tolerance {tolerance:g} is not used: the ground truth comes from {str(ground_truth)!r}",
            stacklevel=2,
        )
    pair.config = pair.config | {"tolerance": None, "tolerance_unit": None}
    return pair


def dataset_option_defaults(dataset_name, reference, query) -> dict:
    """Options a bare ``--set`` key may name on the dataset side (its own plus resampling)."""
    from vprbench.core.registry import dataset_class
    from vprbench.data.resample import RESAMPLE_DEFAULTS

    if dataset_name is None and (reference or query):
        return dict(RESAMPLE_DEFAULTS)
    return {**dataset_class(dataset_name or DEFAULT_DATASET).default_config, **RESAMPLE_DEFAULTS}


def method_config(method_name: str, overrides: dict, device: str | None) -> dict:
    from vprbench.core.registry import method_class

    defaults = method_class(method_name).default_config
    config = {k: v for k, v in overrides.items() if k in defaults}
    if device is not None:
        if "device" not in defaults:
            if device != "cpu":
                raise UserError(f"method {method_name!r} runs on the CPU only; drop --device {device}")
        else:
            config["device"] = device
    return config


def _arg_inputs(root, reference, query, ground_truth) -> list[tuple[str, str]]:
    """The inputs named on the command line that exist as paths."""
    given = (
        ("--root", root),
        ("--reference", reference),
        ("--query", query),
        ("--ground-truth", ground_truth),
    )
    return [(label, value) for label, value in given if value and os.path.lexists(value)]


def _pair_inputs(pair, configs: dict[str, dict]) -> list[tuple[str, str]]:
    """The folders of every image of the pair, its ground-truth file, and method options that name
    existing files or folders (e.g. ``load_model``)."""
    folders: dict[str, str] = {}
    for role, trav in (("reference", pair.reference), ("query", pair.query)):
        if trav.is_files:
            for frame in trav.frames:
                folders.setdefault(os.path.dirname(os.path.abspath(frame)), role)
    out = [(f"(folder of {role} images)", folder) for folder, role in folders.items()]
    if pair.config.get("ground_truth_file"):
        out.append(("--ground-truth", pair.config["ground_truth_file"]))
    for name, config in configs.items():
        for key, value in config.items():
            if key != "save_model" and isinstance(value, str) and value and os.path.lexists(value):
                out.append((f"({name} option {key})", value))
    return out
