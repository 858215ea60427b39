"""``vprbench report`` on run, compare, robustness and sweep folders and any mix of them."""

from __future__ import annotations

import io
import json
import shutil
import textwrap
from dataclasses import replace
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner
from helpers import assert_user_error, method_args, run_cli, sweep_spec

from vprbench import __version__
from vprbench.cli.main import cli
from vprbench.core.config import safe_name
from vprbench.results.cell_index import IndexedCell, cell_name, read_index, write_index

SYNTHETIC = ("--dataset", "synthetic", "--warmup", "0")
SPEC = sweep_spec()


def invoke(*args: str) -> None:
    result = CliRunner().invoke(cli, list(args))
    assert result.exit_code == 0, result.output


@pytest.fixture(scope="module")
def made(tmp_path_factory) -> dict[str, Path]:
    """One folder of each kind, a run whose ground truth came from a file, and how many runs each holds."""
    root = tmp_path_factory.mktemp("report")
    invoke("run", "--method", "sad", *SYNTHETIC, "--set", "n=30", "--output", str(root / "run"))
    truth = root / "truth.csv"
    truth.write_text("query_index,ref_index\n" + "".join(f"{q},{q}\n" for q in range(30)))
    gt_args = ("--set", "n=30", "--ground-truth", str(truth), "--output", str(root / "gt"))
    invoke("run", "--method", "sad", *SYNTHETIC, *gt_args)
    invoke(
        "compare",
        *method_args("sad", "prior"),
        *SYNTHETIC,
        "--set",
        "n=30",
        "--output",
        str(root / "cmp"),
    )
    rob = ("compare", "--robustness", "--method", "sad", "--method", "prior", *SYNTHETIC, "--set", "n=40")
    invoke(*rob, "--output", str(root / "rob"))
    (root / "spec.toml").write_text(textwrap.dedent(SPEC))
    invoke("sweep", str(root / "spec.toml"), "--output", str(root / "sweep"))
    return {
        "root": root,
        "run": root / "run",
        "gt": root / "gt",
        "compare": root / "cmp",
        "robustness": root / "rob",
        "sweep": root / "sweep",
    }


def n_runs(made: dict[str, Path], kind: str) -> int:
    """Run folders counted from the disk, not through vprbench.reports.report."""
    folder = made[kind]
    if kind == "run":
        return 1
    if kind in ("compare", "robustness"):
        cells = read_index(folder).cells
        assert len(cells) == len(list(folder.glob("cells/*/.vprbench-result")))  # every cell listed
        return sum((folder / "cells" / c.folder / ".vprbench-result").is_file() for c in cells)
    cells = [json.loads(p.read_text())["cell"] for p in folder.glob("cells/*/.vprbench-result")]
    return sum(c["status"] == "ok" for c in cells)


def report(capsys, *args: str) -> str:
    code, out, err = run_cli(capsys, "report", *args)
    assert code == 0, err
    return out


def table_rows(markdown: str) -> list[list[str]]:
    """The body rows of the first markdown table, as cells."""
    lines = [line for line in markdown.splitlines() if line.startswith("|")]
    return [[c.strip() for c in line.strip("|").split("|")] for line in lines[2:]]


@pytest.mark.slow
@pytest.mark.parametrize("fmt", ["markdown", "csv", "json"])
@pytest.mark.parametrize("kind", ["run", "compare", "robustness"])
def test_each_folder_kind_gives_one_row_per_run(capsys, made, kind, fmt) -> None:
    out = report(capsys, str(made[kind]), "--format", fmt)
    expected = n_runs(made, kind)
    assert expected >= (1 if kind == "run" else 2)
    if fmt == "markdown":
        assert out.startswith("| dataset | method | kind |")
        rows = table_rows(out)
        assert len(rows) == expected and {r[2] for r in rows} == {kind}
    elif fmt == "csv":
        tidy = pd.read_csv(io.StringIO(out))
        assert tidy["run"].nunique() == expected and set(tidy["kind"]) == {kind}
        assert (tidy.groupby("metric").size() == expected).all()
    else:
        rows = json.loads(out)
        assert len(rows) == expected and {r["kind"] for r in rows} == {kind}


