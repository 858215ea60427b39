"""Running an outside program safely: a checked command template, image lists that survive any file
name, and a subprocess that is stopped, with everything it started, on a timeout or an interrupt.

- Templates: the command is split like a shell line (no shell runs it) and only the placeholders in
  :data:`PLACEHOLDERS` are allowed, bare: no format spec or conversion (``{out:d}``, ``{out!r}``),
  no indexing; literal braces are written ``{{ }}``.
- Image lists: one absolute path per line, UTF-8. A path that a line-based reader could not read
  back (a newline or other control or line-separator character, surrounding white space, or bytes
  that are not UTF-8) is listed as a symbolic link (or a copy) with a safe name instead.
- Processes: the command runs in a session of its own, its output goes to files (never pipes, so a
  background child that keeps them open cannot make vprbench wait), and on a timeout, on Ctrl-C or
  SIGTERM/SIGHUP, and after it exits, its whole process group gets SIGTERM, then SIGKILL after
  :data:`KILL_GRACE_S` seconds.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shlex
import shutil
import signal
import string
import subprocess
import tempfile
import threading
import time
import unicodedata
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from vprbench.core.errors import UserError
from vprbench.data.cache import cache_dir
from vprbench.data.traverse import Traverse

PLACEHOLDERS = ("images", "out")
#: seconds between SIGTERM and SIGKILL when a command's process group is stopped
KILL_GRACE_S = 5.0
#: bytes of a command's output read back for its error message
TAIL_BYTES = 65536
#: the commands run_command waits on in this process, by pid (what stop_running_commands stops)
_RUNNING: dict[int, subprocess.Popen] = {}
_LOCK = threading.Lock()

Template = list[list[tuple[str, str | None]]]


def parse_template(command: str, owner: str = "external-command") -> Template:
    """Per argument, (literal text, placeholder or None) pieces; one-line user errors otherwise."""
    try:
        tokens = shlex.split(command)
        parsed = [list(string.Formatter().parse(token)) for token in tokens]
    except ValueError as exc:
        raise UserError(
            f"{owner}: cannot parse command {command!r} ({exc}); "
            "check its quotes and braces (write literal braces as {{ }})"
        ) from None
    valid = ", ".join("{" + p + "}" for p in PLACEHOLDERS)
    template, fields = [], set()
    for pieces in parsed:
        argument = []
        for literal, field, spec, conversion in pieces:
            if field is not None and field not in PLACEHOLDERS:
                raise UserError(
                    f"{owner}: unknown placeholder {{{field}}} in the command; valid: {valid} "
                    "(write literal braces as {{ }})"
                )
            if field is not None and (spec or conversion):
                shown = field + (f"!{conversion}" if conversion else "") + (f":{spec}" if spec else "")
                raise UserError(
                    f"{owner}: placeholder {{{shown}}} takes no format spec or conversion; "
                    f"write {{{field}}} as it is"
                )
            argument.append((literal, field))
            fields.add(field)
        template.append(argument)
    if "out" not in fields:
        raise UserError(f"{owner}: the command must contain {{out}}, the .npy file it writes")
    return template


def fill(template: Template, values: dict[str, str]) -> list[str]:
    """The argument list: each placeholder replaced by its value (no other formatting)."""
    return [
        "".join(literal + (values[field] if field else "") for literal, field in argument)
        for argument in template
    ]


def line_safe(path: str) -> bool:
    """True when ``path`` reads back intact from a UTF-8 file of one path per line."""
    try:
        path.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return path == path.strip() and not any(unicodedata.category(c) in ("Cc", "Zl", "Zp") for c in path)


def image_list(paths: list[str], folder: Path) -> list[str]:
    """``paths`` with each one that is not :func:`line_safe` replaced by a link (or copy) in ``folder``."""
    listed = []
    for i, path in enumerate(paths):
        if not line_safe(path):
            suffix = "".join(c for c in Path(path).suffix if c.isascii() and (c.isalnum() or c == "."))
            alias = folder / f"image-{i:06d}{suffix}"
            folder.mkdir(exist_ok=True)
            try:
                os.symlink(path, alias)
            except OSError:
                shutil.copyfile(path, alias)
            path = str(alias)
        listed.append(path)
    return listed


def write_image_list(paths: list[str], file: Path) -> None:
    """One path per line, UTF-8, ``\\n`` line ends."""
    with open(file, "w", encoding="utf-8", newline="\n") as fh:
        fh.writelines(f"{p}\n" for p in paths)


def frame_paths(traverse: Traverse, work: Path) -> list[str]:
    """Absolute image paths of the traverse; in-memory frames are written to ``work`` as PNGs."""
    if traverse.is_files:
        return [os.path.abspath(f) for f in traverse.frames]
    import cv2

    folder = work / "frames"
    folder.mkdir()
    paths = []
    for i in range(len(traverse)):
        path = folder / f"{i:06d}.png"
        cv2.imwrite(str(path), traverse.load(i))
        paths.append(str(path))
    return paths


def entry_folder(command: str, key: str) -> Path:
    """The cache folder of a command's output on the images that ``key`` names."""
    return cache_dir() / "external-command" / hashlib.sha1(f"{command}\0{key}".encode()).hexdigest()


