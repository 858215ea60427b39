"""The registry: a dict per kind, a decorator, a wildcard lister, and entry-point discovery.

Built-in methods and datasets are found exactly like third-party ones, through the entry-point
groups ``vprbench.methods`` and ``vprbench.datasets``. An entry point names a module (imported) or
a loader function (imported and called: the built-ins' one entry point per group imports every
file of ``methods/`` or ``datasets/``); modules register their classes with
:func:`register_method` / :func:`register_dataset`. The core never imports a plugin by name. A
built-in that fails to load is an error; a third-party one gives a warning.
"""

from __future__ import annotations

import fnmatch
import importlib
import warnings
from importlib.metadata import entry_points
from typing import Any, TypeVar

from vprbench.core.errors import UserError

T = TypeVar("T")

GROUPS = {"method": "vprbench.methods", "dataset": "vprbench.datasets"}
#: entry points whose target lies in vprbench itself
BUILTIN_PREFIX = "vprbench."


class Registry:
    """Name -> class for one kind of plugin, filled lazily from its entry-point group."""

    def __init__(self, kind: str, group: str) -> None:
        self.kind = kind
        self.group = group
        self._entries: dict[str, type] = {}
        self._loaded = False

    def register(self, cls: type) -> type:
        name = getattr(cls, "name", None)
        if not name:
            raise TypeError(f"{cls.__qualname__} must set a class attribute 'name' to register")
        old = self._entries.get(name)
        if old is not None and old is not cls:
            warnings.warn(f"{self.kind} {name!r} registered twice; the later one wins")
        self._entries[name] = cls
        return cls

    def load_plugins(self) -> None:
        if self._loaded:
            return
        self._loaded = True
        found = sorted(entry_points(group=self.group), key=lambda e: e.name)
        if not any(ep.value.startswith(BUILTIN_PREFIX) for ep in found):
            # a checkout run without installing has no entry points: its built-ins are the package
            # named like the group (vprbench.methods, vprbench.datasets), loaded by its ``load``
            importlib.import_module(self.group).load()
        for ep in found:
            builtin = ep.value.startswith(BUILTIN_PREFIX)
            try:
                target = ep.load()
                if callable(target) and not isinstance(target, type):
                    target()  # a loader function (the built-ins' ``load``) imports its modules
            except Exception as exc:
                if builtin:  # a broken built-in is a bug in vprbench: fail loudly (and the tests)
                    raise RuntimeError(f"built-in {self.kind} plugins failed to load: {exc}") from exc
                # a broken third-party plugin must not break the tool
                warnings.warn(f"could not load {self.kind} plugin {ep.name!r} ({ep.value}): {exc}")

    def names(self, pattern: str = "*") -> list[str]:
        self.load_plugins()
        return sorted(n for n in self._entries if fnmatch.fnmatch(n, pattern))

    def get(self, name: str) -> type:
        self.load_plugins()
        try:
            return self._entries[name]
        except KeyError:
            choices = ", ".join(self.names()) or "(none registered)"
            from vprbench.core.suggest import did_you_mean

            hint = did_you_mean(name, self.names())
            raise UserError(f"unknown {self.kind} {name!r}{hint}; choose one of: {choices}") from None


METHODS = Registry("method", GROUPS["method"])
DATASETS = Registry("dataset", GROUPS["dataset"])


def register_method(cls: type[T]) -> type[T]:
    """Class decorator: make a :class:`~vprbench.api.method.Method` subclass available by its name."""
    return METHODS.register(cls)


def register_dataset(cls: type[T]) -> type[T]:
    """Class decorator: make a :class:`~vprbench.data.dataset.Dataset` subclass available by its name."""
    return DATASETS.register(cls)


def list_methods(pattern: str = "*") -> list[str]:
    """Registered method names matching a shell-style wildcard."""
    return METHODS.names(pattern)


def list_datasets(pattern: str = "*") -> list[str]:
    """Registered dataset names matching a shell-style wildcard."""
    return DATASETS.names(pattern)


def get_method(name: str, **config: Any):
    """An instance of the named method with ``config`` over its defaults."""
    return METHODS.get(name)(**config)


def get_dataset(name: str, **config: Any):
    """An instance of the named dataset with ``config`` over its defaults."""
    return DATASETS.get(name)(**config)


def method_class(name: str) -> type:
    return METHODS.get(name)


def dataset_class(name: str) -> type:
    return DATASETS.get(name)