@pytest.mark.slow
@pytest.mark.parametrize("fmt", ["markdown", "csv", "json"])
def test_a_single_sweep_keeps_its_own_report(capsys, made, fmt) -> None:
    out = report(capsys, str(made["sweep"]), "--format", fmt)
    if fmt == "markdown":
        assert out.startswith("# vprbench sweep: ") and "flynet[epochs=2]" in out and " ± " in out
    elif fmt == "csv":
        assert out == (made["sweep"] / "summary.csv").read_text()
    else:
        assert json.loads(out) == json.loads(
            pd.read_csv(made["sweep"] / "summary.csv").to_json(orient="records")
        )


@pytest.mark.slow
def test_robustness_rows_carry_their_condition(capsys, made) -> None:
    rows = json.loads(report(capsys, str(made["robustness"]), "--format", "json"))
    conditions = list(dict.fromkeys(pd.read_csv(made["robustness"] / "robustness.csv")["condition"]))
    assert [r["condition"] for r in rows[::2]] == conditions  # two methods per condition, in run order
    cells = {c.folder: c for c in read_index(made["robustness"]).cells}
    for r in rows:
        run = Path(r["run"])
        assert run.parent.name == "cells" and run.name == cell_name(r["method"], r["condition"])
        assert cells[run.name].condition == r["condition"] and cells[run.name].label == r["method"]
        assert r["pair"] == rows[0]["dataset"]  # the pair every condition resamples
    assert any(r["dataset"] != r["pair"] for r in rows)


@pytest.mark.slow
@pytest.mark.parametrize("fmt", ["markdown", "csv", "json"])
def test_a_mix_of_all_four_kinds(capsys, made, fmt) -> None:
    kinds = ("run", "compare", "robustness", "sweep")
    out = report(capsys, *(str(made[k]) for k in kinds), "--format", fmt)
    counts = {k: n_runs(made, k) for k in kinds}
    if fmt == "json":
        rows = pd.DataFrame(json.loads(out))
        assert rows.groupby("kind").size().to_dict() == counts
        sweep = rows[rows["kind"] == "sweep"]
        assert sorted(sweep["seed"].dropna().astype(int)) == [0, 1]  # sad is unseeded: no seed
        assert sweep["seed"].isna().sum() == 1
    elif fmt == "csv":
        tidy = pd.read_csv(io.StringIO(out))
        assert tidy.groupby("kind")["run"].nunique().to_dict() == counts
        assert {"kind", "pair", "condition", "seed", "tolerance", "vprbench_version"} <= set(tidy.columns)
    else:
        assert out.startswith("# vprbench report")
        rows = table_rows(out)
        header = [line for line in out.splitlines() if line.startswith("| method |")][0]
        assert header.startswith("| method | pair | condition | tolerance | runs | seeds | auc_pr |")
        assert sum(int(r[4]) for r in rows) == sum(counts.values())
        flynet = [r for r in rows if r[0] == "flynet[epochs=2]"]
        assert len(flynet) == 1 and flynet[0][4:6] == ["2", "0, 1"] and " ± " in flynet[0][6]
        # sad on the same pair from the run, the compare and the sweep: one group of three runs
        sad = [r for r in rows if r[0] == "sad" and r[2] == ""]
        assert len(sad) == 1 and sad[0][4] == "3"
        conditions = set(pd.read_csv(made["robustness"] / "robustness.csv")["condition"])
        assert {r[2] for r in rows if r[0] == "sad"} == conditions | {""}


@pytest.mark.slow
def test_the_tolerance_only_where_it_made_the_ground_truth(capsys, made) -> None:
    rows = json.loads(report(capsys, str(made["run"]), str(made["gt"]), "--format", "json"))
    assert (rows[0]["tolerance"], rows[0]["tolerance_unit"]) == (2.0, "metres")
    assert (rows[1]["tolerance"], rows[1]["tolerance_unit"]) == (None, None)
    md = table_rows(report(capsys, str(made["run"]), str(made["gt"])))
    assert [r[4] for r in md] == ["2 m", "–"]


