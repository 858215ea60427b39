"""A plan: every run a command makes, as cells of method variants x pairs x seeds x conditions.

``run`` is a plan of one cell, ``compare`` of one per method, ``compare --robustness`` adds the
standard query resamplings as conditions, ``--seeds`` a cell per seed of each seeded method. A plan
is built the same way from the command line (:func:`vprbench.cli._plan.compare_plan`) and from a
sweep spec (:func:`vprbench.sweep.planning.spec_plan`); which executor runs it (this process, one
cell after the other, or a Dask cluster) is chosen apart from it.

The method variants and pairs are those of the sweep spec (:class:`vprbench.sweep.spec.MethodVariant`,
:class:`vprbench.sweep.spec.PairSpec`: a name, options, a label); this floor only holds them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from vprbench.run.runner import RunSettings


@dataclass(frozen=True)
class Condition:
    """A named query resampling of a pair (:mod:`vprbench.data.resample`); the original: none."""

    name: str = "original"
    resampling: tuple[tuple[str, Any], ...] = ()

    @property
    def options(self) -> dict[str, Any]:
        """The resampling as :func:`vprbench.data.resample.resample_pair` takes it."""
        return dict(self.resampling)


ORIGINAL = Condition()


def conditions(n_query: int) -> list[tuple[str, dict[str, Any]]]:
    """The standard set: the pair as given, three speeds, an offset, pauses, and reverse."""
    return [
        ("original", {}),
        ("speed 0.5", {"speed": 0.5}),
        ("speed 1.5", {"speed": 1.5}),
        ("speed 2", {"speed": 2.0}),
        (f"offset {max(1, n_query // 4)}", {"offset": max(1, n_query // 4)}),
        ("pauses", {"pauses": 5, "pause_length": 10}),
        ("reverse", {"reverse": True}),
    ]


def robustness_conditions(n_query: int) -> tuple[Condition, ...]:
    """:func:`conditions` as :class:`Condition` values (a query of ``n_query`` frames)."""
    return tuple(Condition(name, tuple(options.items())) for name, options in conditions(n_query))


@dataclass(frozen=True)
class PlanCell:
    """One run: a method variant on a pair, under a condition, with a seed (None: the plan's seed,
    for an unseeded method or a plan without ``--seeds``)."""

    method: Any
    pair: Any
    seed: int | None
    condition: Condition = ORIGINAL

    def run_seed(self, settings: RunSettings) -> int:
        return settings.seed if self.seed is None else self.seed

    def describe(self) -> str:
        seed = "" if self.seed is None else f" | seed {self.seed}"
        return f"{self.method.label} | {self.pair.name} | {self.condition.name}{seed}"


@dataclass(frozen=True)
class Plan:
    """Every cell of a command and the settings they share; ``seeds``: those of ``--seeds`` (or a
    spec's), None for one run per method with ``settings.seed``; ``robustness``: the cells include
    the standard query resamplings."""

    cells: tuple[PlanCell, ...]
    settings: RunSettings
    seeds: tuple[int, ...] | None = None
    robustness: bool = False
    #: the sweep spec the cells come from (the Dask executor and a sweep folder run it)
    source: Any = field(default=None, compare=False)

    @property
    def condition_names(self) -> list[str]:
        return list(dict.fromkeys(c.condition.name for c in self.cells))


def plan_cells(methods: list[Any], pairs: list[Any], seeds: list[int] | None) -> tuple[PlanCell, ...]:
    """Conditions outermost (each pair's ``condition``, in the order the pairs first give them),
    then methods, pairs and seeds: seeded methods once per seed of ``seeds``, unseeded ones (and
    every method when ``seeds`` is None) once with seed None."""
    conds = list(dict.fromkeys(getattr(p, "condition", ORIGINAL) for p in pairs))
    return tuple(
        PlanCell(method, pair, seed, cond)
        for cond in conds
        for method in methods
        for pair in pairs
        if getattr(pair, "condition", ORIGINAL) == cond
        for seed in (seeds if seeds is not None and method.seeded else [None])
    )
