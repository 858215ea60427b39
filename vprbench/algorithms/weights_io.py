"""Weights are data: reading a released weights file as tensors, and strict loading with one-line refusals.

A torch file is read with ``torch.load(..., weights_only=True)`` (no pickled code runs), a
``.safetensors`` file with the ``safetensors`` package when it is installed, a MATLAB ``.mat``
with ``scipy.io.loadmat``. Nothing is ever downloaded here (``vprbench weights get`` does that).
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any, Mapping

from vprbench.core.errors import UserError

#: wrappers around a state_dict in released checkpoints (Lightning's ``state_dict``, others' ``model``)
WRAPPERS = ("state_dict", "model", "model_state_dict")


def sha256_file(path: str | Path) -> str:
    """SHA-256 of a file, hex."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0][:200] if text else ''}"


def read_mat(path: str | Path, option: str = "weights") -> Any:
    """A MATLAB file as ``scipy.io.loadmat(..., struct_as_record=False, squeeze_me=True)`` reads it."""
    from scipy.io import loadmat

    try:
        return loadmat(str(path), struct_as_record=False, squeeze_me=True)
    except Exception as exc:  # not a .mat, truncated, v7.3 (HDF5)
        raise UserError(
            f"{option}: could not read {str(path)!r} as a MATLAB file ({_first_line(exc)})"
        ) from None


def read_state(path: str | Path, option: str = "weights") -> dict[str, Any]:
    """The tensors of a torch or safetensors weights file, unwrapped (``state_dict``/``model``
    wrappers, ``module.`` prefixes)."""
    import torch

    path = str(path)
    try:
        if path.endswith(".safetensors"):
            try:
                from safetensors.torch import load_file
            except ImportError:
                raise UserError(
                    f"{option}: {path!r} is a .safetensors file but the safetensors package is not "
                    "installed; pip install safetensors, or give the torch .pth file"
                ) from None
            state = load_file(path)
        else:
            state = torch.load(path, map_location="cpu", weights_only=True)
    except UserError:
        raise
    except Exception as exc:  # pickled code, truncated files, non-torch files
        raise UserError(f"{option}: could not read {path!r} as a weights file ({_first_line(exc)})") from None
    for wrapper in WRAPPERS:
        if isinstance(state, dict) and isinstance(state.get(wrapper), dict):
            state = state[wrapper]
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise UserError(
            f"{option}: {path!r} holds a {type(state).__name__}, expected a state_dict of tensors"
        )
    return {(k[7:] if k.startswith("module.") else k): v for k, v in state.items()}


def mismatch(
    own: Mapping[str, Any], state: Mapping[str, Any], ignore: tuple[str, ...] = (), first: int = 3
) -> str:
    """'' when ``state`` has exactly the names and shapes of ``own`` (names starting with an
    ``ignore`` prefix may be extra); else 'missing: a, b ... (N); unexpected: ...; wrong shape: ...'."""
    missing = [k for k in own if k not in state]
    unexpected = [k for k in state if k not in own and not k.startswith(ignore or ("\0",))]
    wrong = [
        f"{k} {tuple(state[k].shape)} != {tuple(own[k].shape)}"
        for k in own
        if k in state and tuple(state[k].shape) != tuple(own[k].shape)
    ]
    parts = []
    for label, keys in (("missing", missing), ("unexpected", unexpected), ("wrong shape", wrong)):
        if keys:
            more = " ..." if len(keys) > first else ""
            parts.append(f"{label}: {', '.join(keys[:first])}{more} ({len(keys)})")
    return "; ".join(parts)


def load_strict(model, state: Mapping[str, Any], path: str, expected: str, option: str = "weights") -> None:
    """Load ``state`` into ``model`` only if names and shapes match exactly; else one line that
    names the file, the expected architecture and the first few differences."""
    problems = mismatch(model.state_dict(), state)
    if problems:
        raise UserError(
            f"{option}: {path!r} does not fit {expected} ({problems}); give the file for this "
            "architecture or change the method's options"
        )
    model.load_state_dict(dict(state), strict=True)
