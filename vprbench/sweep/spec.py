"""Sweep specs as data: the method variants, pairs and seeds of a sweep, and the cells they plan.

A :class:`Spec` holds what a sweep runs: its :class:`MethodVariant` list (each method with one set of
options, defaults filled in), its :class:`PairSpec` list (each reference-query pair, with its query
resampling condition), its seeds and run settings. :meth:`Spec.cells` plans them into cells: a cell is
(method and its options, pair, seed), and a method whose class says ``seeded = False`` gives one cell
per pair whatever the seeds. Every cell has a stable key (:func:`cell_key`): a hash of its fully
resolved configuration (method options with their defaults filled in, the pair's dataset, traverses,
tolerance, ground-truth file and dataset options, the seed, repeats and warm-up), so the same cell in
another spec, or in the same spec rerun, has the same key and is not computed twice. Reading a spec
from TOML, and checking it, is :mod:`vprbench.sweep.spec_parse`.
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass, field
from typing import Any

from vprbench.core.errors import UserError
from vprbench.results.evaluate import DEFAULT_RECALL_AT
from vprbench.run.plan import ORIGINAL, Condition
from vprbench.sweep.limits import check_cell_count

#: part of every cell key: bump when the meaning of a key's fields changes
KEY_VERSION = 1


@dataclass(frozen=True)
class MethodVariant:
    """One method with one set of options: ``config`` holds every option (defaults filled in)."""

    name: str
    options: dict[str, Any]
    config: dict[str, Any]
    label: str
    seeded: bool


@dataclass(frozen=True)
class PairSpec:
    """One reference-query pair as the spec gives it; ``resolved`` is the key's view of it."""

    name: str
    dataset: str | None
    root: str | None
    reference: str | None
    query: str | None
    tolerance: float | None
    ground_truth: str | None
    clip_ground_truth: bool
    options: dict[str, Any]
    resolved: dict[str, Any]
    #: the query resampling the cell applies after building the pair (``robustness = true``)
    condition: Condition = ORIGINAL

    def resolve_args(self) -> dict[str, Any]:
        """Keyword arguments of :func:`vprbench.data.pairing.resolve_pair`."""
        return {
            "dataset_name": self.dataset,
            "root": self.root,
            "reference": self.reference,
            "query": self.query,
            "tolerance": self.tolerance,
            "ground_truth": self.ground_truth,
            "clip": self.clip_ground_truth,
            "dataset_overrides": dict(self.options),
        }


@dataclass(frozen=True)
class Cell:
    """One unit of work: a method variant on a pair with a seed (None: the method is unseeded)."""

    method: MethodVariant
    pair: PairSpec
    seed: int | None
    repeats: int
    warmup: int
    key: str
    identity: dict[str, Any]

    @property
    def run_seed(self) -> int:
        return 0 if self.seed is None else self.seed

    @property
    def folder_name(self) -> str:
        seed = "s-" if self.seed is None else f"s{self.seed}"
        prefix = f"{_safe(self.method.label)}__{_safe(self.pair.name)}__{seed}"
        return f"{prefix[:110]}-{self.key}"

    def describe(self) -> str:
        seed = "unseeded" if self.seed is None else f"seed {self.seed}"
        return f"{self.method.label} | {self.pair.name} | {seed}"


@dataclass
class Spec:
    """A parsed sweep: its method variants, pairs, seeds and run settings."""

    methods: list[MethodVariant]
    pairs: list[PairSpec]
    seeds: list[int]
    repeats: int = 1
    warmup: int = 1
    cache: bool = True
    name: str = "sweep"
    source: str = ""
    raw: dict[str, Any] = field(default_factory=dict)
    recall_at: tuple[int, ...] = DEFAULT_RECALL_AT

    def cells(self) -> list[Cell]:
        """Every cell, methods outermost, then pairs, then seeds; unseeded methods once per pair."""
        check_cell_count(self)
        out, seen = [], {}
        for method in self.methods:
            for pair in self.pairs:
                for seed in self.seeds if method.seeded else [None]:
                    identity = {
                        "v": KEY_VERSION,
                        "method": method.name,
                        "config": method.config,
                        "pair": pair.resolved,
                        "seed": seed,
                        "repeats": self.repeats,
                        "warmup": self.warmup,
                    }
                    if tuple(self.recall_at) != DEFAULT_RECALL_AT:  # default: keys as before --recall-at
                        identity["recall_at"] = list(self.recall_at)
                    key = cell_key(identity)
                    cell = Cell(method, pair, seed, self.repeats, self.warmup, key, identity)
                    if key in seen:
                        raise UserError(
                            f"cells {seen[key].describe()!r} and {cell.describe()!r} have the "
                            "same configuration; drop one of them from the spec"
                        )
                    seen[key] = cell
                    out.append(cell)
        return out


def cell_key(identity: dict[str, Any]) -> str:
    """16 hex digits of the SHA-256 of the canonical JSON of ``identity``."""
    text = json.dumps(identity, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._+=,-]+", "_", text).strip("_") or "x"
