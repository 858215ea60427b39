"""One plan from the command line and from a sweep spec; one executor choice for ``compare``:
``compare --robustness --workers 2`` writes what the same compare writes in this process."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
from helpers import run_cli, write_spec

from vprbench.cli._options import PairChoice
from vprbench.cli._plan import compare_plan
from vprbench.results.cell_index import read_index
from vprbench.run.plan import ORIGINAL, robustness_conditions
from vprbench.sweep.planning import spec_plan
from vprbench.sweep.spec_parse import load_spec

CHOICE = PairChoice(dataset_name="synthetic", set_options=("n=20", "epochs=3", "dataset.seed=4"))
TOML = """
[sweep]
seeds = "0-1"
warmup = 0

[[method]]
name = "sad"

[[method]]
name = "flynet"
options = {{ epochs = 3 }}

[[pair]]
dataset = "synthetic"
options = {{ n = 20, seed = 4 }}
{robust}
"""


def spec_of(tmp_path: Path, robust: str = ""):
    return spec_plan(load_spec(write_spec(tmp_path, TOML.format(robust=robust))))


def test_compare_flags_and_the_equivalent_spec_give_equal_plans(tmp_path: Path) -> None:
    flags = compare_plan(["sad", "flynet"], CHOICE, seeds="0-1", warmup=0)
    spec = spec_of(tmp_path)
    assert flags.cells == spec.cells and flags.settings == spec.settings and flags.seeds == (0, 1)
    # sad is unseeded (one cell), flynet once per seed, with its --set option routed to it
    assert [(c.method.label, c.seed) for c in flags.cells] == [
        ("sad", None),
        ("flynet[epochs=3]", 0),
        ("flynet[epochs=3]", 1),
    ]
    assert {c.pair.resolved["options"]["seed"] for c in flags.cells} == {4}
    # the sweep engine keys the same cells alike
    assert [c.key for c in flags.source.cells()] == [c.key for c in spec.source.cells()]
    other = compare_plan(["sad", "flynet"], CHOICE, seeds="0-2", warmup=0)
    assert other.cells != spec.cells


def test_robustness_is_the_same_plan_from_flags_and_from_a_spec(tmp_path: Path) -> None:
    flags = compare_plan(["sad", "flynet"], CHOICE, robustness=True, seeds="0-1", warmup=0)
    spec = spec_of(tmp_path, "robustness = true")
    assert flags.robustness and spec.robustness
    assert flags.cells == spec.cells and len(flags.cells) == 7 * 3
    # conditions outermost, in the standard order; the original is the pair itself
    assert flags.condition_names == [c.name for c in robustness_conditions(20)] == spec.condition_names
    assert (
        flags.cells[0].condition == ORIGINAL
        and flags.cells[0].pair.name == "synthetic:reference->query[n=20,seed=4]"
    )
    assert flags.cells[-1].condition.options == {"reverse": True}
    assert flags.cells[-1].pair.name.endswith(" [reverse]")
    # each condition is its own cell key; the original's is that of the plain sweep's
    keys = [c.key for c in spec.source.cells()]
    assert len(set(keys)) == len(keys) == 21
    (tmp_path / "plain").mkdir()
    plain = [c.key for c in spec_of(tmp_path / "plain").source.cells()]
    assert set(plain) < set(keys)


def test_a_spec_plans_a_cell_per_seed_or_one_run_per_method(tmp_path: Path) -> None:
    spec = load_spec(write_spec(tmp_path, TOML.format(robust="")))
    seeded = spec_plan(spec)
    assert seeded.seeds == (0, 1) and seeded.settings.seed == 0
    assert [(c.method.name, c.seed) for c in seeded.cells] == [("sad", None), ("flynet", 0), ("flynet", 1)]
    once = spec_plan(spec, one_run_per_method=True, seed=7)
    assert once.seeds is None and once.settings.seed == 7
    assert [(c.method.name, c.seed) for c in once.cells] == [("sad", None), ("flynet", None)]
    assert [c.run_seed(once.settings) for c in once.cells] == [7, 7]
    # a plain compare (no --seeds) is that one run per method with --seed
    plain = compare_plan(["sad", "flynet"], CHOICE, warmup=0)
    assert plain.seeds is None and [c.seed for c in plain.cells] == [None, None]


def test_a_spec_refuses_a_robustness_that_is_not_a_boolean(tmp_path: Path, capsys) -> None:
    path = write_spec(tmp_path, TOML.format(robust='robustness = "yes"'))
    code, _, err = run_cli(capsys, "sweep", str(path), "--dry-run")
    assert code == 2 and "pair #1: robustness must be true or false, got 'yes'" in err


def test_a_robustness_spec_runs_every_condition_as_a_pair(tmp_path: Path, capsys) -> None:
    path = write_spec(tmp_path, TOML.format(robust="robustness = true").replace('"0-1"', "0"))
    code, out, err = run_cli(capsys, "sweep", str(path), "--dry-run")
    assert code == 0, err
    assert "14 cells: 2 method variant(s) (1 seeded) x 7 pair(s) x 1 seed(s)" in out
    assert "flynet[epochs=3] | synthetic:reference->query[n=20,seed=4] [speed 0.5] | seed 0" in out


@pytest.mark.slow
@pytest.mark.subprocess
def test_robustness_on_two_workers_writes_what_this_process_writes(tmp_path: Path, capsys) -> None:
    pytest.importorskip("distributed")
    args = ["compare", "--robustness", "--method", "flynet", "--dataset", "synthetic", "--set", "n=10"]
    args += ["--set", "epochs=1", "--warmup", "0", "--seed", "2", "--seeds", "0-1"]
    here, there = tmp_path / "here", tmp_path / "there"
    code, _, err = run_cli(capsys, *args, "--output", str(here))
    assert code == 0, err
    code, _, err = run_cli(capsys, *args, "--workers", "2", "--output", str(there))
    assert code == 0, err
    for name in ("robustness.csv", "robustness_summary.csv", "robustness.md", "robustness.png"):
        assert (here / name).read_bytes() == (there / name).read_bytes(), name
    table = pd.read_csv(there / "robustness.csv", dtype={"seed": "Int64"})
    assert set(table["method"]) == {"flynet[epochs=1]", "prior"} and table["condition"].nunique() == 7
    assert sorted(table["seed"].dropna().unique()) == [0, 1]
    made = sorted(p.parent.relative_to(there) for p in there.rglob("metrics.json"))
    assert made == sorted(p.parent.relative_to(here) for p in here.rglob("metrics.json")) and len(made) == 21
    wanted = ("speed 2", "flynet[epochs=1]", 1)
    (cell,) = [c for c in read_index(there).cells if (c.condition, c.label, c.seed) == wanted]
    assert cell.folder == "speed_2__flynet_epochs=1__seed-1"
    config = (there / "cells" / cell.folder / "config.json").read_text()
    assert '"workers": 2' in config  # the runs really ran on the cluster


@pytest.mark.slow
def test_a_robustness_sweep_gives_the_values_of_compare_robustness(tmp_path: Path, capsys) -> None:
    spec = (
        '[sweep]\nwarmup = 0\nrobustness = true\n[[method]]\nname = "sad"\n[[pair]]\ndataset = "synthetic"\n'
    )
    spec += "options = { n = 12 }\n"
    code, _, err = run_cli(capsys, "sweep", str(write_spec(tmp_path, spec)), "--output", str(tmp_path / "sw"))
    assert code == 0, err
    args = ["compare", "--robustness", "--method", "sad", "--dataset", "synthetic", "--set", "n=12"]
    code, _, err = run_cli(capsys, *args, "--warmup", "0", "--output", str(tmp_path / "rob"))
    assert code == 0, err
    rob = pd.read_csv(tmp_path / "rob" / "robustness.csv")
    rob = rob[(rob.name == "sad") & (rob.metric == "auc_pr")].set_index("condition")["value"]
    swept = pd.read_csv(tmp_path / "sw" / "results.csv")
    swept = swept[swept.metric == "auc_pr"].set_index("pair")["value"]
    base = "synthetic:reference->query[n=12]"
    assert len(swept) == len(rob) == 7
    for condition, value in rob.items():
        assert swept[base if condition == "original" else f"{base} [{condition}]"] == value, condition


@pytest.mark.slow
@pytest.mark.subprocess
def test_robustness_on_an_existing_cluster_writes_what_this_process_writes(tmp_path: Path, capsys) -> None:
    pytest.importorskip("distributed")
    from helpers import dask_cluster

    args = ["compare", "--robustness", "--method", "sad", "--dataset", "synthetic", "--set", "n=10"]
    args += ["--warmup", "0"]
    code, _, err = run_cli(capsys, *args, "--output", str(tmp_path / "here"))
    assert code == 0, err
    with dask_cluster(tmp_path, 2) as cluster:
        code, _, err = run_cli(
            capsys, *args, "--scheduler", cluster.address, "--output", str(tmp_path / "there")
        )
    assert code == 0, err
    assert f"14 runs on the Dask cluster at {cluster.address} of 2 worker(s)" in err
    for name in ("robustness.csv", "robustness.md"):
        assert (tmp_path / "here" / name).read_text() == (tmp_path / "there" / name).read_text(), name


@pytest.mark.slow
def test_run_and_a_one_method_compare_run_the_same_cell_to_equal_results(
    tmp_path: Path, capsys, plans: list
) -> None:
    import json

    args = ["--method", "flynet", "--dataset", "synthetic", "--set", "n=12", "--set", "epochs=1"]
    args += ["--seed", "2", "--warmup", "0"]
    code, _, err = run_cli(capsys, "run", *args, "--output", str(tmp_path / "run"))
    assert code == 0, err
    code, _, err = run_cli(capsys, "compare", *args, "--output", str(tmp_path / "cmp"))
    assert code == 0, err
    ran, compared = plans
    assert ran.cells == compared.cells and len(ran.cells) == 1
    assert ran.settings.seed == compared.settings.seed == 2
    (cell,) = read_index(tmp_path / "cmp").cells
    assert (cell.folder, cell.label) == ("flynet_epochs=1", "flynet[epochs=1]")
    one, other = tmp_path / "run", tmp_path / "cmp" / "cells" / cell.folder

    def without_timing(folder: Path) -> dict:
        return {k: v for k, v in json.loads((folder / "metrics.json").read_text()).items() if k != "timing"}

    assert without_timing(one) == without_timing(other)
    assert without_timing(one)["n_queries"] == 12
    same = [p.name for p in one.iterdir() if p.suffix in (".csv", ".npy", ".npz", ".txt")]
    assert {"similarity.npy", "matches.csv", "pr_curve.csv"} <= set(same)
    for name in same:
        assert (one / name).read_bytes() == (other / name).read_bytes(), name
