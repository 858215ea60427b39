"""Results and outputs as a hostile or unlucky user meets them: --force never deletes what vprbench
did not write or what is an input, concurrent runs never replace each other, every location is
checked before any work, I/O errors and signals leave nothing behind, and CLI inputs are checked."""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_user_error, method_args, run_cli, synthetic_args

from vprbench.core import output, output_consts, result_marker, safe_io
from vprbench.core.errors import UserError
from vprbench.core.output_consts import MARKER

VPRBENCH = Path(sys.executable).parent / "vprbench"
SMALL = ("--dataset", "synthetic", "--set", "n=30", "--warmup", "0")


def folder_args(tiny_folders, tolerance: str = "1") -> list[str]:
    ref, qry = tiny_folders
    return ["--reference", str(ref), "--query", str(qry), "--tolerance", tolerance, "--warmup", "0"]


def no_hidden(folder: Path) -> list[str]:
    """Hidden temporary leftovers (``.NAME.tmp-*``, ``.NAME.old-*``, probes) in ``folder``."""
    return [
        p.name
        for p in folder.iterdir()
        if p.name.startswith(".") and any(s in p.name for s in (".tmp-", ".old-", "probe"))
    ]


@pytest.fixture
def no_compute(monkeypatch):
    """Fail the test if any method runs (checks must come before any computation)."""
    import vprbench.run.runner

    def boom(*args, **kwargs):
        raise AssertionError("a method ran before the output was checked")

    monkeypatch.setattr(vprbench.run.runner, "run_method", boom)


def dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


# ---- the marker and --force ---------------------------------------------------------------------


@pytest.mark.slow
def test_every_result_folder_carries_the_marker(capsys, tmp_path, tiny_folders):
    run = tmp_path / "run"
    assert run_cli(capsys, "run", *folder_args(tiny_folders), "--output", str(run))[0] == 0
    marker = json.loads((run / MARKER).read_text())
    assert marker["written_by"] == "vprbench" and marker["kind"] == "run" and marker["schema"] == 1
    # written last: no file of the folder is newer than the marker
    newest = max(p.stat().st_mtime_ns for p in run.iterdir())
    assert (run / MARKER).stat().st_mtime_ns == newest
    cmp = tmp_path / "cmp"
    code, _, err = run_cli(
        capsys, "compare", "--method", "sad", *folder_args(tiny_folders), "--output", str(cmp)
    )
    assert code == 0, err
    assert json.loads((cmp / MARKER).read_text())["kind"] == "compare"
    assert json.loads((cmp / "cells" / "sad" / MARKER).read_text())["kind"] == "run"
    assert no_hidden(tmp_path) == []


def test_force_never_replaces_a_folder_vprbench_did_not_write(capsys, tmp_path, tiny_folders, no_compute):
    mine = tmp_path / "thesis"
    mine.mkdir()
    (mine / "chapter1.tex").write_text("precious")
    code, _, err = run_cli(capsys, "run", *folder_args(tiny_folders), "--output", str(mine), "--force")
    assert_user_error(code, err, "did not write", "even with --force")
    assert code == 2 and (mine / "chapter1.tex").read_text() == "precious"
    # a folder that looks like a result but lacks the marker is not ours either
    fake = tmp_path / "fake"
    fake.mkdir()
    for name in output_consts.RUN_FILES:
        (fake / name).write_text("x")
    code, _, err = run_cli(capsys, "run", *folder_args(tiny_folders), "--output", str(fake), "--force")
    assert_user_error(code, err, MARKER)
    assert sorted(p.name for p in fake.iterdir()) == sorted(output_consts.RUN_FILES)


def test_an_empty_existing_folder_may_take_the_result(capsys, tmp_path, tiny_folders):
    empty = tmp_path / "empty"
    empty.mkdir()
    code, _, err = run_cli(capsys, "run", *folder_args(tiny_folders), "--output", str(empty))
    assert code == 0, err
    assert (empty / "metrics.json").is_file() and result_marker.is_result(empty)


