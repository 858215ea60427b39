"""Images that libjpeg reports as damaged: its warnings, which OpenCV lets it print on the process's
own stderr, are caught around each JPEG decode, so that a damaged file is refused with its name
(or, with ``--damaged-images warn``, decoded with a warning the run records) instead of being
evaluated as if whole, and the warning never lands in the middle of a progress bar."""

from __future__ import annotations

import os
import re
import sys
import tempfile
import threading
from contextlib import contextmanager
from typing import Iterator

#: how a damaged image is treated: refused (the default) or decoded with a warning
ENV = "VPRBENCH_DAMAGED_IMAGES"
CHOICES = ("refuse", "warn")

# libjpeg's warnings (jerror.h, JWRN_*), as libjpeg-turbo prints them
_LIBJPEG = re.compile(
    r"^(Corrupt JPEG data|Premature end of JPEG file|Invalid SOS parameters|Inconsistent progression"
    r"|Application transferred too few scanlines|Warning: |JPEG datastream contains no image"
    r"|Unsupported marker|Bogus)"
)
_LOCK = threading.Lock()
#: the damaged images decoded in this process with ``warn``: path -> libjpeg's words
DECODED_DAMAGED: dict[str, str] = {}


def damaged_among(frames: list[str]) -> dict[str, str]:
    """The damaged images among ``frames`` decoded here with ``warn``: path -> libjpeg's words."""
    return {f: DECODED_DAMAGED[f] for f in frames if f in DECODED_DAMAGED} if DECODED_DAMAGED else {}


def set_policy(ctx: object, param: object, value: str | None) -> None:
    """click callback of ``--damaged-images``: the policy for this process and its workers."""
    if value:
        os.environ[ENV] = value


def policy() -> str:
    """``refuse`` or ``warn`` (``$VPRBENCH_DAMAGED_IMAGES``; the CLI's ``--damaged-images`` sets it)."""
    value = os.environ.get(ENV, "refuse")
    return value if value in CHOICES else "refuse"


@contextmanager
def libjpeg_warnings() -> Iterator[list[str]]:
    """Catch what native code writes to file descriptor 2 inside the block; libjpeg's warnings go
    to the yielded list, anything else (another thread's progress bar) on to stderr as it was.
    One block at a time in the process (the descriptor is shared)."""
    found: list[str] = []
    with _LOCK:
        try:
            sys.stderr.flush()
        except (AttributeError, OSError, ValueError):
            pass
        try:
            saved = os.dup(2)
        except OSError:  # no stderr to catch
            yield found
            return
        with tempfile.TemporaryFile() as sink:
            os.dup2(sink.fileno(), 2)
            try:
                yield found
            finally:
                os.dup2(saved, 2)
                os.close(saved)
                sink.seek(0)
                text = sink.read().decode("utf-8", "replace")
        rest = []
        for line in text.splitlines(keepends=True):
            if _LIBJPEG.match(line):
                found.append(line.strip())
            else:
                rest.append(line)
        if rest:
            os.write(2, "".join(rest).encode("utf-8", "replace"))
