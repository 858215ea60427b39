"""Tables and figures read at a glance: one number formatter, tables fitted to 80 columns with the
best values marked, a rich report on a terminal, figure axes fitted to the data, bars in the legend's
order, one statistic per figure, and no plotting import until a figure is drawn."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import REPO
from rich.console import Console

from vprbench.core.fitted_table import abbreviate
from vprbench.core.formatting import fmt_metric, fmt_spread
from vprbench.plots import AucBar, PRLine, SizePoint
from vprbench.plots.bars import draw_auc_bars
from vprbench.plots.pr import draw_pr, legend_labels
from vprbench.plots.size import draw_auc_vs_size
from vprbench.results.evaluate import pr_curve


def render(table, width: int = 80) -> list[str]:
    console = Console(width=width, record=True, file=open("/dev/null", "w"))  # noqa: SIM115
    console.print(table)
    return console.export_text().splitlines()


# ---- the formatter ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("value", "text"),
    [
        (0.82949, "0.829"),
        (0.05, "0.0500"),
        (1.0, "1.00"),
        (12.345, "12.3"),
        (0.000613, "6.13e-04"),
        (123456.0, "1.23e+05"),
        (-0.0, "0"),
        (0.0, "0"),
        (float("-inf"), "unmatched"),
        (float("nan"), "–"),
        (None, "–"),
        (pd.NA, "–"),
        (7, "7"),
        (np.int64(20), "20"),
        (np.float32(0.5), "0.500"),
        ("sad", "sad"),
    ],
)
def test_one_formatter_for_every_number(value, text) -> None:
    assert fmt_metric(value) == text


def test_no_minus_zero_and_signed_values() -> None:
    assert fmt_metric(-0.0, signed=True) == "0"
    assert fmt_metric(0.25, signed=True) == "+0.250"
    assert (
        fmt_spread(-0.00001, 0.2, -0.0001, 0.3, signed=True) == "-1.00e-05 ± 2.00e-01 [-1.00e-04, +3.00e-01]"
    )
    assert "-0.000" not in fmt_spread(0.5, 0.1, -0.0001, 0.6, signed=True)


def test_mean_and_sd_in_one_notation() -> None:
    assert fmt_spread(0.002, 0.000613) == "0.00200 ± 0.00061"  # not 0.002 ± 6.13e-04
    assert fmt_spread(0.829, 0.0123, 0.8, 0.85) == "0.829 ± 0.012 [0.800, 0.850]"
    assert fmt_spread(0.000213, 0.0000613) == "2.13e-04 ± 6.13e-05"
    assert fmt_spread(0.5, float("nan")) == "0.500"


def test_sweep_cells_use_the_formatter() -> None:
    from vprbench.sweep.report import spread

    row = {"n": 3, "mean": 0.002, "sd": 0.000613, "min": 0.0014, "max": 0.0027}
    assert spread(row) == "0.00200 ± 0.00061 [0.00140, 0.00270]"
    assert spread(row, brief=True) == "0.00200 ± 0.00061"


# ---- tables fitted to the terminal -----------------------------------------------------------------


def run_rows() -> list[dict]:
    rng = np.random.default_rng(0)
    rows = []
    for i, name in enumerate(["flynet+seqslam[ds=10,vmax=1.2]", "sad", "seqslam", "mpf"]):
        rows.append(
            {
                "method": name,
                **{
                    k: float(rng.uniform(0.001, 0.9))
                    for k in ("auc_pr", "average_precision", "recall_at_1", "recall_at_5", "recall_at_10")
                },
                "recall_at_100_precision": 0.0,
                "max_f1": 0.3 + i / 10,
                "n_unmatched": [20, 0, 10, 4][i],
                "extract_s": 3.2,
                "match_s": 0.01,
                "per_query_s": 0.0001 * (i + 1),
            }
        )
    return rows


def test_run_table_fits_80_columns_and_says_what_it_left_out() -> None:
    from vprbench.core.terminal import metrics_table

    rows = run_rows()
    lines = render(metrics_table(rows, "gardens-point:day_right->night_right  (frame tolerance 2)", 80))
    assert max(map(len, lines)) <= 80
    text = "\n".join(lines)
    assert "left out to fit 80 columns: match s, extract s" in text
    assert "unmatched" in text and "AUC-PR" in text and "R@1" in text
    header = [h.strip() for h in next(line for line in lines if "┃ method" in line).split("┃")[1:-1]]
    order = ["method", "AUC-PR", "AP", "R@1", "R@5", "R@10", "R@100%P", "maxF1", "unmatched", "s/query"]
    assert header == [h for h in order if h in header]  # the fixed order, whatever is left out
    body = [line for line in lines if line.startswith("│")]
    unmatched = {line.split("│")[1].strip(): line.split("│")[-3].strip() for line in body}
    assert unmatched["sad"] == "0" and unmatched["seqslam"] == "10"
    best = max(rows, key=lambda r: r["auc_pr"])
    assert f"{fmt_metric(best['auc_pr'])}*" in text and "* best in its column" in text
    wide = "\n".join(render(metrics_table(rows, "x", 200), 200))
    assert "left out" not in wide and "match s" in wide and "flynet+seqslam[ds=10,vmax=1.2]" in wide


def test_long_labels_are_abbreviated_in_the_middle() -> None:
    assert abbreviate("gardens-point:day_right->night_right", 20) == "gardens-po…ght_right"
    assert len(abbreviate("x" * 50, 12)) == 12 and abbreviate("short", 12) == "short"


def summary_frame() -> pd.DataFrame:
    from vprbench.results.evaluate import METRIC_KEYS

    rows = []
    for m, method in enumerate(["flynet", "flynet+cann", "sad"]):
        for p, pair in enumerate(["gardens-point:day_right->night_right", "nordland-100:summer->winter"]):
            for metric in (*METRIC_KEYS, "n_unmatched", "per_query_s"):
                mean = 0.1 * (m + 1) + 0.05 * p if metric != "n_unmatched" else 3.0
                rows.append(
                    {
                        "method_label": method,
                        "pair": pair,
                        "metric": metric,
                        "n": 3 if method != "sad" else 1,
                        "mean": mean,
                        "sd": 0.000613 if method != "sad" else math.nan,
                        "min": mean - 0.001,
                        "max": mean + 0.001,
                        "boot_low": math.nan,
                        "boot_high": math.nan,
                        "timing_parallel": False,
                    }
                )
    return pd.DataFrame(rows)


def test_sweep_table_fits_80_columns_marks_the_best_per_pair_and_keeps_one_notation() -> None:
    from vprbench.sweep.report import terminal_table

    lines = render(terminal_table(summary_frame(), "sweep x", 80))
    text = "\n".join(lines)
    assert max(map(len, lines)) <= 80
    assert "left out to fit 80 columns" in text and "e-04" not in text  # 0.300 ± 0.001, not ± 6.13e-04
    assert "0.100 ± 0.001" in text
    body = [line for line in lines if line.startswith("│")]
    assert len(body) == 6 and sum("*" in line for line in body) >= 2  # a best per pair
    assert not any(line.count("…") > 1 for line in body)
    wide = "\n".join(render(terminal_table(summary_frame(), "sweep x", 250), 250))
    heads = ["AUC-PR", "AP", "R@1", "R@5", "R@10", "R@100%P", "maxF1", "unmatched", "s/query"]
    assert all(h in wide for h in heads) and "left out" not in wide


# ---- report on a terminal --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def compare_folder(tmp_path_factory) -> Path:
    from click.testing import CliRunner

    from vprbench.cli.main import cli

    out = tmp_path_factory.mktemp("glance") / "cmp"
    args = ["compare", "--dataset", "synthetic", "--set", "n=40", "--method", "sad", "--method", "seqslam"]
    result = CliRunner().invoke(cli, [*args, "--warmup", "0", "--output", str(out)])
    assert result.exit_code == 0, result.output
    return out


@pytest.mark.slow
def test_report_prints_a_rich_table_on_a_terminal_and_markdown_when_piped(
    compare_folder, monkeypatch
) -> None:
    from click.testing import CliRunner

    from vprbench.cli import report as cli_report
    from vprbench.cli.main import cli

    monkeypatch.setenv("COLUMNS", "80")
    piped = CliRunner().invoke(cli, ["report", str(compare_folder)])
    assert piped.exit_code == 0 and piped.output.startswith("| dataset | method |")
    monkeypatch.setattr(cli_report, "stdout_is_terminal", lambda: True)
    shown = CliRunner().invoke(cli, ["report", str(compare_folder)])
    assert shown.exit_code == 0, shown.output
    assert "| dataset |" not in shown.output and "┃ method" in shown.output and "unmatched" in shown.output
    assert max(len(line) for line in shown.output.splitlines()) <= 80
    forced = CliRunner().invoke(cli, ["report", str(compare_folder), "--format", "markdown"])
    assert forced.output.startswith("| dataset | method |")


# ---- figures ---------------------------------------------------------------------------------------


def night_curve(hits: list[int], n: int = 40) -> object:
    """A curve that ends at recall len(hits)/n: the few queries a hard pair lets a method match."""
    correct = np.zeros(n, bool)
    correct[: len(hits)] = hits
    conf = np.where(np.arange(n) < len(hits), np.linspace(1, 0.5, n), -np.inf)
    return pr_curve(correct, conf, n)


def night_lines() -> list[PRLine]:
    a, b = night_curve([1, 1, 0, 1, 0, 1, 0, 0]), night_curve([1, 0, 0, 1, 0, 0])
    return [
        PRLine("seqslam", a, 0.12),
        PRLine("sad", b, 0.05),
        PRLine("mpf", night_curve([1, 1, 1, 0]), 0.07),
    ]


def test_pr_axes_fitted_to_the_data_and_the_full_frame_by_option() -> None:
    fig = draw_pr(night_lines(), "night")
    main = next(ax for ax in fig.axes if ax.get_legend() is not None)
    lo, hi = main.get_xlim()
    assert hi < 0.3 and lo < 0 < hi  # recall ends at 0.2: the curves fill the panel, not a fifth of it
    assert all(ax.get_xlim() == (lo, hi) for ax in fig.axes)  # the small panels share the range
    assert "--full-axes" in fig.texts[-1].get_text()
    full = draw_pr(night_lines(), "night", full_axes=True)
    assert all(ax.get_xlim()[1] > 1.0 and ax.get_ylim()[1] > 1.0 for ax in full.axes)


def test_bars_in_the_legends_order_with_a_fitted_axis() -> None:
    lines = night_lines()
    legend = [t.split("  ")[0] for t in legend_labels(draw_pr(lines))]
    fig = draw_auc_bars([AucBar(ln.label, ln.auc) for ln in lines])
    ax = fig.axes[0]
    ticks = sorted(ax.get_yticklabels(), key=lambda t: -t.get_position()[1])  # top to bottom
    assert [t.get_text() for t in ticks] == legend == ["seqslam", "mpf", "sad"]
    assert ax.get_xlim()[1] < 0.3  # fitted: the bars are not squeezed into a fifth
    assert draw_auc_bars([AucBar("a", 0.1)], full_axes=True).axes[0].get_xlim()[1] == pytest.approx(1.25)


def test_size_axis_fitted_to_the_aucs() -> None:
    points = [SizePoint("flynet", 0.05, 6400, 2), SizePoint("sad", 0.12, 0, 0)]
    lo, hi = draw_auc_vs_size(points).axes[0].get_ylim()
    assert hi < 0.3 and lo < 0.05
    assert draw_auc_vs_size(points, full_axes=True).axes[0].get_ylim()[1] > 1.0


def test_a_sweeps_pr_legend_bars_and_tables_give_the_same_statistic() -> None:
    from vprbench.plots.sweep import SEEDS_NOTE, CellResult, pair_series

    curve = night_curve([1, 0, 1])
    cells = [CellResult(s, auc, curve, 6400, 2) for s, auc in [(0, 0.3), (1, 0.1), (2, 0.8)]]
    lines, bars, points = pair_series({"flynet": cells, "sad": [CellResult(None, 0.2, curve, 0, 0)]})
    mean = float(np.mean([0.3, 0.1, 0.8]))
    assert lines[0].auc == pytest.approx(mean) == bars[0].mean == points[0].auc  # not the median seed's 0.3
    assert legend_labels(draw_pr(lines))[0].startswith(f"flynet  AUC {fmt_metric(mean)}")
    assert "mean" in SEEDS_NOTE and "median" in SEEDS_NOTE


def test_robustness_colour_scale_fitted_and_stated() -> None:
    from vprbench.run.robustness import heat_map

    table = pd.DataFrame(
        [
            {"method": m, "name": m, "condition": c, "metric": "auc_pr", "value": v, "seed": None}
            for m, c, v in [
                ("sad", "original", 0.21),
                ("sad", "speed 2", 0.12),
                ("seqslam", "original", 0.33),
            ]
        ]
    )
    fig = heat_map(table, "night")
    image = fig.axes[0].images[0]
    assert image.get_clim() == (0.1, 0.4)
    assert "0.1–0.4" in fig.axes[0].get_title()
    assert heat_map(table, "night", full_axes=True).axes[0].images[0].get_clim() == (0.0, 1.0)


def test_score_caption_explains_filled_edge_columns() -> None:
    from vprbench.reports.inspect_plots import filled_edges

    image = np.random.default_rng(0).uniform(-20, -10, (30, 40))
    image[:, :5] = image[:, 35:] = image.min() - 1
    image[:3] = -np.inf  # unmatched rows
    assert filled_edges(image) == (5, 5)
    assert filled_edges(np.random.default_rng(1).uniform(size=(5, 5))) == (0, 0)


@pytest.mark.slow
def test_unmatched_confidence_reads_as_unmatched_not_a_huge_number(compare_folder) -> None:
    from vprbench.reports.inspect_plots import _fmt
    from vprbench.results.inspection import load_run

    run = load_run(compare_folder / "cells" / "seqslam")
    unmatched = run.best < 0
    assert unmatched.any() and np.isneginf(run.confidence[unmatched]).all()
    assert _fmt(run.confidence[unmatched][0]) == "unmatched"
    md = (compare_folder / "cells" / "seqslam" / "inspect.md").read_text()
    assert "e+308" not in md and "reference columns are filled" in md


# ---- no plotting import before a figure is drawn ---------------------------------------------------


@pytest.mark.subprocess
def test_importing_vprbench_the_cli_and_methods_imports_no_matplotlib() -> None:
    code = (
        "import sys\n"
        "import vprbench, vprbench.cli.main, vprbench.core.registry as r\n"
        "for name in r.list_methods(): r.method_class(name)\n"
        "assert 'matplotlib' not in sys.modules, sorted(m for m in sys.modules if 'matplotlib' in m)[:5]\n"
        "from vprbench.plots.pr import draw_pr\n"
        "from vprbench.results.evaluate import pr_curve\n"
        "import numpy as np\n"
        "draw_pr({'a': pr_curve(np.ones(4, bool), np.arange(4.0), 4)})\n"
        "assert 'matplotlib' in sys.modules and 'matplotlib.pyplot' not in sys.modules\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]


def test_no_pyplot_anywhere_in_vprbench() -> None:
    root = REPO / "vprbench"
    users = [p.name for p in root.rglob("*.py") if "import matplotlib.pyplot" in p.read_text()]
    assert users == []


@pytest.mark.slow
def test_full_axes_reaches_the_figures_of_compare_and_sweep(compare_folder, tmp_path: Path) -> None:
    from click.testing import CliRunner
    from helpers import sweep_spec, write_spec

    from vprbench.cli.main import cli
    from vprbench.plots.captions import FITTED

    assert FITTED.strip() in (compare_folder / "report.md").read_text()  # fitted by default
    out = tmp_path / "full"
    args = ["compare", "--dataset", "synthetic", "--set", "n=40", "--method", "sad", "--full-axes"]
    result = CliRunner().invoke(cli, [*args, "--warmup", "0", "--output", str(out)])
    assert result.exit_code == 0, result.output
    assert FITTED.strip() not in (out / "report.md").read_text()
    spec = write_spec(tmp_path, sweep_spec(seeds=None, epochs=None))
    for flag, fitted in (("--full-axes", False), (None, True)):
        folder = tmp_path / f"sweep-{fitted}"
        args = ["sweep", str(spec), "--output", str(folder), *([flag] if flag else [])]
        result = CliRunner().invoke(cli, args)
        assert result.exit_code == 0, result.output
        assert (FITTED.strip() in (folder / "report.md").read_text()) is fitted


def test_sweep_report_marks_the_best_mean_per_pair_and_counts_unmatched_queries() -> None:
    from vprbench.sweep.report import markdown_report

    text = markdown_report(summary_frame(), [], "x", [])
    auc = text.split("## auc_pr")[1].split("##")[0]
    assert "| `sad` | **0.300** | **0.350** |" in auc and auc.count("**") == 4
    timing = text.split("## seconds per query")[1].split("##")[0]
    assert "| `flynet` | **0.100 ± 0.001 [0.099, 0.101]** |" in timing  # lower is better
    unmatched = text.split("## unmatched queries")[1]
    assert "| `sad` | 3 | 3 |" in unmatched and "**" not in unmatched


def test_robustness_cells_never_show_minus_zero() -> None:
    from types import SimpleNamespace

    from vprbench.run.robustness import cell

    one = SimpleNamespace(mean=-0.0001, n=1, sd=math.nan, min=-0.0001, max=-0.0001)
    assert cell(one, signed=True) == "0.000" and cell(one) == "0.000"
    seeds = SimpleNamespace(mean=-0.0002, n=3, sd=0.002, min=-0.0031, max=-0.0004)
    assert cell(seeds, signed=True) == "0.000 ± 0.002 [-0.003, 0.000]"


def test_counts_read_as_floats_show_as_whole_numbers() -> None:
    from vprbench.core.fitted_table import cell_text

    assert cell_text({"n_unmatched": 10.0}, "n_unmatched") == "10"
    assert cell_text({"n_unmatched": float("nan")}, "n_unmatched") == "–"
    assert cell_text({"auc_pr": 10.0}, "auc_pr") == "10.0"


def test_robustness_table_fits_80_columns_and_names_the_conditions_left_out() -> None:
    from vprbench.cli.robustness import terminal_table

    conditions = ["original", "speed 0.5", "speed 1.5", "speed 2", "offset 10", "pauses", "reverse"]
    grid = pd.DataFrame(
        [
            ["0.829", "0.412 ± 0.0100", "0.700", "0.650", "0.801", "0.790", "0.120"],
            ["0.579", "0.300 ± 0.0200", "0.710", "0.500", "0.560", "0.570", "0.579"],
            ["0.903", "–", "0.100", "0.0500", "0.880", "0.870", "0.0300"],
        ],
        index=["seqslam", "sad", "flynet+seqslam[ds=10,vmax=1.2]"],
        columns=conditions,
    )
    lines = render(terminal_table(grid, "auc_pr under query resampling: nordland-100:summer->winter", 80))
    assert max(map(len, lines)) <= 80
    text = "\n".join(lines)
    header = [h.strip() for h in next(line for line in lines if "┃ method" in line).split("┃")[1:-1]]
    shown = header[1:]
    assert shown == conditions[: len(shown)] and len(shown) < len(conditions)  # rightmost left out first
    assert "left out to fit 80 columns: " + conditions[-1] in text.replace("\n", " ")
    assert "0.903*" in text and "0.710*" in text  # best of its column, per condition
    wide = "\n".join(render(terminal_table(grid, "t", 200), 200))
    assert "left out" not in wide and "reverse" in wide and "0.579*" in wide
