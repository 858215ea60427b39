"""Loading a plugin package: every module of a folder, imported in name order.

The built-in ``vprbench.methods`` and ``vprbench.datasets`` packages each have one entry point
whose target is their ``load`` function, which calls :func:`import_all`: a file dropped into
``methods/`` or ``datasets/`` is found with no other edit. Modules whose name starts with ``_``
are helpers and are skipped.
"""

from __future__ import annotations

import importlib
import pkgutil
from typing import Iterable


def import_all(package: str, path: Iterable[str]) -> list[str]:
    """Import every public module of ``package`` (found on ``path``); return their names."""
    names = sorted(info.name for info in pkgutil.iter_modules(list(path)) if not info.name.startswith("_"))
    for name in names:
        importlib.import_module(f"{package}.{name}")
    return names
