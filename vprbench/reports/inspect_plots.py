"""The pictures of ``vprbench inspect``: strips of chosen queries and the score matrix (matplotlib)."""

from __future__ import annotations

import io
import math

import numpy as np

from vprbench.results.inspection import Pick, RunData, Selection

#: the score-matrix image is reduced (block max) to at most this many cells a side
MAX_CELLS = 1500
#: written into every PNG inspect makes, so that --force knows which files it may replace
PNG_TAG = "vprbench inspect"


def _figure(figsize: tuple[float, float]):
    from vprbench.plots.style import new_figure

    return new_figure(figsize)


def _png(fig, dpi: int, method: int | None = 2) -> bytes:
    """The figure as a PNG tagged as ours; ``method`` is PIL's quantizer to 256 colours (2: fast
    octree, a third of the size for photos) or None for full colour."""
    from PIL import Image, PngImagePlugin

    fig.set_dpi(dpi)
    fig.canvas.draw()  # straight to pixels: no PNG encoded and decoded on the way
    image = Image.fromarray(np.asarray(fig.canvas.buffer_rgba())[:, :, :3].copy())
    if method is not None:
        image = image.quantize(256, method=Image.Quantize(method))
    info = PngImagePlugin.PngInfo()
    info.add_text("Software", PNG_TAG)
    out = io.BytesIO()
    image.save(out, format="PNG", compress_level=6, pnginfo=info)  # 9 is 4x slower for 1% less
    return out.getvalue()


def _fmt(value: float | None, digits: int = 3) -> str:
    from vprbench.core.formatting import fmt_metric

    return fmt_metric(value, digits)


# ---- strips ----------------------------------------------------------------------------------------


def _tile(ax, image: np.ndarray | None, title: str, colour: str, aspect: float, note: str) -> None:
    if image is None:
        ax.imshow(np.full((int(100 * aspect), 100, 3), 0.85))
        ax.text(50, 50 * aspect, note, ha="center", va="center", fontsize=7, color="0.25", wrap=True)
    else:
        ax.imshow(image)
    ax.set_xticks([])
    ax.set_yticks([])
    for spine in ax.spines.values():
        spine.set_color(colour)
        spine.set_linewidth(2.5)
    ax.set_title(title, fontsize=8, color=colour if colour != "0.3" else "black", pad=3)


def strip_png(
    picks: list[Pick],
    thumbs: dict[tuple[str, int], np.ndarray],
    title: str,
    notes: dict[str, str],
) -> bytes:
    """One row per pick: query | chosen reference | nearest true reference, titled with index and
    score; frames without a thumbnail are grey placeholders showing ``notes[role]``."""
    shapes = [t.shape for t in thumbs.values()]
    aspect = float(np.median([h / w for h, w, _ in shapes])) if shapes else 0.6
    rows = max(1, len(picks))
    cell_w, cell_h, gap, head = 2.3, 2.3 * aspect, 0.3, 0.4  # inches; a title gap above each row
    width, height = 3 * cell_w + 0.5, rows * (cell_h + gap) + head + 0.05
    fig = _figure((width, height))
    axes = fig.subplots(rows, 3, squeeze=False)
    fig.subplots_adjust(  # fixed margins: much faster than a layout engine, and the same every time
        left=0.1 / width,
        right=1 - 0.1 / width,
        top=1 - (head + gap) / height,
        bottom=0.05 / height,
        wspace=0.15 / cell_w,
        hspace=gap / cell_h,
    )
    for row, pick in zip(axes, picks):
        q_img = thumbs.get(("query", pick.query))
        _tile(
            row[0],
            q_img,
            f"query {pick.query}  (confidence {_fmt(pick.confidence)})",
            "0.3",
            aspect,
            f"query {pick.query}\n{notes.get('query', '')}",
        )
        if pick.chosen < 0:
            _tile(row[1], None, "no match (unmatched query)", "tab:red", aspect, "the method gave\nno match")
        else:
            colour = "tab:green" if pick.correct else "tab:red"
            verdict = "correct" if pick.correct else "wrong"
            _tile(
                row[1],
                thumbs.get(("reference", pick.chosen)),
                f"chosen ref {pick.chosen} ({verdict})  S {_fmt(pick.chosen_score)}",
                colour,
                aspect,
                f"ref {pick.chosen}\n{notes.get('reference', '')}",
            )
        if pick.true_ref < 0:
            _tile(row[2], None, "no true reference", "0.3", aspect, "no true reference")
        else:
            _tile(
                row[2],
                thumbs.get(("reference", pick.true_ref)),
                f"nearest true ref {pick.true_ref}  S {_fmt(pick.true_score)}",
                "tab:green",
                aspect,
                f"ref {pick.true_ref}\n{notes.get('reference', '')}",
            )
    if not picks:
        for ax in axes[0]:
            ax.axis("off")
        axes[0][1].text(0.5, 0.5, "none", ha="center", va="center", fontsize=12)
    fig.suptitle(title, fontsize=9)
    return _png(fig, dpi=100)