@pytest.mark.slow
@pytest.mark.parametrize(
    "dataset, expected",
    [
        ({"tolerance": 3, "tolerance_unit": "frames", "ground_truth": "frame tolerance 3"}, 3),
        ({"tolerance": 3, "tolerance_unit": "frames"}, 3),
        ({"tolerance": None, "tolerance_unit": "frames", "ground_truth": "file gt.csv"}, None),
        ({"tolerance_unit": "frames", "ground_truth": "file gt.csv"}, None),
        ({"tolerance": 3, "tolerance_unit": "frames", "ground_truth": "file gt.npy"}, None),
        ({"tolerance": 3, "tolerance_unit": "frames", "ground_truth_file": "gt.npy"}, None),
        ({"tolerance": 3, "tolerance_unit": "file"}, None),
        ({}, None),
    ],
)
def test_tolerance_from_any_config(capsys, made, tmp_path, dataset, expected) -> None:
    run = tmp_path / "run"
    shutil.copytree(made["run"], run)
    config = json.loads((run / "config.json").read_text())
    config["dataset"] = dataset
    (run / "config.json").write_text(json.dumps(config))
    (row,) = json.loads(report(capsys, str(run), "--format", "json"))
    assert row["tolerance"] == expected and (row["tolerance_unit"] is None) == (expected is None)


@pytest.mark.slow
def test_compare_summary_has_seed_version_and_tolerance(made) -> None:
    summary = pd.read_csv(made["compare"] / "summary.csv")
    assert list(summary.columns[:7]) == [
        "dataset",
        "method",
        "run",
        "seed",
        "tolerance",
        "tolerance_unit",
        "vprbench_version",
    ]
    assert (summary["seed"] == 0).all() and (summary["vprbench_version"] == __version__).all()
    assert (summary["tolerance"] == 2.0).all() and (summary["tolerance_unit"] == "metres").all()
    assert set(summary["run"]) == {"cells/sad", "cells/prior"}
    assert set(summary["run"]) == {f"cells/{c.folder}" for c in read_index(made["compare"]).cells}


@pytest.mark.slow
def test_every_recall_at_k_is_a_column_in_order(capsys, made, tmp_path) -> None:
    run = tmp_path / "k20"
    shutil.copytree(made["run"], run)
    metrics = json.loads((run / "metrics.json").read_text())
    metrics["recall_at_20"] = 0.97
    metrics["recall_at_3"] = 0.9
    (run / "metrics.json").write_text(json.dumps(metrics))
    rows = json.loads(report(capsys, str(made["run"]), str(run), "--format", "json"))
    keys = [k for k in rows[0] if k.startswith("recall_at_")]
    assert keys == [
        "recall_at_1",
        "recall_at_3",
        "recall_at_5",
        "recall_at_10",
        "recall_at_20",
        "recall_at_100_precision",
    ]
    assert rows[1]["recall_at_20"] == 0.97 and rows[0]["recall_at_20"] is None
    md = report(capsys, str(made["run"]), str(run))
    header = md.splitlines()[0]
    assert "| recall_at_10 | recall_at_20 | recall_at_100_precision |" in header
    assert table_rows(md)[1][header.strip("|").split(" | ").index("recall_at_20")].strip() == "0.970"
    tidy = pd.read_csv(io.StringIO(report(capsys, str(run), "--format", "csv")))
    assert tidy.loc[tidy["metric"] == "recall_at_20", "value"].tolist() == [0.97]


@pytest.mark.slow
def test_report_output_files_are_recognised_for_every_kind(capsys, made, tmp_path) -> None:
    mix = [str(made[k]) for k in ("run", "compare", "robustness", "sweep")]
    for inputs in (mix, [str(made["sweep"])]):
        for fmt in ("markdown", "csv", "json"):
            target = tmp_path / f"r-{len(inputs)}.{fmt}"
            assert run_cli(capsys, "report", *inputs, "--format", fmt, "--output", str(target))[0] == 0
            code, _, err = run_cli(capsys, "report", *inputs, "--format", fmt, "--output", str(target))
            assert_user_error(code, err, "exists", "--force")
            code, _, err = run_cli(
                capsys, "report", *inputs, "--format", fmt, "--output", str(target), "--force"
            )
            assert code == 0, err


