"""Nothing a user started is lost or made unreadable: default output names that two runs started at
once never share, and one permission rule (the umask's) for every file and folder of every result."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from helpers import REPO, run_cli

# a run whose clock is frozen, so that two of them choose the same default name runs/STAMP-sad
FROZEN_RUN = textwrap.dedent(
    """
    import datetime, sys
    import vprbench.cli._options as o

    class Frozen(datetime.datetime):
        @classmethod
        def now(cls, tz=None):
            return cls(2026, 1, 2, 3, 4, 5)

    o._dt = type("dt", (), {"datetime": Frozen})
    from vprbench.cli.main import main
    sys.argv = ["vprbench", "run", "--method", "sad", "--dataset", "synthetic", "--set", "n=30",
                "--warmup", "0"]
    main()
    """
)


@pytest.mark.subprocess
def test_two_runs_started_at_once_with_the_same_default_name_both_keep_their_work(tmp_path: Path) -> None:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", FROZEN_RUN],
            cwd=tmp_path,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        for _ in range(2)
    ]
    outs = [p.communicate(timeout=300) for p in procs]
    for p, (_, err) in zip(procs, outs):
        assert p.returncode == 0, err.decode()
    folders = sorted(p.name for p in (tmp_path / "runs").iterdir())
    assert folders == ["20260102-030405-sad", "20260102-030405-sad-2"], folders
    for name in folders:
        assert (tmp_path / "runs" / name / ".vprbench-result").is_file()
    said = {line for stdout, _ in outs for line in stdout.decode().splitlines() if line.startswith("wrote ")}
    assert said == {f"wrote runs/{name}/" for name in folders}  # each says where its result went


def _modes(folder: Path) -> dict[str, set[str]]:
    """Permission bits of every file and folder under ``folder`` (the folder included)."""
    found: dict[str, set[str]] = {"files": set(), "folders": {oct(stat.S_IMODE(folder.stat().st_mode))}}
    for root, dirs, files in os.walk(folder):
        found["folders"] |= {oct(stat.S_IMODE(os.stat(os.path.join(root, d)).st_mode)) for d in dirs}
        found["files"] |= {oct(stat.S_IMODE(os.stat(os.path.join(root, f)).st_mode)) for f in files}
    return found


@pytest.fixture
def umask_022():
    old = os.umask(0o022)
    yield
    os.umask(old)


SMALL = ("--method", "sad", "--dataset", "synthetic", "--set", "n=30", "--warmup", "0")


@pytest.mark.slow
def test_every_result_gets_the_umask_permissions(tmp_path: Path, capsys, umask_022) -> None:
    spec = tmp_path / "spec.toml"
    spec.write_text(
        '[sweep]\nseeds = "0"\nwarmup = 0\n[[method]]\nname = "sad"\n'
        '[[pair]]\ndataset = "synthetic"\noptions = { n = 30 }\n'
    )
    commands = {
        "run": ["run", *SMALL],
        "compare": ["compare", *SMALL],
        "seeds": ["compare", *SMALL, "--seeds", "0-1"],
        "sweep": ["sweep", str(spec)],
    }
    for name, args in commands.items():
        code, _, err = run_cli(capsys, *args, "--output", str(tmp_path / name))
        assert code == 0, err
        assert _modes(tmp_path / name) == {"files": {"0o644"}, "folders": {"0o755"}}, name


def test_provenance_records_the_working_directory_and_absolute_paths(
    tmp_path: Path, capsys, monkeypatch, tiny_folders
) -> None:
    import json

    monkeypatch.chdir(tmp_path)
    Path("gt.csv").write_text("query_index,ref_index\n" + "".join(f"{i},{i}\n" for i in range(12)))
    code, _, err = run_cli(
        capsys,
        "run",
        "--reference",
        "ref",
        "--query",
        "query",
        "--ground-truth",
        "gt.csv",
        "--warmup",
        "0",
        "--output",
        "out",
    )
    assert code == 0, err
    config = json.loads((tmp_path / "out" / "config.json").read_text())
    assert config["provenance"]["working_directory"] == str(tmp_path)
    assert config["dataset"]["ground_truth_file"] == "gt.csv"  # as given, and absolute beside it
    assert config["dataset"]["absolute_paths"] == {
        "reference": str(tmp_path / "ref"),
        "query": str(tmp_path / "query"),
        "ground_truth_file": str(tmp_path / "gt.csv"),
    }


@pytest.mark.slow
def test_report_output_never_goes_into_another_result(tmp_path: Path, capsys) -> None:
    spec = tmp_path / "spec.toml"
    spec.write_text(
        '[sweep]\nseeds = "0"\nwarmup = 0\n[[method]]\nname = "sad"\n'
        '[[pair]]\ndataset = "synthetic"\noptions = { n = 30 }\n'
    )
    assert run_cli(capsys, "sweep", str(spec), "--output", str(tmp_path / "sweep"))[0] == 0
    assert run_cli(capsys, "run", *SMALL, "--output", str(tmp_path / "run"))[0] == 0
    before = sorted(p.name for p in (tmp_path / "sweep").iterdir())
    for target in ("sweep/r.md", "sweep/cells/r.md", "run/r.md"):
        code, _, err = run_cli(capsys, "report", str(tmp_path / "run"), "--output", str(tmp_path / target))
        assert code == 2 and "lies inside the" in err, (target, err)
    assert sorted(p.name for p in (tmp_path / "sweep").iterdir()) == before
    assert not (tmp_path / "sweep" / "cells" / "r.md").exists()


def test_a_default_name_taken_between_choosing_and_checking_moves_to_the_next_free_one(
    capsys, tmp_path: Path, monkeypatch
) -> None:
    # another run finished in runs/STAMP-sad after this one chose that name, before it checked it
    monkeypatch.chdir(tmp_path)
    args = ["run", "--method", "sad", "--dataset", "synthetic", "--set", "n=20", "--warmup", "0"]
    code, _, err = run_cli(capsys, *args, "--output", "runs/20260102-030405-sad")
    assert code == 0, err
    import vprbench.cli._options as options

    monkeypatch.setattr(options, "_default_output", lambda stem: Path("runs/20260102-030405-sad"))
    code, out, err = run_cli(capsys, *args)
    assert code == 0, err
    assert "wrote runs/20260102-030405-sad-2/" in out
    assert (tmp_path / "runs" / "20260102-030405-sad-2" / ".vprbench-result").is_file()


def test_a_default_name_filled_while_it_is_checked_moves_to_the_next_free_one(
    capsys, tmp_path: Path, monkeypatch, run_folder: Path
) -> None:
    # another run's result lands in runs/STAMP-sad after the free name was chosen, as it is checked
    import shutil

    import vprbench.cli._options as options
    import vprbench.core.output_checks as checks

    monkeypatch.chdir(tmp_path)
    real, calls = checks.check_output, []

    def check_output(path, *args, **kwargs):
        calls.append(os.fspath(path))
        if len(calls) == 1:
            shutil.copytree(run_folder, path)  # the other run finished just now
        return real(path, *args, **kwargs)

    monkeypatch.setattr(checks, "check_output", check_output)
    monkeypatch.setattr(options, "_default_output", lambda stem: Path("runs/20260102-030405-sad"))
    args = ["run", "--method", "sad", "--dataset", "synthetic", "--set", "n=20", "--warmup", "0"]
    code, out, err = run_cli(capsys, *args)
    assert code == 0, err
    assert calls == ["runs/20260102-030405-sad", "runs/20260102-030405-sad-2"]
    assert "wrote runs/20260102-030405-sad-2/" in out
    assert (tmp_path / "runs" / "20260102-030405-sad" / "metrics.json").read_bytes() == (
        run_folder / "metrics.json"
    ).read_bytes()  # the other run's result is kept as it was