@pytest.mark.parametrize(
    "where",
    ["reference", "inside-reference", "parent-of-reference", "reference-through-link", "ground-truth-holder"],
)
def test_force_never_touches_an_input(capsys, tmp_path, tiny_folders, where, no_compute):
    ref, qry = tiny_folders
    args = ["--reference", str(ref), "--query", str(qry), "--tolerance", "1"]
    if where == "reference":
        out = ref
    elif where == "inside-reference":
        out = ref / "results"
    elif where == "parent-of-reference":
        out = tmp_path  # holds ref/ and query/
    elif where == "reference-through-link":
        (tmp_path / "link").symlink_to(ref)
        args[1] = str(tmp_path / "link")
        out = ref
    else:  # a marked result folder that holds the ground-truth file given
        out = tmp_path / "old-result"
        out.mkdir()
        result_marker.write_marker(out, "run")
        (out / "gt.csv").write_text("".join(f"{i},{i}\n" for i in range(12)))
        args = ["--reference", str(ref), "--query", str(qry), "--ground-truth", str(out / "gt.csv")]
    before = sorted(str(p) for p in tmp_path.rglob("*"))
    code, _, err = run_cli(capsys, "run", *args, "--output", str(out), "--force")
    assert_user_error(code, err, "input")
    assert code == 2
    assert sorted(str(p) for p in tmp_path.rglob("*")) == before


def test_results_are_not_nested_in_results(capsys, tmp_path, tiny_folders, no_compute):
    outer = tmp_path / "outer"
    outer.mkdir()
    result_marker.write_marker(outer, "compare")
    code, _, err = run_cli(capsys, "run", *folder_args(tiny_folders), "--output", str(outer / "inner"))
    assert_user_error(code, err, "inside the vprbench result folder")


@pytest.mark.parametrize(
    "case",
    [
        "dot",
        "dotdot",
        "cwd-by-path",
        "parent-is-file",
        "grandparent-is-file",
        "is-file",
        "symlink",
        "long-name",
        "empty",
    ],
)
def test_bad_output_locations_are_refused_before_any_work(
    capsys, tmp_path, tiny_folders, monkeypatch, case, no_compute
):
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    (work / "afile").write_text("x")
    out = {
        "dot": ".",
        "dotdot": "..",
        "cwd-by-path": str(work),
        "parent-is-file": "afile/run",
        "grandparent-is-file": "afile/a/b",
        "is-file": "afile",
        "symlink": "link",
        "long-name": "x" * 230,
        "empty": "",
    }[case]
    if case == "symlink":
        (work / "elsewhere").mkdir()
        (work / "link").symlink_to(work / "elsewhere")
    code, _, err = run_cli(capsys, "run", *folder_args(tiny_folders), "--output", out)
    assert_user_error(code, err)
    assert code == 2
    assert (work / "afile").read_text() == "x"
    assert no_hidden(work) == [] and no_hidden(tmp_path) == []


def test_an_unwritable_parent_is_refused_before_any_work(
    capsys, tmp_path, tiny_folders, monkeypatch, no_compute
):
    real_mkdtemp = tempfile.mkdtemp

    def read_only(*args, **kwargs):
        if kwargs.get("prefix", "").startswith(".vprbench-probe-"):
            raise OSError(errno.EROFS, "Read-only file system")
        return real_mkdtemp(*args, **kwargs)

    monkeypatch.setattr(tempfile, "mkdtemp", read_only)
    out = tmp_path / "ro" / "run"
    code, _, err = run_cli(capsys, "run", *folder_args(tiny_folders), "--output", str(out))
    assert_user_error(code, err, "read-only")
    assert not (tmp_path / "ro").exists()


# ---- I/O errors while writing ---------------------------------------------------------------------


