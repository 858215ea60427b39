"""The outside-command runner: templates, image lists for any file name, timeouts and interrupts."""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from pathlib import Path

import pytest

from vprbench.api import command as cmd
from vprbench.api.command import (
    fill,
    group_alive,
    image_list,
    line_safe,
    parse_template,
    run_command,
    write_image_list,
)
from vprbench.core.errors import UserError

PY = sys.executable


def wait_for(path: Path, seconds: float = 10.0) -> str:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if path.is_file() and path.read_text().strip():
            return path.read_text().strip()
        time.sleep(0.02)
    raise AssertionError(f"{path} was not written")


def sleeper(tmp_path: Path, *, children: int = 0, ignore_term: bool = False) -> tuple[list[str], Path]:
    """A command that writes its process group id, starts ``children`` sleepers and sleeps."""
    script = tmp_path / "sleeper.py"
    script.write_text(
        "import os, signal, subprocess, sys, time\n"
        f"if {ignore_term}: signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
        "sleep = [sys.executable, '-c', 'import time; time.sleep(60)']\n"
        f"kids = [subprocess.Popen(sleep) for _ in range({children})]\n"
        "open(sys.argv[1], 'w').write(str(os.getpgrp()))\n"
        "time.sleep(60)\n"
    )
    return [PY, str(script), str(tmp_path / "pgid")], tmp_path / "pgid"


# ---- templates --------------------------------------------------------------------------------


def test_template_fills_only_the_two_placeholders():
    template = parse_template("net --in={images} '{out}' {{literal}} 'a b'")
    assert fill(template, {"images": "/x/list.txt", "out": "/y/o.npy"}) == [
        "net",
        "--in=/x/list.txt",
        "/y/o.npy",
        "{literal}",
        "a b",
    ]
    assert fill(parse_template("net {out}"), {"images": "i", "out": "{images}"}) == ["net", "{images}"]


@pytest.mark.parametrize(
    "command, message",
    [
        ("net {n} {out}", "unknown placeholder {n}"),
        ("net {role} {out}", "unknown placeholder {role}"),
        ("net {img} {out}", "unknown placeholder {img} in the command; valid: {images}, {out}"),
        ("net {} {out}", "unknown placeholder {}"),
        ("net {0} {out}", "unknown placeholder {0}"),
        ("net {out[0]}", r"unknown placeholder {out\[0\]}"),
        ("net {out.real}", r"unknown placeholder {out.real}"),
        ("net {out:d}", "placeholder {out:d} takes no format spec or conversion"),
        ("net {images:>99999999999} {out}", "placeholder {images:>99999999999} takes no format spec"),
        ("net {out!r}", "placeholder {out!r} takes no format spec or conversion"),
        ("net {out:{images}}", "takes no format spec"),
        ("net {images}", "must contain {out}"),
        ("net '{out}", "cannot parse command"),
        ("net {out", "cannot parse command"),
        ("net out}", "cannot parse command"),
    ],
)
def test_bad_templates_are_one_line_errors(command, message):
    with pytest.raises(UserError, match=message) as err:
        parse_template(command)
    assert "\n" not in str(err.value)


# ---- image lists ------------------------------------------------------------------------------

SAFE = ["Image1²2.jpg", "with space.png", "quote'and\"double.png", "ünïcode 画像.png", "a{b}c.png"]
UNSAFE = [
    "new\nline.png",
    "carriage\rreturn.png",
    "tab\there.png",
    "sep\u2028line.png",
    "trailing.png ",
    "nul\x1fctl.png",
]


def test_line_safe_names_are_listed_as_they_are(tmp_path):
    paths = []
    for i, name in enumerate(SAFE):
        (tmp_path / name).write_bytes(bytes([i]))
        paths.append(str(tmp_path / name))
    assert all(line_safe(p) for p in paths)
    listed = image_list(paths, tmp_path / "links")
    assert listed == paths and not (tmp_path / "links").exists()
    write_image_list(listed, tmp_path / "list.txt")
    assert (tmp_path / "list.txt").read_text(encoding="utf-8").split("\n") == paths + [""]