# ---- the score matrix ------------------------------------------------------------------------------


def block_max(scores: np.ndarray, max_cells: int = MAX_CELLS) -> tuple[np.ndarray, int, int]:
    """``scores`` (non-finite entries as -inf) reduced by the max over fq x fr blocks so that neither
    side exceeds ``max_cells``; returns (image, fq, fr). Reads row blocks, so a memory map stays one."""
    n_q, n_r = scores.shape
    fq, fr = max(1, math.ceil(n_q / max_cells)), max(1, math.ceil(n_r / max_cells))
    out = np.full((math.ceil(n_q / fq), math.ceil(n_r / fr)), -np.inf)
    step = fq * max(1, 4096 // fq)
    for start in range(0, n_q, step):
        block = np.asarray(scores[start : start + step], dtype=np.float64)
        block = np.where(np.isfinite(block), block, -np.inf)
        rows = math.ceil(block.shape[0] / fq)
        padded = np.full((rows * fq, out.shape[1] * fr), -np.inf)
        padded[: block.shape[0], :n_r] = block
        out[start // fq : start // fq + rows] = padded.reshape(rows, fq, out.shape[1], fr).max(axis=(1, 3))
    return out, fq, fr


def truth_mask(run: RunData, shape: tuple[int, int], fq: int, fr: int) -> np.ndarray:
    """The ground-truth band on the (reduced) grid: True where a block holds a true pair."""
    gt = run.truth
    mask = np.zeros(shape, dtype=bool)
    rows = np.repeat(np.arange(gt.n_query), np.diff(gt.indptr))
    mask[rows // fq, gt.indices // fr] = True
    return mask


def scores_png(run: RunData, selection: Selection) -> tuple[bytes, str]:
    """similarity.npy as an image (queries down, references across) with the ground-truth band and
    the chosen matches over it; the PNG and its caption."""
    import matplotlib
    from matplotlib import patheffects
    from matplotlib.colors import to_rgba
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    n_q, n_r = run.truth.n_query, run.truth.n_ref
    if run.similarity is not None:
        image, fq, fr = block_max(run.similarity)
    else:
        fq, fr = max(1, math.ceil(n_q / MAX_CELLS)), max(1, math.ceil(n_r / MAX_CELLS))
        image = None
    shape = (math.ceil(n_q / fq), math.ceil(n_r / fr))
    extent = (-0.5, shape[1] * fr - 0.5, shape[0] * fq - 0.5, -0.5)
    height = float(np.clip(6.4 * n_q / max(n_r, 1), 3.2, 9.0))
    fig = _figure((7.6, height + 1.3))
    ax = fig.subplots()
    if image is not None:
        finite = image[np.isfinite(image)]
        # the finite values' 1st to 99.9th percentile: a few outliers must not wash the picture out
        lo, hi = (float(v) for v in np.percentile(finite, [1, 99.9])) if finite.size else (0.0, 1.0)
        cmap = matplotlib.colormaps["Greys_r"].with_extremes(bad="#d8c8e8")  # -inf (unmatched rows): violet
        shown = ax.imshow(
            np.ma.masked_invalid(np.where(np.isfinite(image), image, np.nan)),
            cmap=cmap,
            vmin=lo,
            vmax=hi if hi > lo else lo + 1,
            extent=extent,
            aspect="auto",
            interpolation="nearest",
        )
        fig.colorbar(shown, ax=ax, fraction=0.04, pad=0.02, label="S (similarity.npy), higher = more similar")
    else:
        ax.set_facecolor("white")
    mask = truth_mask(run, shape, fq, fr)
    band = np.zeros(shape + (4,))
    band[mask] = to_rgba("deepskyblue", 0.25)
    ax.imshow(band, extent=extent, aspect="auto", interpolation="nearest")
    if mask.any() and not mask.all():  # the band's edges, at the centres of the (reduced) cells
        xs, ys = np.arange(shape[1]) * fr + (fr - 1) / 2, np.arange(shape[0]) * fq + (fq - 1) / 2
        ax.contour(xs, ys, mask.astype(float), levels=[0.5], colors="deepskyblue", linewidths=0.9)
    matched = run.best >= 0
    q = np.flatnonzero(matched)
    size = float(np.clip(2500 / max(n_q, 1), 0.3, 12))
    good = run.correct[q]
    edge = {"edgecolors": "black", "linewidths": 0.3 if size > 4 else 0}
    ax.scatter(run.best[q][good], q[good], s=size, c="lime", zorder=3, **edge)
    ax.scatter(run.best[q][~good], q[~good], s=size, c="red", zorder=3, **edge)
    for rank, pick in enumerate(p for p in selection.failures if p.chosen >= 0):
        ax.scatter(
            [pick.chosen],
            [pick.query],
            s=110,
            facecolors="none",
            edgecolors="orange",
            linewidths=1.4,
            zorder=4,
        )
        left = rank % 2  # neighbouring failures: labels on alternate sides
        label = ax.annotate(
            str(rank + 1),
            (pick.chosen, pick.query),
            xytext=(-12 if left else 6, 4),
            textcoords="offset points",
            color="orange",
            fontsize=9,
            fontweight="bold",
            zorder=5,
        )
        label.set_path_effects([patheffects.withStroke(linewidth=2.2, foreground="black")])
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_xlabel("reference index")
    ax.set_ylabel("query index")
    ax.set_title(run.label, fontsize=9)
    handles = [
        Patch(facecolor=to_rgba("deepskyblue", 0.25), edgecolor="deepskyblue", label="ground truth"),
        Line2D([], [], marker="o", ls="", color="lime", mec="black", mew=0.3, label="chosen, correct"),
        Line2D([], [], marker="o", ls="", color="red", mec="black", mew=0.3, label="chosen, wrong"),
        Line2D([], [], marker="o", ls="", mfc="none", mec="orange", label="failures shown (rank)"),
    ]
    ax.legend(
        handles=handles, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=4, frameon=False
    )
    caption = scores_caption(run, fq, fr, image)
    fig.text(0.5, 0.01, caption, ha="center", va="bottom", fontsize=7, wrap=True)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    return _png(fig, dpi=110, method=None), caption  # full colour: smooth greys, true dot colours


def filled_edges(image: np.ndarray | None) -> tuple[int, int]:
    """How many columns at the left and right edge of the (reduced) score image hold nothing but the
    image's lowest finite value: references a sequence search could not reach, which SeqSLAM fills
    with ``min(S) - 1`` (the unmatched rows, all -inf, are left out)."""
    if image is None or image.size == 0:
        return 0, 0
    rows = np.isfinite(image).any(axis=1)
    finite = image[rows]
    if not finite.size or not np.isfinite(finite).any():
        return 0, 0
    floor = float(finite[np.isfinite(finite)].min())
    filled = (finite == floor).all(axis=0)
    if filled.all():
        return 0, 0
    left = int(np.argmin(filled))
    right = int(np.argmin(filled[::-1]))
    return left, right


def scores_caption(run: RunData, fq: int, fr: int, image: np.ndarray | None = None) -> str:
    """What the score-matrix picture shows, in one or two sentences (``image``: the reduced S drawn)."""
    n_q, n_r = run.truth.n_query, run.truth.n_ref
    if run.similarity is None:
        text = (
            f"similarity.npy is absent ({n_q} x {n_r}): only the ground-truth band and the matches are drawn"
        )
    else:
        text = f"S: {n_q} queries (down) x {n_r} references (across), greys from its 1st to 99.9th percentile"
        if run.unmatched is not None and run.unmatched.any():
            text += f"; {int(run.unmatched.sum())} unmatched rows are -inf (violet)"
    if fq > 1 or fr > 1:
        cells = f"{math.ceil(n_q / fq)} x {math.ceil(n_r / fr)} cells"
        if run.similarity is None:
            text += f"; at {cells} of {fq} x {fr} pairs each"
        else:
            text += f"; reduced to {cells} (block max over {fq} x {fr})"
    unmatched = int((run.best < 0).sum())
    if unmatched:
        text += f"; {unmatched} unmatched queries have no dot"
    left, right = filled_edges(image)
    if left or right:
        n_ref = run.truth.n_ref
        left, right = min(left * fr, n_ref), min(right * fr, n_ref)
        text += (
            f". The first {left} and last {right} reference columns are filled with S's lowest value "
            "(black): no sequence of the search fits inside the reference traverse there, so a "
            "sequence method such as SeqSLAM cannot score them (it writes min(S) - 1)"
        )
    return text + "."