@pytest.mark.slow
def test_not_a_result_is_one_line(capsys, made, tmp_path) -> None:
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "notes.txt").write_text("hello")
    (tmp_path / "file.txt").write_text("hello")
    empty_compare = tmp_path / "cmp"
    empty_compare.mkdir()
    shutil.copy(made["compare"] / ".vprbench-result", empty_compare)
    broken_sweep = tmp_path / "sweep"
    shutil.copytree(made["sweep"], broken_sweep)
    (broken_sweep / "sweep.json").write_text("[1, 2")
    broken_config = tmp_path / "run"
    shutil.copytree(made["run"], broken_config)
    (broken_config / "config.json").write_text('{"seed": [1]}')
    cases = [
        (junk, "not a vprbench result"),
        (tmp_path / "file.txt", "is a file"),
        (tmp_path / "missing", "is missing"),
        (empty_compare, "no finished run"),
        (broken_sweep, "sweep.json"),
        (broken_config, "config.json"),
    ]
    for path, needle in cases:
        code, _, err = run_cli(capsys, "report", str(made["run"]), str(path))
        assert_user_error(code, err, str(path), needle)
        assert code == 2


def old_robustness_layout(folder: Path, dest: Path) -> Path:
    """A copy of the robustness result ``folder`` in the layout written before index.json:
    ``runs/CONDITION/METHOD/`` (``runs/CONDITION/METHOD/seed-S/`` for a run of one seed), no index."""
    shutil.copytree(folder, dest)
    for cell in read_index(dest).cells:
        run = dest / "runs" / safe_name(cell.condition) / safe_name(cell.label)
        run = run if cell.seed is None else run / f"seed-{cell.seed}"
        run.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(dest / "cells" / cell.folder, run)
    (dest / "cells").rmdir()
    (dest / "index.json").unlink()
    return dest


@pytest.mark.slow
def test_robustness_runs_one_folder_per_seed(capsys, made, tmp_path) -> None:
    """``runs/CONDITION/METHOD/seed-S/`` (``compare --robustness --seeds`` before index.json) is read too."""
    rob = old_robustness_layout(made["robustness"], tmp_path / "rob")
    new = json.loads(report(capsys, str(made["robustness"]), "--format", "json"))
    old = json.loads(report(capsys, str(rob), "--format", "json"))

    def same(rows: list[dict]) -> list[dict]:  # a condition's methods come in folder order there
        return sorted(
            (r | {"run": None} for r in rows),
            key=lambda r: (r["condition"], r["method"]),
        )

    assert same(old) == same(new)  # the same rows, whichever layout they were read from
    sad = rob / "runs" / "original" / "sad"
    shutil.move(sad, tmp_path / "seed-0")
    sad.mkdir()
    shutil.move(tmp_path / "seed-0", sad / "seed-0")
    shutil.copytree(sad / "seed-0", sad / "seed-1")
    config = json.loads((sad / "seed-1" / "config.json").read_text())
    (sad / "seed-1" / "config.json").write_text(json.dumps(config | {"seed": 1}))
    rows = json.loads(report(capsys, str(rob), "--format", "json"))
    assert len(rows) == n_runs(made, "robustness") + 1
    mine = [r for r in rows if r["method"] == "sad" and r["condition"] == "original"]
    assert [r["seed"] for r in mine] == [0, 1] and all(r["pair"] == mine[0]["dataset"] for r in rows)


@pytest.mark.slow
def test_robustness_cells_one_per_seed(capsys, made, tmp_path) -> None:
    """``cells/CONDITION__METHOD__seed-S/`` (``compare --robustness --seeds``), as index.json lists
    them, are read one row per seed."""
    rob = tmp_path / "rob"
    shutil.copytree(made["robustness"], rob)
    cells: list[IndexedCell] = []
    for cell in read_index(rob).cells:
        if (cell.condition, cell.label) != ("original", "sad"):
            cells.append(cell)
            continue
        for seed in (0, 1):
            name = cell_name(cell.label, cell.condition, seed)
            shutil.copytree(rob / "cells" / cell.folder, rob / "cells" / name)
            config = json.loads((rob / "cells" / name / "config.json").read_text())
            (rob / "cells" / name / "config.json").write_text(json.dumps(config | {"seed": seed}))
            cells.append(replace(cell, folder=name, seed=seed))
        shutil.rmtree(rob / "cells" / cell.folder)
    write_index(rob, "robustness", cells)
    rows = json.loads(report(capsys, str(rob), "--format", "json"))
    assert len(rows) == n_runs(made, "robustness") + 1
    mine = [r for r in rows if r["method"] == "sad" and r["condition"] == "original"]
    assert [r["seed"] for r in mine] == [0, 1] and all(r["pair"] == mine[0]["dataset"] for r in rows)
    assert [Path(r["run"]).name for r in mine] == ["original__sad__seed-0", "original__sad__seed-1"]
