"""Declared options: default, range, choices and doc of each method or dataset option, in one place.

A plugin declares ``options = {"ds": Option(10, "sequence length", low=1), ...}``. From that one
table come the defaults (``default_config``), the checks of every value given with ``--set``
(type, finiteness, range, choices), the typed, frozen options object a method reads
(``self.opts.ds``), and what ``vprbench info`` shows. A plugin that sets only a plain
``default_config`` dict still works: each key becomes an unconstrained option.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, make_dataclass
from typing import Any, Mapping

from vprbench.core.config import coerce
from vprbench.core.errors import UserError


@dataclass(frozen=True)
class Option:
    """One option: its default, a one-line doc, an inclusive range or a set of choices.

    ``low``/``high`` bound numbers (inclusive); floats must also be finite unless
    ``allow_inf``. ``choices`` lists the allowed values. ``nullable`` lets the value be None.
    """

    default: Any
    doc: str = ""
    low: float | None = None
    high: float | None = None
    choices: tuple[Any, ...] | None = None
    nullable: bool = False
    allow_inf: bool = False

    def check(self, owner: str, key: str, value: Any) -> Any:
        """The value brought to the default's type and checked; a :class:`UserError` otherwise."""
        if value is None:
            if self.nullable or self.default is None:
                return None
            raise UserError(f"{owner}: option {key!r} needs a value, got null")
        value = coerce(key, value, self.default)
        if isinstance(value, float) and not self.allow_inf and not math.isfinite(value):
            raise UserError(f"{owner}: option {key!r} must be a finite number, got {value!r}")
        if isinstance(value, float) and math.isnan(value):
            raise UserError(f"{owner}: option {key!r} must be a number, got NaN")
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if (self.low is not None and value < self.low) or (self.high is not None and value > self.high):
                raise UserError(f"{owner}: option {key!r} must be in {self.range_text()}, got {value!r}")
        if self.choices is not None and value not in self.choices:
            listed = ", ".join(str(c) for c in self.choices)
            raise UserError(f"{owner}: option {key!r} must be one of {listed}; got {value!r}")
        return value

    def range_text(self) -> str:
        """``[low, high]`` with ``-inf``/``inf`` for an open side, or the choices; '' if free."""
        if self.choices is not None:
            return "{" + ", ".join(str(c) for c in self.choices) + "}"
        if self.low is None and self.high is None:
            return ""
        lo = "-inf" if self.low is None else f"{self.low:g}"
        hi = "inf" if self.high is None else f"{self.high:g}"
        return f"[{lo}, {hi}]"

    def describe(self) -> dict[str, Any]:
        return {"default": self.default, "doc": self.doc, "range": self.range_text()}


def options_from_defaults(defaults: Mapping[str, Any]) -> dict[str, Option]:
    """Unconstrained options for a plugin that declares only a ``default_config`` dict."""
    return {key: Option(value) for key, value in defaults.items()}


def parse_options(owner: str, specs: Mapping[str, Option], given: Mapping[str, Any]) -> dict[str, Any]:
    """Defaults updated by ``given``, every value checked; an unknown key lists the valid ones."""
    unknown = sorted(set(given) - set(specs))
    if unknown:
        valid = ", ".join(sorted(specs)) or "(none)"
        from vprbench.core.suggest import did_you_mean

        hint = did_you_mean(unknown[0], specs)
        raise UserError(f"{owner} has no option {unknown[0]!r}{hint}; valid options: {valid}")
    values = {key: spec.default for key, spec in specs.items()}
    for key, value in given.items():
        values[key] = specs[key].check(owner, key, value)
    return values


def options_type(name: str, specs: Mapping[str, Option]) -> type:
    """A frozen dataclass with one typed field per option, defaults included."""
    fields = []
    for key, spec in specs.items():
        kind = Any if spec.default is None else type(spec.default)
        fields.append(
            (
                key,
                kind,
                field(default=spec.default)
                if not isinstance(spec.default, (list, dict))
                else field(default_factory=lambda d=spec.default: type(d)(d)),
            )
        )
    return make_dataclass(name, fields, frozen=True)


def settle_options(cls: Any) -> None:
    """A plugin class's ``options`` and ``default_config``, each derived from the other: from the
    ``options`` it declares, or from the plain ``default_config`` dict a plugin may set instead."""
    if "options" in cls.__dict__:
        cls.default_config = {key: spec.default for key, spec in cls.options.items()}
    elif "default_config" in cls.__dict__:
        cls.options = options_from_defaults(cls.default_config)


def describe_plugin(cls: Any, **fields: Any) -> dict[str, Any]:
    """What ``vprbench info`` shows of a plugin class: its name, its one-line summary (``summary``,
    else the docstring's first line), ``fields`` in their order, then its docstring."""
    doc = (cls.__doc__ or "").strip()
    return {"name": cls.name, "summary": cls.summary or doc.split("\n")[0], **fields, "doc": doc}


def describe_options(cls: Any) -> dict[str, Any]:
    """A plugin class's ``defaults`` and ``options``, as ``vprbench info`` shows them."""
    return {
        "defaults": dict(cls.default_config),
        "options": {key: spec.describe() for key, spec in cls.options.items()},
    }