@pytest.mark.parametrize("code_", [errno.ENOSPC, errno.EROFS, errno.EACCES])
def test_io_errors_while_writing_are_one_line_and_leave_nothing(
    capsys, tmp_path, tiny_folders, monkeypatch, code_
):
    def fail(path, *args, **kwargs):
        raise OSError(code_, os.strerror(code_), str(path))

    monkeypatch.setattr(np, "save", fail)
    out = tmp_path / "deep" / "run"
    code, _, err = run_cli(capsys, "run", *folder_args(tiny_folders), "--output", str(out))
    assert_user_error(code, err, "could not write results", "nothing was written")
    assert code == 2
    assert not (tmp_path / "deep").exists()  # nor the parent it had made
    assert no_hidden(tmp_path) == []


def _mount_tmpfs(folder: Path, size: str) -> bool:
    folder.mkdir(exist_ok=True)
    if os.geteuid() != 0 or not sys.platform.startswith("linux"):
        return False
    return (
        subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)], capture_output=True
        ).returncode
        == 0
    )


@pytest.fixture
def tiny_disk(tmp_path):
    """A 16 KiB tmpfs (needs root and mount; skips otherwise)."""
    disk = tmp_path / "disk"
    if not _mount_tmpfs(disk, "16k"):
        pytest.skip("cannot mount a tmpfs here (needs root)")
    yield disk
    subprocess.run(["umount", "-l", str(disk)], capture_output=True)


@pytest.mark.subprocess
@pytest.mark.parametrize("command", ["run", "compare"])
def test_a_full_disk_gives_one_line_and_no_leftovers(capsys, tiny_folders, tiny_disk, command, monkeypatch):
    from collections import namedtuple

    # pretend there is room, so that the disk fills while writing
    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda path: usage(2**40, 0, 2**40))
    args = ["--method", "sad"] if command == "compare" else []
    code, _, err = run_cli(
        capsys, command, *args, *folder_args(tiny_folders), "--output", str(tiny_disk / "r")
    )
    assert_user_error(code, err, "no space left", "nothing was written")
    assert list(tiny_disk.iterdir()) == []


@pytest.mark.subprocess
def test_too_little_space_is_refused_up_front(capsys, tiny_folders, tiny_disk, no_compute):
    code, _, err = run_cli(capsys, "run", *folder_args(tiny_folders), "--output", str(tiny_disk / "a" / "r"))
    assert_user_error(code, err, "space", "free")
    assert list(tiny_disk.iterdir()) == []


@pytest.mark.subprocess
def test_a_read_only_file_system_is_refused_up_front(capsys, tiny_folders, tiny_disk, no_compute):
    assert subprocess.run(["mount", "-o", "remount,ro", str(tiny_disk)], capture_output=True).returncode == 0
    code, _, err = run_cli(capsys, "run", *folder_args(tiny_folders), "--output", str(tiny_disk / "r"))
    assert_user_error(code, err, "read-only")


# ---- no-replace renames and concurrent runs -------------------------------------------------------


@pytest.mark.parametrize("fallback", [False, True])
def test_rename_noreplace_never_replaces(tmp_path, monkeypatch, fallback):
    if fallback:
        monkeypatch.setattr(safe_io, "_renameat2", lambda: None)
    a, b = tmp_path / "a", tmp_path / "b"
    a.write_text("a")
    b.write_text("b")
    with pytest.raises(FileExistsError):
        output.rename_noreplace(a, b)
    assert a.read_text() == "a" and b.read_text() == "b"
    output.rename_noreplace(a, tmp_path / "c")
    assert (tmp_path / "c").read_text() == "a" and not a.exists()
    d1, d2 = tmp_path / "d1", tmp_path / "d2"
    (d1 / "x").parent.mkdir()
    (d1 / "x").write_text("1")
    (d2 / "y").parent.mkdir()
    (d2 / "y").write_text("2")
    with pytest.raises(OSError):
        output.rename_noreplace(d1, d2)
    assert (d2 / "y").read_text() == "2" and (d1 / "x").is_file()
    output.rename_noreplace(d1, tmp_path / "d3")
    assert (tmp_path / "d3" / "x").read_text() == "1"


