"""Built-in datasets: one file per dataset (or small family), each registering itself when imported.

The package's single entry point (group ``vprbench.datasets``) is :func:`load`, which imports every
module here, so a new file needs no other edit to be found.
"""

from __future__ import annotations


def load() -> list[str]:
    """Import every module of this package (registering its datasets); return their names."""
    from vprbench.core.plugins import import_all

    return import_all(__name__, __path__)
