"""What the README and the shipped files tell a user is what vprbench does: the example spec's
comments name the labels it produces, a multi-folder report keeps a sweep's pair names, the specs the
README runs are shipped, and a missing spec is answered without pointing at a checkout's file."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from helpers import REPO, assert_user_error, run_cli

from vprbench.sweep import load_spec


def test_the_example_specs_comments_name_only_labels_it_produces() -> None:
    path = REPO / "benchmarks" / "sweep_example.toml"
    spec = load_spec(path)
    labels = {m.label for m in spec.methods} | {p.name for p in spec.pairs}
    comments = " ".join(line.split("#", 1)[1] for line in path.read_text().splitlines() if "#" in line)
    named = set(re.findall(r"[a-z+]+\[[a-z_]+=[^\]]+\]", comments))
    assert named, "the comments name some labels"
    for name in named:
        assert name in labels or any(label.endswith(name) for label in labels), (name, sorted(labels))


def test_every_spec_the_readme_runs_is_shipped() -> None:
    readme = (REPO / "README.md").read_text()
    specs = set(re.findall(r"vprbench sweep (\S+\.toml)", readme)) - {"SPEC.toml"}
    assert specs
    for spec in specs:
        assert (REPO / spec).is_file(), spec
        load_spec(REPO / spec)


def test_a_missing_spec_is_answered_without_a_checkouts_file(capsys, tmp_path: Path) -> None:
    code, _, err = run_cli(capsys, "sweep", str(tmp_path / "nope.toml"))
    assert_user_error(code, err, "does not exist", '[[method]] name = "sad"')
    assert "benchmarks/" not in err


@pytest.mark.slow
def test_a_report_of_several_folders_keeps_the_sweeps_pair_names(capsys, tmp_path: Path) -> None:
    spec = tmp_path / "s.toml"
    spec.write_text(
        '[sweep]\nseeds = "0"\nwarmup = 0\n[[method]]\nname = "sad"\n[[pair]]\ndataset = "synthetic"\n'
        "options = { n = 30 }\ngrid = { speed = [2.0] }\n"
    )
    assert run_cli(capsys, "sweep", str(spec), "--output", str(tmp_path / "sw"))[0] == 0
    args = ("run", "--method", "sad", "--dataset", "synthetic", "--set", "n=20", "--warmup", "0")
    assert run_cli(capsys, *args, "--output", str(tmp_path / "run"))[0] == 0
    code, own, _ = run_cli(capsys, "report", str(tmp_path / "sw"))
    assert code == 0 and "[n=30,speed=2]" in own
    code, mixed, err = run_cli(capsys, "report", str(tmp_path / "sw"), str(tmp_path / "run"))
    assert code == 0, err
    assert "speed=2]" in mixed and "speed=2.0" not in mixed
