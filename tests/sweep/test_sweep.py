"""Sweeps in one process: the spec and its cells, keys, the store, resume, failures, spread, bootstrap."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import REPO, method_args, one_line_error, run_cli, sweep_spec, write_spec

from vprbench.core.errors import UserError
from vprbench.sweep import SweepOptions, load_spec, parse_seeds, run_sweep
from vprbench.sweep.engine import estimate_bytes
from vprbench.sweep.store import Store

FAST = sweep_spec(epochs=5)


# ---- the spec -----------------------------------------------------------------------------------


def test_seeds_parse() -> None:
    assert parse_seeds("0-4") == [0, 1, 2, 3, 4]
    assert parse_seeds("0,2, 5-6") == [0, 2, 5, 6]
    assert parse_seeds([3, 1, 3]) == [3, 1]
    assert parse_seeds(7) == [7]
    for bad in ("4-0", "a", [], [-1], True, "1.5"):
        with pytest.raises(UserError):
            parse_seeds(bad)


def test_grid_variants_labels_and_unseeded_cells(tmp_path: Path) -> None:
    spec = load_spec(
        write_spec(
            tmp_path,
            """
        [sweep]
        seeds = [0, 1, 2]
        [[method]]
        name = "sad"
        grid = { width = [32, 48] }
        [[method]]
        name = "flynet"
        variants = [{ epochs = 5 }, { epochs = 7, lr = 0.01 }]
        [[pair]]
        dataset = "synthetic"
        options = { n = 50 }
        grid = { speed = [1.0, 2.0] }
    """,
        )
    )
    labels = [m.label for m in spec.methods]
    assert labels == ["sad[width=32]", "sad[width=48]", "flynet[epochs=5]", "flynet[epochs=7,lr=0.01]"]
    assert [p.name for p in spec.pairs] == [
        "synthetic:reference->query[n=50,speed=1]",
        "synthetic:reference->query[n=50,speed=2]",
    ]
    cells = spec.cells()
    # sad is unseeded: once per pair; flynet: once per pair and seed
    assert len(cells) == 2 * 2 * 1 + 2 * 2 * 3
    assert all(c.seed is None for c in cells if c.method.name == "sad")
    assert len({c.key for c in cells}) == len(cells)
    assert all(c.folder_name.endswith("-" + c.key) for c in cells)


def test_keys_are_stable_and_follow_the_resolved_config(tmp_path: Path) -> None:
    a = load_spec(write_spec(tmp_path, FAST, "a.toml")).cells()
    b = load_spec(write_spec(tmp_path, FAST, "b.toml")).cells()
    assert [c.key for c in a] == [c.key for c in b]
    # giving a default explicitly is the same configuration, so the same key
    explicit_text = FAST.replace("epochs = 5 }", "epochs = 5, lr = 0.001 }")
    explicit = load_spec(write_spec(tmp_path, explicit_text, "c.toml"))
    assert {c.key for c in explicit.cells()} == {c.key for c in a}
    changed = load_spec(write_spec(tmp_path, FAST.replace("epochs = 5", "epochs = 6"), "d.toml")).cells()
    assert {c.key for c in changed if c.method.name == "sad"} == {c.key for c in a if c.method.name == "sad"}
    assert not {c.key for c in changed if c.method.name == "flynet"} & {c.key for c in a}


@pytest.mark.parametrize(
    "text, needle",
    [
        ("[[method]]\nname = 'nope'\n[[pair]]\ndataset = 'synthetic'\n", "registered method"),
        (
            "[[method]]\nname = 'sad'\noptions = { nope = 1 }\n[[pair]]\ndataset = 'synthetic'\n",
            "no option 'nope'",
        ),
        ("[[method]]\nname = 'sad'\n[[pair]]\ndataset = 'synthetic'\nspeed = 2\n", "unknown key 'speed'"),
        ("[[method]]\nname = 'sad'\n", "names no pair"),
        ("[sweep]\nseeds = '3-1'\n[[method]]\nname = 'sad'\n[[pair]]\n", "backwards"),
        ("[[method]\nname = 'sad'\n", "not valid TOML"),
    ],
)
def test_spec_mistakes_are_one_line(tmp_path: Path, capsys, text: str, needle: str) -> None:
    code, _, err = run_cli(capsys, "sweep", str(write_spec(tmp_path, text)), "--output", str(tmp_path / "o"))
    one_line_error(code, err, needle)
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_memory_refusal_before_anything_is_built(tmp_path: Path, capsys, monkeypatch) -> None:
    from vprbench.sweep import engine

    monkeypatch.setattr(engine, "mem_available", lambda: 2 * 2**30)  # a 2 GiB machine
    spec = write_spec(
        tmp_path,
        """
        [[method]]
        name = "sad"
        [[pair]]
        dataset = "synthetic"
        options = { n = 1000000 }
    """,
    )
    monkeypatch.setattr(engine, "resolve_sizes", lambda spec: pytest.fail("resolved a pair too big to fit"))
    code, _, err = run_cli(capsys, "sweep", str(spec), "--output", str(tmp_path / "o"))
    one_line_error(code, err, "needs about", "GiB of memory", "2.0 GiB", "S streamed")
    assert not (tmp_path / "o").exists()
    assert estimate_bytes(100, 100, 2048) < 2**30
    # cells that fit one at a time but not two at once (--workers 2)
    cells = load_spec(write_spec(tmp_path, FAST, "fast.toml")).cells()
    sizes = {cells[0].pair.name: (30, 30)}
    one = max(estimate_bytes(30, 30, 64 * 32), estimate_bytes(30, 30, 128 * 64 * 3))
    engine.check_memory(cells, sizes, 1, int(1.2 * one), "this machine")
    with pytest.raises(UserError, match="fewer --workers"):
        engine.check_memory(cells, sizes, 2, int(1.2 * one), "this machine")


def test_results_spec_plans_every_method_pair_and_seed() -> None:
    spec = load_spec(REPO / "benchmarks" / "sweep_results.toml")
    assert [m.name for m in spec.methods] == [
        "sad",
        "seqslam",
        "flynet",
        "flynet+seqslam",
        "flynet+rnn",
        "flynet+cann",
        "mpf",
        "prior",
    ]
    assert len(spec.pairs) == 5 and spec.seeds == [0, 1, 2, 3, 4]
    seeded = sum(m.seeded for m in spec.methods)
    assert len(spec.cells()) == 5 * (5 * seeded + (len(spec.methods) - seeded))
    load_spec(REPO / "benchmarks" / "sweep_example.toml").cells()


# ---- running, resuming, failing -----------------------------------------------------------------


def snapshot(folder: Path) -> dict[str, int]:
    return {str(p.relative_to(folder)): p.stat().st_mtime_ns for p in folder.rglob("*") if p.is_file()}


@pytest.mark.slow
def test_sweep_writes_run_folders_tables_and_reports_then_resumes(tmp_path: Path, capsys) -> None:
    spec = write_spec(tmp_path, FAST)
    out = tmp_path / "sweep"
    code, stdout, err = run_cli(capsys, "sweep", str(spec), "--output", str(out))
    assert code == 0, err
    cells = load_spec(spec).cells()
    assert len(cells) == 1 + 2  # sad unseeded, flynet x 2 seeds
    for cell in cells:
        folder = out / "cells" / cell.folder_name
        for name in ("config.json", "metrics.json", "matches.csv", "pr_curve.csv", ".vprbench-result"):
            assert (folder / name).is_file(), name
        assert json.loads((folder / ".vprbench-result").read_text())["cell"]["status"] == "ok"
        assert json.loads((folder / "config.json").read_text())["parallel"]["workers"] == 1
    results = pd.read_parquet(out / "results.parquet")
    assert set(results.columns) >= {
        "method_label",
        "options",
        "dataset",
        "pair",
        "seed",
        "metric",
        "value",
        "vprbench_version",
        "schema_version",
    }
    assert results.groupby(["key", "metric"]).size().max() == 1
    assert results["key"].nunique() == 3
    assert pd.read_csv(out / "results.csv").shape[0] == results.shape[0]
    summary = pd.read_csv(out / "summary.csv")
    row = summary[(summary.method_label == "flynet[epochs=5]") & (summary.metric == "auc_pr")].iloc[0]
    values = results[(results.method == "flynet") & (results.metric == "auc_pr")]["value"]
    assert row["n"] == 2 and row["mean"] == pytest.approx(values.mean())
    assert row["sd"] == pytest.approx(values.std())
    assert row["min"] == values.min() and row["max"] == values.max()
    report = (out / "report.md").read_text()
    assert "## auc_pr" in report and " ± " in report
    assert json.loads((out / "report.json").read_text())["report"] == "sweep"
    assert "AUC-PR" in stdout

    before = snapshot(out / "cells")
    code, stdout, err = run_cli(capsys, "sweep", str(spec), "--output", str(out))
    assert code == 0 and "3 complete, 0 to run" in err
    assert snapshot(out / "cells") == before

    # a report over the sweep folder: methods x pairs with mean ± sd, as markdown, CSV or JSON
    code, stdout, err = run_cli(capsys, "report", str(out))
    assert code == 0 and "flynet[epochs=5]" in stdout and " ± " in stdout, err
    code, stdout, _ = run_cli(capsys, "report", str(out), "--format", "csv")
    assert code == 0 and stdout.startswith("method_label,pair,metric,n,mean,sd,min,max")
    code, stdout, _ = run_cli(capsys, "report", str(out), "--format", "json")
    assert code == 0 and json.loads(stdout)[0]["method_label"] == "sad"


@pytest.mark.subprocess
def test_compare_with_seeds_runs_through_the_sweep_engine_and_resumes(tmp_path: Path, capsys) -> None:
    out = tmp_path / "cmp"
    args = [
        "compare",
        *method_args("sad", "flynet"),
        "--dataset",
        "synthetic",
        "--set",
        "n=30",
        "--set",
        "epochs=5",
        "--seeds",
        "0-1",
        "--warmup",
        "0",
        "--output",
        str(out),
    ]
    code, stdout, err = run_cli(capsys, *args)
    assert code == 0, err
    summary = pd.read_csv(out / "summary.csv")
    n = summary[summary.metric == "auc_pr"].set_index("method_label")["n"].to_dict()
    assert n == {"sad": 1, "flynet[epochs=5]": 2}
    # the same cells as a spec that says the same
    spec = load_spec(write_spec(tmp_path, FAST))
    assert {c.key for c in spec.cells()} == {
        json.loads(p.read_text())["cell"]["key"] for p in (out / "cells").glob("*/.vprbench-result")
    }
    before = snapshot(out / "cells")
    code, _, err = run_cli(capsys, *args)
    assert code == 0 and "3 complete, 0 to run" in err and snapshot(out / "cells") == before
    code, _, err = run_cli(capsys, *args, "--force")  # --force recomputes every cell
    assert code == 0 and "0 complete, 3 to run" in err
    code, _, err = run_cli(capsys, *args, "--robustness", "--bootstrap", "10")
    one_line_error(code, err, "--robustness does not combine with --bootstrap")


@pytest.mark.slow
def test_spec_changes_add_and_drop_cells_without_recomputing(tmp_path: Path, capsys) -> None:
    out = tmp_path / "sweep"
    first = write_spec(tmp_path, FAST, "first.toml")
    assert run_cli(capsys, "sweep", str(first), "--output", str(out))[0] == 0
    before = snapshot(out / "cells")
    second = write_spec(tmp_path, FAST.replace('seeds = "0-1"', 'seeds = "1-2"'), "second.toml")
    code, _, err = run_cli(capsys, "sweep", str(second), "--output", str(out))
    assert code == 0 and "2 complete, 1 to run" in err
    after = snapshot(out / "cells")
    assert {k: v for k, v in after.items() if k in before} == before  # nothing rewritten
    results = pd.read_parquet(out / "results.parquet")
    assert sorted(results[results.method == "flynet"]["seed"].dropna().unique()) == [1, 2]  # seed 0 dropped


@pytest.mark.slow
def test_a_raising_cell_is_recorded_and_retried(tmp_path: Path, capsys) -> None:
    sim = tmp_path / "sim.npy"
    spec = write_spec(
        tmp_path,
        f"""
        [[method]]
        name = "sad"
        [[method]]
        name = "external-similarity"
        options = {{ similarity = "{sim}" }}
        [[pair]]
        dataset = "synthetic"
        options = {{ n = 20 }}
    """,
    )
    out = tmp_path / "sweep"
    code, _, err = run_cli(capsys, "sweep", str(spec), "--output", str(out))
    one_line_error(code, err, "1 cell(s) failed", "--retry-failed")
    failed = pd.read_csv(out / "failed.csv")
    assert list(failed.method_label) == [f"external-similarity[similarity={sim}]"]
    assert "sim.npy" in failed.error[0]
    assert "## failed cells" in (out / "report.md").read_text()
    assert pd.read_parquet(out / "results.parquet")["method"].unique().tolist() == ["sad"]

    rng = np.random.default_rng(0)
    np.save(sim, rng.random((20, 20)).astype(np.float32))
    code, _, err = run_cli(capsys, "sweep", str(spec), "--output", str(out))
    assert code != 0 and "1 failed, kept" in err  # not rerun without --retry-failed
    code, _, err = run_cli(capsys, "sweep", str(spec), "--output", str(out), "--retry-failed")
    assert code == 0, err
    assert pd.read_csv(out / "failed.csv").empty
    assert set(pd.read_parquet(out / "results.parquet")["method"]) == {"sad", "external-similarity"}


def test_stale_temporary_folders_are_removed_and_a_second_sweep_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    (out / "cells" / ".abc.tmp-123").mkdir(parents=True)
    (out / "cells" / ".abc.tmp-123" / "metrics.json").write_text("{}")
    store = Store(out)
    assert store.open() == [".abc.tmp-123"]
    try:
        with pytest.raises(UserError, match="another sweep"):
            Store(out).open()
    finally:
        store.close()
    assert not any(p.name.startswith(".") and "tmp" in p.name for p in (out / "cells").iterdir())


def test_output_that_is_not_a_sweep_folder_is_refused(tmp_path: Path, capsys) -> None:
    out = tmp_path / "other"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    code, _, err = run_cli(capsys, "sweep", str(write_spec(tmp_path, FAST)), "--output", str(out))
    one_line_error(code, err, "not a sweep folder")


@pytest.mark.slow
def test_bootstrap_intervals_bracket_the_estimate_and_repeat(tmp_path: Path) -> None:
    spec = load_spec(write_spec(tmp_path, FAST))
    out = tmp_path / "sweep"
    a = run_sweep(spec, out, SweepOptions(bootstrap=200, progress=False))
    rows = a.results[a.results.metric.str.endswith("_boot_low") | a.results.metric.str.endswith("_boot_high")]
    assert len(rows) == 3 * 2 * 2  # cells x (auc_pr, recall@1) x (low, high)
    for metric in ("auc_pr", "recall_at_1"):
        s = a.summary[(a.summary.metric == metric)]
        assert (s.boot_low <= s["mean"] + 1e-12).all() and (s["mean"] <= s.boot_high + 1e-12).all()
    b = run_sweep(spec, out, SweepOptions(bootstrap=200, progress=False))
    pd.testing.assert_frame_equal(a.summary, b.summary)
    assert "95% CI" in (out / "report.md").read_text()