def test_the_run_that_finishes_second_loses_and_says_so(tmp_path):
    """Deterministic: another run puts its result in place while this one is still working."""
    target = tmp_path / "out"
    with pytest.raises(UserError, match="written by another run"):
        with output.atomic_folder(target) as mine:
            (mine / "metrics.json").write_text("mine")
            with output.atomic_folder(target) as theirs:
                (theirs / "metrics.json").write_text("theirs")
    assert (target / "metrics.json").read_text() == "theirs" and result_marker.is_result(target)
    assert no_hidden(tmp_path) == []
    # with --force both may replace the old result; still exactly one ends up there, whole
    with pytest.raises(UserError, match="written by another run"):
        with output.atomic_folder(target, force=True) as mine:
            (mine / "metrics.json").write_text("mine")
            with output.atomic_folder(target, force=True) as theirs:
                (theirs / "metrics.json").write_text("theirs again")
    assert (target / "metrics.json").read_text() == "theirs again"
    assert no_hidden(tmp_path) == []


@pytest.mark.subprocess
def test_two_real_runs_into_one_output(tmp_path):
    if not VPRBENCH.exists():
        pytest.skip(f"console script not found at {VPRBENCH}")
    out = tmp_path / "shared"
    cmd = [
        str(VPRBENCH),
        "run",
        "--dataset",
        "synthetic",
        "--set",
        "n=30",
        "--warmup",
        "0",
        "--output",
        str(out),
    ]
    procs = [
        subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for _ in range(2)
    ]
    results = [(p.wait(timeout=300), p.stdout.read(), p.stderr.read()) for p in procs]
    codes = sorted(code for code, _, _ in results)
    assert codes == [0, 2], results
    loser = next(err for code, _, err in results if code == 2)
    lines = [line for line in loser.strip().splitlines() if not line.startswith("warning:")]
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in loser
    assert "another run" in lines[0] or "already holds results" in lines[0]
    assert result_marker.is_result(out)
    assert {p.name for p in out.iterdir()} == {*output_consts.RUN_FILES, MARKER}
    json.loads((out / "metrics.json").read_text())
    assert no_hidden(tmp_path) == []


# ---- signals and leftovers of killed runs ---------------------------------------------------------


def _start_long_compare(tmp_path: Path, name: str) -> tuple[subprocess.Popen, Path]:
    out = tmp_path / name
    cmd = [str(VPRBENCH), "compare", *method_args("sad"), *synthetic_args(3000), "--no-cache"]
    cmd += ["--warmup", "0", "--output", str(out)]
    # SIGHUP as a terminal gives it, even where this test runs under nohup (ignored, inherited)
    proc = subprocess.Popen(
        cmd,
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGHUP, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 120
    while not any(p.name.startswith(f".{name}.tmp-") for p in tmp_path.iterdir()):
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"the run never started writing: {proc.communicate()}")
        time.sleep(0.05)
    return proc, out


