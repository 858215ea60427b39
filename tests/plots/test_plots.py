"""The figures: PR curves with AUC legends, AUC bars, AUC against model size; compare and sweep write them."""

from __future__ import annotations

import re
import struct
from pathlib import Path

import numpy as np
import pytest
from helpers import run_cli

from vprbench.plots import (
    AucBar,
    PRLine,
    SizePoint,
    plot_auc_bars,
    plot_auc_vs_size,
    plot_pr_curves,
    read_pr_csv,
)
from vprbench.plots.bars import draw_auc_bars
from vprbench.plots.pr import draw_pr, legend_labels
from vprbench.plots.size import draw_auc_vs_size
from vprbench.plots.style import DPI, auc_label, looks
from vprbench.plots.sweep import file_stems, median_index
from vprbench.results.evaluate import PRCurve, auc_pr, pr_curve


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) of a PNG file, after checking its signature and that IHDR comes first."""
    data = Path(path).read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    length, kind = struct.unpack(">I4s", data[8:16])
    assert kind == b"IHDR" and length == 13
    return struct.unpack(">II", data[16:24])


def fig_px(fig) -> tuple[int, int]:
    w, h = fig.get_size_inches() * DPI
    return round(w), round(h)


def curve(correct: list[int], conf: list[float] | None = None) -> PRCurve:
    conf = list(range(len(correct), 0, -1)) if conf is None else conf
    return pr_curve(np.array(correct, bool), np.array(conf, float), len(correct))


PERFECT = curve([1] * 10)  # runs along P = 1 up to R = 1
HALF = curve([1, 1, 1, 0, 1, 0, 0, 1, 0, 0])


def main_axes(fig):
    return next(ax for ax in fig.axes if ax.get_legend() is not None)


# ---- PR curves --------------------------------------------------------------------------------------


def test_auc_label_has_three_decimals() -> None:
    assert auc_label("seqslam", 0.82949) == "seqslam  AUC 0.829"
    assert auc_label("flynet", 0.5, "seed 2, median of 3") == "flynet  AUC 0.500  (seed 2, median of 3)"
    assert auc_label("x", float("nan")) == "x  AUC –"


def test_single_curve_png_has_its_auc_in_the_legend(tmp_path: Path) -> None:
    path = tmp_path / "pr.png"
    labels = plot_pr_curves({"sad": HALF}, path, title="a → b")
    assert labels == [f"sad  AUC {auc_pr(HALF):.3f}"]
    assert png_size(path) == (560, 440)  # 5.6 x 4.4 in at 100 dpi


def test_many_curves_legend_sorted_by_auc_and_png_size(tmp_path: Path) -> None:
    lines = [
        PRLine("flynet", HALF, 0.4321),
        PRLine("seqslam", PERFECT, 0.98765),
        PRLine("prior", curve([0, 0, 1, 0, 0, 0, 0, 0, 0, 0]), 0.0001),
    ]
    fig = draw_pr(lines, "x")
    rendered = legend_labels(fig)
    assert rendered == ["seqslam  AUC 0.988", "flynet  AUC 0.432", "prior  AUC 1.00e-04"]
    assert len(fig.axes) == 1 + 3  # the shared panel and one small panel per method
    titles = [ax.get_title() for ax in fig.axes[1:]]
    assert titles == ["flynet  AUC 0.432", "seqslam  AUC 0.988", "prior  AUC 1.00e-04"]
    expected = fig_px(fig)
    path = tmp_path / "pr.png"
    assert plot_pr_curves(lines, path, "x") == rendered
    assert png_size(path) == expected == (1000, round(100 * (4.6 + 2.0 + 0.5)))
    # a dict of curves gets each auc_pr computed from its curve
    assert legend_labels(draw_pr({"a": HALF, "b": PERFECT})) == ["b  AUC 1.00", f"a  AUC {auc_pr(HALF):.3f}"]


def _colour_pixels(fig, ax, colour: str) -> int:
    """How many pixels of ``ax`` show ``colour`` (within a small tolerance)."""
    from matplotlib.colors import to_rgb

    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].astype(int)
    box = ax.get_window_extent()
    h = img.shape[0]
    crop = img[int(h - box.y1) : int(h - box.y0), int(box.x0) : int(box.x1)]
    target = np.array(to_rgb(colour)) * 255
    return int((np.abs(crop - target).max(axis=-1) < 12).sum())


@pytest.mark.slow
def test_two_curves_along_p1_stay_distinguishable() -> None:
    fig = draw_pr({"a": PERFECT, "b": PERFECT})
    ax = main_axes(fig)
    drawn = [ln for ln in ax.get_lines() if not ln.get_label().startswith("_")]
    assert len(drawn) == 2
    a, b = drawn
    assert np.array_equal(a.get_xydata(), b.get_xydata())  # the same points, not shifted
    assert (a.get_color(), a.get_linestyle(), a.get_marker()) != (
        b.get_color(),
        b.get_linestyle(),
        b.get_marker(),
    )
    assert a.get_marker() != b.get_marker() and a.get_markevery() != b.get_markevery()
    look = looks(["a", "b"])
    # both colours are visible in the shared panel although the lines coincide
    for label in ("a", "b"):
        assert _colour_pixels(fig, ax, look[label].colour) > 30, label
    # a plain overlay (same style, no staggered markers) would hide the first: the check can fail
    for ln in drawn:
        ln.set_linestyle("-")
        ln.set_marker("")
    assert _colour_pixels(fig, ax, look["a"].colour) < 5


def test_read_pr_csv_round_trips_infinite_thresholds(tmp_path: Path) -> None:
    path = tmp_path / "pr_curve.csv"
    path.write_text("threshold,precision,recall\ninf,1.0,0.0\n0.5,1.0,0.5\n-inf,0.5,0.5\n")
    c = read_pr_csv(path)
    assert c.threshold[0] == np.inf and c.threshold[-1] == -np.inf
    assert list(c.precision) == [1.0, 1.0, 0.5] and list(c.recall) == [0.0, 0.5, 0.5]


# ---- AUC bars ---------------------------------------------------------------------------------------


@pytest.mark.slow
def test_bars_are_the_means_and_error_bars_the_sds(tmp_path: Path) -> None:
    from matplotlib.container import BarContainer, ErrorbarContainer

    bars = [
        AucBar("flynet", 0.6, 0.05, [0.55, 0.6, 0.65]),
        AucBar("sad", 0.8),
        AucBar("flynet+cann", 0.9, 0.02, [0.88, 0.92]),
    ]
    fig = draw_auc_bars(bars, "x")
    ax = fig.axes[0]
    (rects,) = [c for c in ax.containers if isinstance(c, BarContainer)]
    by_label = dict(zip([t.get_text() for t in ax.get_yticklabels()], rects.patches))
    assert {k: round(p.get_width(), 9) for k, p in by_label.items()} == {
        "flynet": 0.6,
        "sad": 0.8,
        "flynet+cann": 0.9,
    }
    # highest auc_pr on top, as the PR legend orders them
    assert by_label["flynet+cann"].get_y() > by_label["sad"].get_y() > by_label["flynet"].get_y()
    (err,) = [c for c in ax.containers if isinstance(c, ErrorbarContainer)]
    segments = err.lines[2][0].get_segments()
    spans = sorted((round((s[1][0] - s[0][0]) / 2, 9), round((s[1][0] + s[0][0]) / 2, 9)) for s in segments)
    assert spans == [(0.02, 0.9), (0.05, 0.6)]  # (sd, mean): none for the method with one value
    from matplotlib.collections import PathCollection

    dots = np.concatenate([c.get_offsets()[:, 0] for c in ax.collections if isinstance(c, PathCollection)])
    assert sorted(np.round(dots, 9)) == [0.55, 0.6, 0.65, 0.88, 0.92]
    path = tmp_path / "bars.png"
    plot_auc_bars(bars, path, "x")
    assert png_size(path) == fig_px(fig) == (740, round(100 * (1.45 + 0.36 * 3)))


# ---- AUC against model size -------------------------------------------------------------------------


def test_size_plot_log_x_area_by_layers_and_a_place_for_no_parameters(tmp_path: Path) -> None:
    points = [
        SizePoint("flynet", 0.6, 6400, 2),
        SizePoint("flynet+rnn", 0.7, 372068, 4),
        SizePoint("seqslam", 0.9, 0, 0),
        SizePoint("external", 0.5, None, None),
    ]
    fig = draw_auc_vs_size(points, "x")
    left, main = fig.axes
    assert main.get_xscale() == "log" and "no learned" in left.get_xlabel()
    from matplotlib.collections import PathCollection

    left_pts = np.concatenate([c.get_offsets() for c in left.collections if isinstance(c, PathCollection)])
    main_pts = [c for c in main.collections if isinstance(c, PathCollection) and len(c.get_offsets())]
    assert sorted(left_pts[:, 1].tolist()) == [0.5, 0.9]
    xy = {tuple(c.get_offsets()[0]): c.get_sizes()[0] for c in main_pts}
    assert set(xy) == {(6400.0, 0.6), (372068.0, 0.7)}
    assert xy[(372068.0, 0.7)] == pytest.approx(2 * xy[(6400.0, 0.6)])  # area proportional to layers
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "no layers" in texts and "flynet+rnn  AUC 0.700" in texts
    path = tmp_path / "size.png"
    plot_auc_vs_size(points, path, "x")
    assert png_size(path) == fig_px(fig) == (840, 520)
    # only methods without parameters, or only with: one panel
    assert len(draw_auc_vs_size(points[2:]).axes) == 1 and len(draw_auc_vs_size(points[:2]).axes) == 1


# ---- sweep helpers ----------------------------------------------------------------------------------


def test_median_seed_and_file_names() -> None:
    from vprbench.plots.sweep import CellResult

    cells = [CellResult(s, auc, PERFECT, 1, 1) for s, auc in [(0, 0.9), (1, 0.1), (2, 0.5), (3, 0.7)]]
    assert median_index(cells) == 2  # the lower middle of 0.1, 0.5, 0.7, 0.9
    assert median_index(cells[:3]) == 2
    stems = file_stems(["summer → fall", "summer_fall", "a/b:c"])
    assert stems == {"summer → fall": "summer_fall", "summer_fall": "summer_fall-2", "a/b:c": "a_b_c"}


def test_sweep_series_draw_the_median_seed_bold_and_spread_over_seeds() -> None:
    from vprbench.plots.sweep import CellResult, pair_series

    seeds = [
        CellResult(s, auc, curve([1, 0] * (s + 1)), 6400, 2) for s, auc in [(0, 0.9), (1, 0.3), (2, 0.6)]
    ]
    one = [CellResult(None, 0.8, PERFECT, 0, 0)]
    lines, bars, points = pair_series({"flynet": seeds, "sad": one})
    # the median seed's curve, bold; the legend's AUC is the mean over seeds, as the bars'
    assert lines[0].curve is seeds[2].curve and lines[0].auc == pytest.approx(0.6)
    assert [c is s.curve for c, s in zip(lines[0].others, seeds[:2])] == [True, True]
    assert lines[0].note == "mean of 3 seeds; bold: seed 2" and lines[1].note == "" and lines[1].others == ()
    assert bars[0].mean == pytest.approx(0.6) and bars[0].sd == pytest.approx(0.3)  # sd with n - 1
    assert bars[0].values == [0.9, 0.3, 0.6] and bars[1].values == [] and np.isnan(bars[1].sd)
    assert points[0].auc == pytest.approx(0.6) and points[0].params == 6400 and points[1].params == 0
    assert legend_labels(draw_pr(lines))[0] == "sad  AUC 0.800"
    assert legend_labels(draw_pr(lines))[1] == "flynet  AUC 0.600  (mean of 3 seeds; bold: seed 2)"


# ---- the command line -------------------------------------------------------------------------------


def image_links(report: str) -> list[str]:
    return re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report)


@pytest.mark.slow
def test_compare_writes_and_links_the_three_figures(tmp_path: Path, capsys) -> None:
    out = tmp_path / "cmp"
    args = ["compare", "--dataset", "synthetic", "--set", "n=40", "--method", "sad", "--method", "seqslam"]
    code, _, err = run_cli(capsys, *args, "--warmup", "0", "--output", str(out))
    assert code == 0, err
    links = image_links((out / "report.md").read_text())
    for name in ("pr_curves.png", "auc_bars.png", "auc_vs_size.png"):
        assert name in links
        png_size(out / name)
    assert png_size(out / "cells" / "sad" / "pr_curve.png") == (560, 440)


@pytest.mark.slow
def test_sweep_writes_and_links_figures_per_pair(tmp_path: Path, capsys) -> None:
    from helpers import sweep_spec, write_spec

    spec = write_spec(tmp_path, sweep_spec(pair_name="summer → fall"))
    out = tmp_path / "sweep"
    code, _, err = run_cli(capsys, "sweep", str(spec), "--output", str(out))
    assert code == 0, err
    links = image_links((out / "report.md").read_text())
    names = [f"figures/{kind}_summer_fall.png" for kind in ("pr", "auc", "size")]
    assert links == names
    sizes = [png_size(out / name) for name in names]
    assert sizes[0][0] == 1000 and sizes[1][0] == 740 and sizes[2] == (840, 520)
