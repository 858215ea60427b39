"""``compare --robustness --seeds``: one run per seed of every seeded method, per-seed drops and
gains, ``mean ± sd [min, max]`` cells; without ``--seeds`` the report of one seed."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import assert_user_error, run_cli

from vprbench.cli import main as cli
from vprbench.results.cell_index import read_index

CONDITIONS = ["original", "speed 0.5", "speed 1.5", "speed 2", "offset 5", "pauses", "reverse"]
FOLDERS = ["original", "speed_0.5", "speed_1.5", "speed_2", "offset_5", "pauses", "reverse"]
FC, FLY = "flynet+cann[epochs=3]", "flynet[epochs=3]"
FRONT_GAINS = "sequence methods: auc_pr gain over their single-frame front end"
BASE = ["compare", "--robustness", "--dataset", "synthetic", "--set", "n=20", "--warmup", "0"]


@pytest.fixture(scope="module")
def seeded(tmp_path_factory) -> Path:
    """One robustness run with seeds 0-2: flynet+cann (seeded; adds flynet and prior) and sad."""
    out = tmp_path_factory.mktemp("robustness") / "out"
    args = [*BASE, "--method", "flynet+cann", "--method", "sad", "--set", "epochs=3", "--seeds", "0-2"]
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(sys, "argv", ["vprbench", *args, "--output", str(out)])
        with pytest.raises(SystemExit) as done:
            cli.main()
    assert done.value.code in (0, None), f"vprbench exited with {done.value.code}"
    return out


def rows(out: Path) -> pd.DataFrame:
    return pd.read_csv(out / "robustness.csv", dtype={"seed": "Int64"})


@pytest.mark.slow
def test_one_folder_per_seed_for_seeded_methods_one_for_the_others(seeded: Path) -> None:
    cells = read_index(seeded).cells
    assert sorted(c.folder for c in cells) == sorted(p.name for p in (seeded / "cells").iterdir())
    for condition, folder in zip(CONDITIONS, FOLDERS):
        for label in (FC, FLY):
            mine = sorted((c.seed, c.folder) for c in cells if (c.condition, c.label) == (condition, label))
            method = f"{folder}__{label.replace('[', '_').replace(']', '')}"
            assert mine == [(s, f"{method}__seed-{s}") for s in (0, 1, 2)]
            on_disk = sorted(p.name for p in (seeded / "cells").glob(f"{method}__seed-*"))
            assert on_disk == [name for _, name in mine]
            assert all((seeded / "cells" / name / ".vprbench-result").is_file() for _, name in mine)
        for name in ("sad", "prior"):
            (cell,) = [c for c in cells if (c.condition, c.label) == (condition, name)]
            assert (cell.folder, cell.seed) == (f"{folder}__{name}", None)
            run = seeded / "cells" / cell.folder
            assert (run / ".vprbench-result").is_file() and (run / "metrics.json").is_file()
            assert not list((seeded / "cells").glob(f"{folder}__{name}__seed-*"))
    table = rows(seeded)
    auc = table[table.metric == "auc_pr"]
    assert auc.groupby("name").size().to_dict() == {"flynet+cann": 21, "flynet": 21, "sad": 7, "prior": 7}
    assert auc[auc.name == "sad"]["seed"].isna().all()  # unseeded: seed left empty
    assert sorted(auc[auc.name == "flynet"]["seed"].unique()) == [0, 1, 2]


def md_cells(out: Path, heading: str, method: str) -> dict[str, str]:
    text = (out / "robustness.md").read_text()
    block = text.split(f"## {heading}\n", 1)[1].split("\n## ", 1)[0]
    lines = [line for line in block.splitlines() if line.startswith("| ")]
    cols = [c.strip() for c in lines[0].strip("|").split("|")][1:]
    for line in lines[1:]:
        cells = [c.strip() for c in line.strip("|").split("|")]
        if cells[0] == method:
            return dict(zip(cols, cells[1:]))
    raise AssertionError(f"{method} not in {heading}")


NUMBER = r"([+-]?\d+\.\d+)"


@pytest.mark.slow
def test_md_cells_are_mean_sd_min_max_of_the_per_seed_rows(seeded: Path) -> None:
    text = (seeded / "robustness.md").read_text()
    assert text.startswith("# Robustness: ") and "(seeds 0-2)" in text.splitlines()[0]
    table = rows(seeded)
    for metric, heading in (("auc_pr", "auc_pr"), ("recall_at_1", "recall@1")):
        for cond in ("original", "speed 2"):
            cell = md_cells(seeded, heading, FC)[cond]
            m = re.fullmatch(rf"{NUMBER} ± {NUMBER} \[{NUMBER}, {NUMBER}\]", cell)
            assert m, cell
            v = table[(table.name == "flynet+cann") & (table.metric == metric) & (table.condition == cond)]
            v = v.sort_values("seed")["value"].to_numpy()
            assert len(v) == 3
            want = [v.mean(), np.std(v, ddof=1), v.min(), v.max()]
            assert [float(g) for g in m.groups()] == pytest.approx(want, abs=5.1e-4)
        sad = md_cells(seeded, heading, "sad")["original"]
        value = table[(table.name == "sad") & (table.metric == metric) & (table.condition == "original")]
        assert sad == f"{value['value'].iloc[0]:.3f}"  # unseeded: the single value


@pytest.mark.slow
def test_gains_pair_seed_with_seed_and_use_an_unseeded_methods_single_value(seeded: Path) -> None:
    table = rows(seeded)

    def value(name: str, metric: str, cond: str, seed=None) -> float:
        sel = table[(table.name == name) & (table.metric == metric) & (table.condition == cond)]
        sel = sel[sel.seed.isna()] if seed is None else sel[sel.seed == seed]
        assert len(sel) == 1, (name, metric, cond, seed)
        return float(sel["value"].iloc[0])

    cond = "original"
    fly = [value("flynet", "auc_pr", cond, s) for s in range(3)]
    assert len(set(fly)) > 1  # the seeds differ, so pairing seed with seed is tested
    for s in range(3):
        gain = value("flynet+cann", "auc_pr_gain_over_front_end", cond, s)
        assert gain == pytest.approx(value("flynet+cann", "auc_pr", cond, s) - fly[s], abs=1e-12)
        prior = value("flynet+cann", "auc_pr_gain_over_prior", "speed 2", s)
        want = value("flynet+cann", "auc_pr", "speed 2", s) - value("prior", "auc_pr", "speed 2")
        assert prior == pytest.approx(want, abs=1e-12)
        drop = value("flynet", "auc_pr_drop", "offset 5", s)
        assert drop == pytest.approx(fly[s] - value("flynet", "auc_pr", "offset 5", s), abs=1e-12)
    gains = [value("flynet+cann", "auc_pr_gain_over_front_end", cond, s) for s in range(3)]
    m = re.fullmatch(rf"{NUMBER} ± {NUMBER} .*", md_cells(seeded, FRONT_GAINS, FC)[cond])
    assert m and [float(g) for g in m.groups()] == pytest.approx(
        [np.mean(gains), np.std(gains, ddof=1)], abs=5.1e-4
    )
    summary = pd.read_csv(seeded / "robustness_summary.csv")
    row = summary[(summary.name == "flynet+cann") & (summary.metric == "auc_pr_gain_over_front_end")]
    row = row[row.condition == cond].iloc[0]
    assert (row["n"], row["mean"]) == (3, pytest.approx(np.mean(gains)))


@pytest.mark.slow
def test_without_seeds_the_report_of_one_seed(tmp_path: Path, capsys) -> None:
    out = tmp_path / "one"
    code, stdout, err = run_cli(capsys, *BASE, "--method", "sad", "--output", str(out))
    assert code == 0, err
    table = pd.read_csv(out / "robustness.csv")
    assert list(table.columns) == ["condition", "method", "name", "metric", "value", "n_queries"]
    assert list(dict.fromkeys(table.condition)) == CONDITIONS
    assert sorted(p.name for p in out.iterdir()) == [
        ".vprbench-result",
        "cells",
        "index.json",
        "robustness.csv",
        "robustness.md",
        "robustness.png",
    ]
    cells = read_index(out).cells
    assert sorted(c.folder for c in cells) == sorted(p.name for p in (out / "cells").iterdir())
    for condition, folder in zip(CONDITIONS, FOLDERS):
        mine = sorted((c.label, c.folder, c.seed) for c in cells if c.condition == condition)
        assert mine == [("prior", f"{folder}__prior", None), ("sad", f"{folder}__sad", None)]
        assert (out / "cells" / f"{folder}__sad" / "metrics.json").is_file()
    text = (out / "robustness.md").read_text()
    assert "seeds" not in text.splitlines()[0] and "±" not in text and "±" not in stdout
    auc = table[(table.metric == "auc_pr") & (table.name == "sad")].set_index("condition")["value"]
    assert md_cells(out, "auc_pr", "sad")["speed 2"] == f"{auc['speed 2']:.3f}"


@pytest.mark.parametrize(
    "extra, needles",
    [
        (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], ["--workers N or --scheduler ADDRESS"]),
        (
            ["--scheduler", "tcp://127.0.0.1:1", "--scheduler-timeout", "1"],
            ["could not connect to the Dask scheduler", "127.0.0.1:1"],
        ),
        (["--seeds", "0-2", "--bootstrap", "10"], ["--bootstrap"]),
        (["--seeds", "3-1"], ["runs backwards"]),
    ],
)
def test_what_robustness_refuses_is_one_line(tmp_path: Path, capsys, extra, needles) -> None:
    out = tmp_path / "refused"
    code, _, err = run_cli(capsys, *BASE, "--method", "sad", *extra, "--output", str(out))
    assert code == 2
    assert_user_error(code, err, *needles)
    assert not out.exists()