def load_entry(folder: Path, n: int) -> tuple[np.ndarray, float] | None:
    """A complete cache entry of ``n`` rows: (descriptors, seconds the command took), else None."""
    if not (folder / "meta.json").is_file():
        return None
    try:
        meta = json.loads((folder / "meta.json").read_text())
        array = np.load(folder / "descriptors.npy", allow_pickle=False)
        return (array, float(meta["seconds"])) if array.shape[0] == n else None
    except (OSError, ValueError, KeyError, TypeError):
        return None  # a damaged cache entry is rebuilt


def save_entry(folder: Path, array: np.ndarray, meta: dict[str, Any]) -> None:
    """Write a cache entry: descriptors first, meta.json last (its presence marks it complete)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        for name, writer in (
            ("descriptors.npy", lambda fh: np.save(fh, array)),
            ("meta.json", lambda fh: fh.write(json.dumps(meta).encode())),
        ):
            fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp")
            with os.fdopen(fd, "wb") as fh:
                writer(fh)
            os.replace(tmp, folder / name)
    except OSError:
        pass  # the cache is an optimisation


@dataclass
class Finished:
    """A command that ran to its end: exit status and the last line it printed (stderr first)."""

    returncode: int
    last_line: str


def run_command(argv: list[str], timeout: float, work: Path, owner: str = "external-command") -> Finished:
    """Run ``argv`` (no shell, stdin closed) in its own session for at most ``timeout`` seconds.

    Output goes to files in ``work``. On a timeout the process group is stopped and a one-line
    :class:`UserError` names the command and the ``timeout`` option; on any interrupt it is
    stopped and the interrupt re-raised; after a normal exit, what the command left running in
    its group is stopped too.
    """
    out_path, err_path = work / "command-stdout.log", work / "command-stderr.log"
    with open(out_path, "wb") as out, open(err_path, "wb") as err, _terminate_as_interrupt():
        try:
            proc = subprocess.Popen(
                argv, stdin=subprocess.DEVNULL, stdout=out, stderr=err, start_new_session=True
            )
        except FileNotFoundError:
            raise UserError(
                f"{owner}: program {argv[0]!r} not found; give a full path or check the command"
            ) from None
        except PermissionError:
            raise UserError(f"{owner}: {argv[0]!r} is not executable") from None
        except OSError as exc:
            raise UserError(f"{owner}: cannot run {argv[0]!r} ({exc.strerror})") from None
        with _LOCK:
            _RUNNING[proc.pid] = proc
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            stop_group(proc)
            raise UserError(
                f"{owner}: command {shlex.join(argv)[:200]!r} did not finish within timeout="
                f"{timeout:g} s and was stopped; raise it with --set timeout=SECONDS"
            ) from None
        except BaseException:
            stop_group(proc)
            raise
        finally:
            with _LOCK:
                _RUNNING.pop(proc.pid, None)
        stop_group(proc)  # background children it left behind
    tail = _last_line(err_path) or _last_line(out_path) or "(no output)"
    return Finished(proc.returncode, tail)


def stop_running_commands(grace: float = 1.0) -> int:
    """Stop the process group of every command :func:`run_command` is waiting on in this process
    (from any thread); returns how many. A run stopped from outside (a Dask worker whose cluster is
    torn down after Ctrl-C, where no signal reaches the thread that waits) leaves none behind."""
    with _LOCK:
        running = list(_RUNNING.values())
    for proc in running:
        stop_group(proc, grace)
    return len(running)


def stop_group(proc: subprocess.Popen, grace: float | None = None) -> None:
    """SIGTERM to the process group of ``proc``, SIGKILL to what is left after ``grace`` seconds."""
    grace = KILL_GRACE_S if grace is None else grace
    pgid = proc.pid
    _signal_group(pgid, signal.SIGTERM)
    if _wait_gone(proc, grace):
        return
    _signal_group(pgid, signal.SIGKILL)
    _wait_gone(proc, 2.0)


def _wait_gone(proc: subprocess.Popen, seconds: float) -> bool:
    """Wait up to ``seconds`` for every process of the group of ``proc`` to end; True if they did."""
    deadline = time.monotonic() + seconds
    while True:
        proc.poll()  # reap the leader, so it does not count as alive
        if not group_alive(proc.pid):
            # the leader may have died between poll() and the scan (a zombie counts as gone): reap it
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(timeout=1.0)
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.02)


def group_alive(pgid: int) -> bool:
    """Whether any process of group ``pgid`` is still running (zombies do not count, on Linux)."""
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    if not os.path.isdir("/proc"):
        return True
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            with open(f"/proc/{entry.name}/stat", "rb") as fh:
                fields = fh.read().rsplit(b")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if int(fields[2]) == pgid and fields[0] != b"Z":
            return True
    return False


def _signal_group(pgid: int, sig: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(pgid, sig)


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")


@contextlib.contextmanager
def _terminate_as_interrupt() -> Iterator[None]:
    """While the command runs, SIGTERM and SIGHUP that would kill vprbench outright (default
    handler) raise KeyboardInterrupt instead, so the command's group is stopped first."""
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, getattr(signal, "SIGHUP", None)):
            if sig is not None and signal.getsignal(sig) == signal.SIG_DFL:
                previous[sig] = signal.signal(sig, _raise_interrupt)
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _last_line(path: Path) -> str:
    with open(path, "rb") as fh:
        fh.seek(max(0, os.path.getsize(path) - TAIL_BYTES))
        lines = fh.read().decode("utf-8", errors="replace").strip().splitlines()
    return lines[-1][:300] if lines else ""
