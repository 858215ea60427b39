"""The files of ``vprbench inspect``: inspect_failures.png, inspect_successes.png, inspect_scores.png
and inspect.md, written into the run folder (or ``--output``) without ever replacing a file that
inspect did not write; ``force`` redoes its own files."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from vprbench.core.errors import UserError
from vprbench.results.inspection import MissingImage, Pick, RunData, Selection

FILES = {
    "failures": "inspect_failures.png",
    "successes": "inspect_successes.png",
    "scores": "inspect_scores.png",
    "markdown": "inspect.md",
}
MD_HEAD = "# vprbench inspect:"


@dataclass
class Inspected:
    """What one inspect wrote: the files (by key of :data:`FILES`) and the score caption."""

    folder: Path
    files: dict[str, Path] = field(default_factory=dict)
    caption: str = ""


def is_inspect_file(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a file inspect wrote: a PNG carrying its tag, or its markdown."""
    from vprbench.reports.inspect_plots import PNG_TAG

    try:
        with open(path, "rb") as fh:
            head = fh.read(1 << 16)
    except OSError:
        return False
    if head.startswith(b"\x89PNG"):
        return b"Software\x00" + PNG_TAG.encode() in head
    return head.startswith(MD_HEAD.encode())


def check_targets(out: Path, force: bool) -> None:
    """Before any drawing: every file inspect will write is new or (``force``) one it wrote."""
    if out.exists() and not out.is_dir():
        raise UserError(f"--output {str(out)!r} is a file; give a folder for the inspect pictures")
    for name in FILES.values():
        path = out / name
        if not os.path.lexists(path):
            continue
        if not path.is_file() or path.is_symlink() or not is_inspect_file(path):
            raise UserError(
                f"{str(path)!r} exists and was not written by vprbench inspect; it is never replaced, "
                "even with --force: move it away or give --output ANOTHER_FOLDER"
            )
        if not force:
            raise UserError(
                f"{str(path)!r} exists (an earlier vprbench inspect); pass --force to redo it, or "
                "give --output ANOTHER_FOLDER"
            )


def check_inspect_output(out: Path, inputs: list) -> None:
    """An ``--output`` other than the run folder follows the rules of every output folder
    (:func:`~vprbench.core.output_checks.check_location`): it is not, or inside, another result or an
    input, and holds nothing but files an earlier inspect wrote."""
    from vprbench.core.output_checks import _is_hidden_temp, check_location
    from vprbench.core.result_marker import is_result, is_sweep_folder

    check_location(out, inputs, "--output")
    if is_result(out) or is_sweep_folder(out):
        raise UserError(
            f"--output {str(out)!r} is another vprbench result folder; results are never changed "
            "after they are written: give a new folder for the pictures"
        )
    if out.is_dir():
        foreign = sorted(
            e.name for e in os.scandir(out) if e.name not in FILES.values() and not _is_hidden_temp(e.name)
        )
        if foreign:
            raise UserError(
                f"--output {str(out)!r} holds {len(foreign)} file(s) vprbench did not write "
                f"({', '.join(foreign[:3])}); give a new or empty folder for the pictures"
            )


def write_bytes(path: Path, data: bytes, force: bool) -> None:
    """Write ``data`` atomically (over an earlier inspect file only with ``force``), into a finished
    run folder too: inspect adds pictures there and changes no result."""
    from vprbench.core.output import write_file_atomic

    write_file_atomic(
        path,
        lambda fh: fh.write(data),
        force=force,
        recognise=is_inspect_file,
        what="inspect file",
        into_result=True,
    )


def inspect_run(
    run_dir: str | os.PathLike,
    output: str | os.PathLike | None = None,
    n: int = 5,
    force: bool = False,
    images_root: str | None = None,
    cache: dict | None = None,
) -> Inspected:
    """Pick, draw and write the inspect files of one run folder; see :mod:`vprbench.results.inspection`.

    When a frame to show is missing, inspect_scores.png is still written and a :class:`UserError`
    names the missing file (the strips and inspect.md are not written)."""
    from vprbench.results.inspection import image_paths, load_run, load_thumbnails, no_images_reason, select
    from vprbench.reports.inspect_plots import scores_png, strip_png
    from vprbench.core.output_checks import check_not_input

    run = load_run(run_dir)
    for role in ("query", "reference"):  # recorded frame paths checked before anything is written
        image_paths(run.config, role, images_root)
    out = Path(output) if output is not None else run.folder
    inputs = [
        (f"(folder of {role} images)", rec["folder"])
        for role, rec in (run.config.get("traverses") or {}).items()
        if isinstance(rec, dict) and rec.get("folder")
    ]
    check_not_input(out, inputs, "--output")
    check_targets(out, force)
    if os.path.realpath(out) != os.path.realpath(run.folder):
        check_inspect_output(out, inputs)
    selection = select(run, n)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(
            f"cannot create --output {str(out)!r} ({exc.strerror or exc}); choose another"
        ) from None
    done = Inspected(out)
    png, done.caption = scores_png(run, selection)
    write_bytes(out / FILES["scores"], png, force)
    done.files["scores"] = out / FILES["scores"]
    picks = selection.failures + selection.successes
    try:
        thumbs = load_thumbnails(run.config, picks, images_root, cache)
    except MissingImage as exc:
        raise MissingImage(
            f"{exc}; {FILES['scores']} was written, the strips were not (add --force)"
        ) from None
    notes = {role: no_images_reason(run.config, role) for role in ("query", "reference")}
    label = run.label
    strips = (
        ("failures", selection.failures, f"{label}: the {len(selection.failures)} most confident failures"),
        (
            "successes",
            selection.successes,
            f"{label}: the {len(selection.successes)} most confident successes",
        ),
    )
    for key, chosen, title in strips:
        tiles = {role: "(no image file)" for role in notes}  # the reason is in inspect.md
        write_bytes(out / FILES[key], strip_png(chosen, thumbs, title, tiles), force)
        done.files[key] = out / FILES[key]
    missing = [r for r in ("query", "reference") if _no_files(run, r)]
    text = markdown(run, selection, done.caption, [f"{r}: {notes[r]}" for r in missing])
    write_bytes(out / FILES["markdown"], text.encode("utf-8"), force)
    done.files["markdown"] = out / FILES["markdown"]
    return done