def test_names_that_break_a_line_format_are_listed_as_links(tmp_path):
    paths = []
    for i, name in enumerate(UNSAFE):
        (tmp_path / name).write_bytes(bytes([i]) * 3)
        paths.append(str(tmp_path / name))
    raw = os.fsencode(tmp_path) + b"/latin1-\xe9.png"  # bytes that are not UTF-8
    with open(raw, "wb") as fh:
        fh.write(b"raw")
    paths.append(os.fsdecode(raw))
    assert not any(line_safe(p) for p in paths)
    listed = image_list(paths, tmp_path / "links")
    write_image_list(listed, tmp_path / "list.txt")
    read_back = (tmp_path / "list.txt").read_text(encoding="utf-8").splitlines()
    assert read_back == listed and len(read_back) == len(paths)
    for original, alias in zip(paths, read_back):
        assert Path(alias).parent == tmp_path / "links" and line_safe(alias)
        assert Path(alias).read_bytes() == Path(original).read_bytes()
    assert Path(read_back[0]).suffix == ".png"


# ---- processes --------------------------------------------------------------------------------


def test_exit_status_and_last_line(tmp_path):
    done = run_command([PY, "-c", "import sys; print('out'); sys.exit('last words')"], 30, tmp_path)
    assert done.returncode == 1 and done.last_line == "last words"
    done = run_command([PY, "-c", "print('one'); print('two')"], 30, tmp_path)
    assert done.returncode == 0 and done.last_line == "two"


@pytest.mark.parametrize(
    "argv, message", [(["no-such-program-vprbench"], "not found"), (["/"], "is not executable")]
)
def test_unrunnable_programs_are_user_errors(tmp_path, argv, message):
    with pytest.raises(UserError, match=message):
        run_command(argv, 30, tmp_path)


@pytest.mark.subprocess
def test_timeout_stops_the_whole_group(tmp_path):
    argv, pgid_file = sleeper(tmp_path, children=2)
    start = time.monotonic()
    message = r"sleeper.py.*did not finish within timeout=1 s.*--set timeout"
    with pytest.raises(UserError, match=message) as err:
        run_command(argv, 1, tmp_path)
    assert time.monotonic() - start < 8 and "\n" not in str(err.value)
    assert not group_alive(int(wait_for(pgid_file)))


@pytest.mark.subprocess
def test_a_command_that_ignores_sigterm_is_killed(tmp_path, monkeypatch):
    monkeypatch.setattr(cmd, "KILL_GRACE_S", 0.5)
    argv, pgid_file = sleeper(tmp_path, children=1, ignore_term=True)
    with pytest.raises(UserError, match="timeout=1"):
        run_command(argv, 1, tmp_path)
    assert not group_alive(int(wait_for(pgid_file)))


@pytest.mark.subprocess
def test_background_child_holding_the_output_does_not_keep_us_waiting(tmp_path):
    script = (
        "import subprocess, sys, os\n"
        "open(sys.argv[1], 'w').write(str(os.getpgrp()))\n"
        "subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)'])\n"
        "print('started a child that keeps stdout and stderr open')\n"
    )
    start = time.monotonic()
    done = run_command([PY, "-c", script, str(tmp_path / "pgid")], 30, tmp_path)
    assert done.returncode == 0 and time.monotonic() - start < 8
    assert not group_alive(int(wait_for(tmp_path / "pgid")))  # and the child is stopped


@pytest.mark.subprocess
@pytest.mark.parametrize("how", ["keyboard-interrupt", "sigterm"])
def test_an_interrupt_stops_the_group_and_is_re_raised(tmp_path, how):
    if how == "sigterm" and signal.getsignal(signal.SIGTERM) != signal.SIG_DFL:
        pytest.skip("SIGTERM has a handler in this process")
    argv, pgid_file = sleeper(tmp_path, children=1)

    def interrupt():
        wait_for(pgid_file)
        if how == "sigterm":
            os.kill(os.getpid(), signal.SIGTERM)
        else:
            signal.raise_signal(signal.SIGINT)

    threading.Thread(target=interrupt, daemon=True).start()
    with pytest.raises(KeyboardInterrupt):
        run_command(argv, 60, tmp_path)
    assert not group_alive(int(pgid_file.read_text()))
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL  # the handler was only lent


@pytest.mark.subprocess
def test_group_alive_for_a_running_and_a_finished_process(tmp_path):
    import subprocess

    proc = subprocess.Popen([PY, "-c", "import time; time.sleep(30)"], start_new_session=True)
    try:
        assert group_alive(proc.pid)
    finally:
        cmd.stop_group(proc)
    assert not group_alive(proc.pid) and proc.returncode == -signal.SIGTERM