@pytest.mark.subprocess
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT])
def test_signals_clean_up_like_ctrl_c(tmp_path, sig):
    if not VPRBENCH.exists():
        pytest.skip(f"console script not found at {VPRBENCH}")
    proc, out = _start_long_compare(tmp_path, "sig")
    proc.send_signal(sig)
    code = proc.wait(timeout=60)
    err = proc.stderr.read()
    assert code == {signal.SIGTERM: 143, signal.SIGHUP: 129, signal.SIGINT: 130}[sig], err
    lines = [line for line in err.strip().splitlines() if line.strip() and not line.startswith("warning:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert not out.exists() and no_hidden(tmp_path) == []


@pytest.mark.subprocess
def test_the_next_run_removes_what_a_killed_run_left(capsys, tmp_path, tiny_folders):
    if not VPRBENCH.exists():
        pytest.skip(f"console script not found at {VPRBENCH}")
    proc, out = _start_long_compare(tmp_path, "killed")
    proc.kill()
    proc.wait(timeout=60)
    assert no_hidden(tmp_path), "kill -9 leaves the temporary folder"
    code, _, err = run_cli(capsys, "run", *folder_args(tiny_folders), "--output", str(out))
    assert code == 0, err
    assert "removed 1 leftover" in err
    assert no_hidden(tmp_path) == [] and result_marker.is_result(out)


@pytest.mark.subprocess
def test_leftovers_of_live_runs_and_of_other_names_are_kept(tmp_path):
    target = tmp_path / "cmp"
    host = safe_io._host_tag()
    dead, alive = dead_pid(), os.getpid()
    stale = tmp_path / f".cmp.tmp-{host}-{dead}-0123abcd"
    live = tmp_path / f".cmp.tmp-{host}-{alive}-0123abcd"
    other_host = tmp_path / f".cmp.tmp-{'f' * 8 if host != 'f' * 8 else '0' * 8}-{dead}-0123abcd"
    other_name = tmp_path / f".cmp2.tmp-{host}-{dead}-0123abcd"
    user_file = tmp_path / ".cmp.tmp-notes"
    for folder in (stale, live, other_host, other_name):
        folder.mkdir()
        (folder / "x").write_text("x")
    user_file.write_text("mine")
    with pytest.warns(UserWarning, match="removed 1 leftover"):
        output.remove_stale(target)
    assert not stale.exists()
    assert live.exists() and other_host.exists() and other_name.exists() and user_file.exists()


@pytest.mark.subprocess
def test_a_result_moved_aside_by_a_killed_force_run_comes_back(tmp_path):
    target = tmp_path / "run"
    aside = tmp_path / f".run.old-{safe_io._host_tag()}-{dead_pid()}-0123abcd"
    aside.mkdir()
    (aside / "metrics.json").write_text("{}")
    result_marker.write_marker(aside, "run")
    with pytest.warns(UserWarning, match="put back"):
        output.remove_stale(target)
    assert result_marker.is_result(target) and not aside.exists()
    # when a new result took its place, the old one is dropped
    aside.mkdir()
    result_marker.write_marker(aside, "run")
    with pytest.warns(UserWarning, match="removed 1"):
        output.remove_stale(target)
    assert not aside.exists() and result_marker.is_result(target)


def test_an_interrupt_inside_the_block_removes_the_temporary_folder(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        with output.atomic_folder(tmp_path / "x") as tmp:
            (tmp / "metrics.json").write_text("half")
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


# ---- single files: save_model, report --output ----------------------------------------------------


def _npz_writer(fh):
    meta = json.dumps({"written_by": "vprbench", "method": "flynet"})
    np.savez(fh, fna_index=np.zeros(3), meta=np.array(meta))


def test_write_file_atomic_rules(tmp_path):
    path = tmp_path / "models" / "m.npz"
    output.write_file_atomic(path, _npz_writer, recognise=result_marker.is_vprbench_npz, what="save_model")
    assert result_marker.is_vprbench_npz(path)
    with output.write_policy(), pytest.raises(UserError, match="exists; choose another path or pass --force"):
        output.write_file_atomic(path, _npz_writer, recognise=result_marker.is_vprbench_npz)
    output.write_file_atomic(path, _npz_writer, force=True, recognise=result_marker.is_vprbench_npz)
    other = tmp_path / "notes.npz"
    other.write_bytes(b"not a model")
    with pytest.raises(UserError, match="not written by vprbench"):
        output.write_file_atomic(other, _npz_writer, force=True, recognise=result_marker.is_vprbench_npz)
    assert other.read_bytes() == b"not a model"
    # within one run (a write policy) a file the run wrote may be written again, e.g. per repeat
    again = tmp_path / "again.npz"
    with output.write_policy(force=False):
        output.write_file_atomic(again, _npz_writer)
        output.write_file_atomic(again, _npz_writer)
    with output.write_policy(force=False), pytest.raises(UserError, match="exists"):
        output.write_file_atomic(again, _npz_writer)
    # inputs and output folders of the policy are off limits
    with output.write_policy(True, [("--reference", tmp_path / "models")], [tmp_path / "out"]):
        with pytest.raises(UserError, match="inside the input --reference"):
            output.write_file_atomic(tmp_path / "models" / "n.npz", _npz_writer)
        with pytest.raises(UserError, match="inside --output"):
            output.write_file_atomic(tmp_path / "out" / "n.npz", _npz_writer)
    assert no_hidden(tmp_path) == [] and no_hidden(tmp_path / "models") == []


def test_write_file_atomic_leaves_nothing_on_errors(tmp_path):
    def full(fh):
        fh.write(b"partial")
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(UserError, match="no space left"):
        output.write_file_atomic(tmp_path / "sub" / "m.npz", full)
    assert list(tmp_path.iterdir()) == []

    def broken(fh):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        output.write_file_atomic(tmp_path / "m.npz", broken)
    assert list(tmp_path.iterdir()) == []


def test_save_model_follows_the_output_rules(capsys, tmp_path, tiny_folders, no_compute):
    run = tmp_path / "done"
    run.mkdir()
    (run / "config.json").write_text("{}")
    result_marker.write_marker(run, "run")
    mine = tmp_path / "mine.npz"
    mine.write_bytes(b"a user's file")
    base = ["run", "--method", "flynet", *folder_args(tiny_folders), "--output", str(tmp_path / "new")]
    cases = [
        (str(run / "config.json"), "inside the vprbench result folder"),
        (str(mine), "exists"),
        (str(tiny_folders[0] / "m.npz"), "input --reference"),
        (str(tmp_path / "new" / "m.npz"), "inside --output"),
        (str(tmp_path), "is a folder"),
    ]
    for path, needle in cases:
        code, _, err = run_cli(capsys, *base, "--set", f"save_model={path}", "--force")
        assert_user_error(code, err, "save_model", needle)
    assert (run / "config.json").read_text() == "{}" and mine.read_bytes() == b"a user's file"
    code, _, err = run_cli(
        capsys, *base, "--set", f"save_model={mine}", "--set", f"load_model={mine}", "--force"
    )
    assert_user_error(code, err, "input")


@pytest.mark.slow
def test_report_output_follows_the_rules(capsys, tmp_path, tiny_folders):
    run = tmp_path / "run"
    assert run_cli(capsys, "run", *folder_args(tiny_folders), "--output", str(run))[0] == 0
    essay = tmp_path / "essay.md"
    essay.write_text("my essay")
    code, _, err = run_cli(capsys, "report", str(run), "--output", str(essay), "--force")
    assert_user_error(code, err, "not written by vprbench")
    assert essay.read_text() == "my essay"
    code, _, err = run_cli(capsys, "report", str(run), "--output", str(run / "metrics.json"), "--force")
    assert_user_error(code, err, "input")
    for fmt in ("markdown", "csv", "json"):
        target = tmp_path / f"report.{fmt}"
        assert run_cli(capsys, "report", str(run), "--format", fmt, "--output", str(target))[0] == 0
        code, _, err = run_cli(capsys, "report", str(run), "--format", fmt, "--output", str(target))
        assert_user_error(code, err, "exists", "--force")
        code, _, err = run_cli(
            capsys, "report", str(run), "--format", fmt, "--output", str(target), "--force"
        )
        assert code == 0, err
    assert no_hidden(tmp_path) == []


# ---- command-line inputs --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "value, needle",
    [("1.9", "whole frames"), ("nan", "finite"), ("inf", "finite"), ("-1", ">= 0"), ("1e12", "too large")],
)
def test_frame_tolerances(capsys, tmp_path, tiny_folders, value, needle, no_compute):
    code, _, err = run_cli(capsys, "run", *folder_args(tiny_folders, value), "--output", str(tmp_path / "o"))
    assert_user_error(code, err, "--tolerance", needle)
    code, _, err = run_cli(
        capsys, "run", "--dataset", "nordland-100", "--tolerance", value, "--output", str(tmp_path / "o")
    )
    assert_user_error(code, err, "--tolerance")


@pytest.mark.slow
def test_tolerances_that_are_fine(capsys, tmp_path, tiny_folders):
    code, _, err = run_cli(capsys, "run", *folder_args(tiny_folders, "2.0"), "--output", str(tmp_path / "a"))
    assert code == 0, err
    assert json.loads((tmp_path / "a" / "config.json").read_text())["dataset"]["tolerance"] == 2
    code, _, err = run_cli(capsys, "run", *SMALL, "--tolerance", "1.5", "--output", str(tmp_path / "b"))
    assert code == 0, err  # metres may be fractional
    for value in ("nan", "inf", "-0.5"):
        code, _, err = run_cli(capsys, "run", *SMALL, "--tolerance", value, "--output", str(tmp_path / "c"))
        assert_user_error(code, err, "--tolerance", "finite")


@pytest.mark.parametrize("seed", ["-1", str(2**32), "99999999999999999999"])
def test_seeds_outside_the_range(capsys, tmp_path, seed, no_compute):
    code, _, err = run_cli(capsys, "run", *SMALL, "--seed", seed, "--output", str(tmp_path / "o"))
    assert_user_error(code, err, "--seed")
    assert code == 2


def test_method_option_typos(capsys, tmp_path, no_compute):
    code, _, err = run_cli(capsys, "run", *SMALL, "--set", "method.widht=32", "--output", str(tmp_path / "o"))
    assert_user_error(code, err, "method.widht", "method.width")
    code, _, err = run_cli(
        capsys,
        "compare",
        *method_args("sad", "seqslam"),
        *SMALL,
        "--set",
        "method.dss=3",
        "--output",
        str(tmp_path / "o"),
    )
    assert_user_error(code, err, "method.dss", "compared methods", "method.ds")


@pytest.mark.slow
def test_a_method_key_of_one_compared_method_is_fine(capsys, tmp_path):
    code, _, err = run_cli(
        capsys,
        "compare",
        *method_args("sad", "seqslam"),
        *SMALL,
        "--set",
        "method.ds=5",
        "--output",
        str(tmp_path / "o"),
    )
    assert code == 0, err


@pytest.mark.parametrize(
    "content",
    [
        b"{not json",
        b"[1, 2]",
        b'"text"',
        b"[" * 100000 + b"]" * 100000,
        b'{"auc_pr": {"a": 1}}',
        b'{"timing": [1]}',
        b'{"model": "x"}',
        b"\xff\xfe\x00",
        b"",
        b'{"n_queries": 1' + b"0" * 5000 + b"}",
    ],
)
def test_report_on_malformed_metrics(capsys, tmp_path, content):
    run = tmp_path / "run"
    run.mkdir()
    (run / "metrics.json").write_bytes(content)
    code, out, err = run_cli(capsys, "report", str(run))
    assert_user_error(code, err, "metrics.json")
    assert code == 2


def test_unexpected_errors_are_one_line(capsys, tmp_path, monkeypatch):
    import vprbench.run.runner

    def eof(*args, **kwargs):
        raise EOFError("Ran out of input")

    monkeypatch.setattr(vprbench.run.runner, "run_method", eof)
    code, _, err = run_cli(capsys, "run", *SMALL, "--output", str(tmp_path / "o"))
    assert_user_error(code, err, "Ran out of input")
    assert code == 2

    def bug(*args, **kwargs):
        raise RuntimeError("something\nbroke")

    monkeypatch.setattr(vprbench.run.runner, "run_method", bug)
    code, _, err = run_cli(capsys, "run", *SMALL, "--output", str(tmp_path / "o"))
    assert_user_error(code, err, "internal error", "RuntimeError")
    assert not (tmp_path / "o").exists()