def _no_files(run: RunData, role: str) -> bool:
    from vprbench.results.inspection import image_paths

    return image_paths(run.config, role) is None


def _table(picks: list[Pick]) -> list[str]:
    from vprbench.reports.inspect_plots import _fmt

    lines = [
        "| rank | query | confidence | chosen ref | S[q, chosen] | nearest true ref | S[q, true] |",
        "|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for rank, p in enumerate(picks, 1):
        chosen = "none" if p.chosen < 0 else str(p.chosen)
        true = "none" if p.true_ref < 0 else str(p.true_ref)
        lines.append(
            f"| {rank} | {p.query} | {_fmt(p.confidence, 4)} | {chosen} | {_fmt(p.chosen_score, 4)} | "
            f"{true} | {_fmt(p.true_score, 4)} |"
        )
    return lines if picks else ["(none)"]


def markdown(run: RunData, selection: Selection, caption: str, notes: list[str]) -> str:
    """inspect.md: the counts, both strips with their tables, the score matrix and the definitions."""
    from vprbench.core.formatting import fmt_metric
    from vprbench.core.metric_columns import view_keys

    c = selection.counts
    m = run.metrics
    metrics = ", ".join(f"{k} {fmt_metric(m[k])}" for k in view_keys("inspect") if isinstance(m.get(k), float))
    score = "S[q, r] from similarity.npy" if run.similarity is not None else "the confidence from matches.csv"
    lines = [
        f"{MD_HEAD} {run.label}",
        "",
        f"{metrics + '. ' if metrics else ''}{c['counted']} of {c['queries']} queries have a true reference "
        f"and count: {c['correct']} correct, {c['wrong']} wrong, {c['unmatched']} unmatched"
        + (f", {c['ignored']} in the ignore set" if c["ignored"] else "")
        + (f"; {c['no_truth']} without a true reference are left out" if c["no_truth"] else "")
        + ".",
        "",
        "## Confident failures",
        "",
        f"![failures]({FILES['failures']})",
        "",
        *_table(selection.failures),
        "",
        "## Most confident successes",
        "",
        f"![successes]({FILES['successes']})",
        "",
        *_table(selection.successes),
        "",
        "## Score matrix",
        "",
        f"![score matrix]({FILES['scores']})",
        "",
        caption,
        "",
        "## How these were chosen",
        "",
        "- Failures: wrong matches with the highest confidence (matches.csv `score`) first; unmatched "
        "queries (`ref_index` -1) follow, in query order. Successes: correct matches, most confident first.",
        "- Nearest true reference: the true reference with the highest S[q, r] (ties: the one closest "
        "to the chosen reference); without similarity.npy, the true reference closest in index to the "
        "chosen one.",
        f"- Scores on the reference images are {score}"
        + ("" if run.similarity is not None else "; the true reference's shows as –")
        + ".",
    ]
    lines += [f"- Placeholders instead of images, {note}." for note in notes]
    return "\n".join(lines) + "\n"


def inspect_any(
    folder: str | os.PathLike,
    output: str | os.PathLike | None = None,
    n: int = 5,
    force: bool = False,
    images_root: str | None = None,
) -> list[Inspected]:
    """Inspect a run folder, or every finished run of a compare, robustness or sweep folder (each
    into its own folder, or into ``output/NAME``, NAME its cell's folder name)."""
    from vprbench.core.result_marker import read_marker
    from vprbench.reports.result_layout import held_runs
    from vprbench.sweep.report import is_sweep_folder

    folder = Path(folder)
    kind = None
    if folder.is_dir():
        kind = "sweep" if is_sweep_folder(folder) else (read_marker(folder) or {}).get("kind")
    if kind not in ("compare", "robustness", "sweep"):
        from vprbench.results.cell_index import cells_folder_hint

        hint = cells_folder_hint(folder) if kind is None else None
        if hint:
            raise UserError(hint)
        return [inspect_run(folder, output, n, force, images_root)]
    subs = [run for run, _ in held_runs(folder, kind).runs]
    if not subs:
        raise UserError(f"{kind} folder {str(folder)!r} holds no finished run; give a run folder")
    outs = [sub if output is None else Path(output) / _cell_name(folder, sub) for sub in subs]
    for out in outs:  # every target before any is written
        check_targets(out, force)
        if output is not None:
            check_inspect_output(out, [])
    cache: dict = {}
    return [inspect_run(sub, out, n, force, images_root, cache) for sub, out in zip(subs, outs)]


def _cell_name(folder: Path, run: Path) -> str:
    """A run's name inside its multi-run folder: its cell's folder name (in an older robustness
    layout, ``CONDITION__METHOD[__seed-S]`` from ``runs/CONDITION/METHOD/[seed-S/]``)."""
    parts = run.relative_to(folder).parts
    return "__".join(parts[1:]) if parts[0] == "runs" else parts[-1]
