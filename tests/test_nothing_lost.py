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
from test_cli import run_cli

REPO = Path(__file__).resolve().parents[1]

# a run whose clock is frozen, so that two of them choose the same default name runs/STAMP-sad
FROZEN_RUN = textwrap.dedent(
    """
    import datetime, sys
    import vprbench.cli_options as o

    class Frozen(datetime.datetime):
        @classmethod
        def now(cls, tz=None):
            return cls(2026, 1, 2, 3, 4, 5)

    o._dt = type("dt", (), {"datetime": Frozen})
    from vprbench.cli import main
    sys.argv = ["vprbench", "run", "--method", "sad", "--dataset", "synthetic", "--set", "n=30",
                "--warmup", "0"]
    main()
    """
)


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
