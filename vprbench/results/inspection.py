"""``vprbench inspect``: which queries a run got wrong, what it picked instead, and their images.

Reads a run folder (config.json, matches.csv, ground_truth.npz, similarity.npy and unmatched.npy
when present), picks the queries to show and loads their thumbnails; the drawing is in
:mod:`vprbench.reports.inspect_plots`, the files and their markdown in :mod:`vprbench.reports.inspect_write`.

- *Failures*: counted queries (at least one true reference) whose chosen reference is wrong, the
  most confident first (confident mistakes); unmatched queries (``ref_index`` -1, confidence -inf)
  come after every matched one, in query order. A chosen reference in the ignore set (soft ground
  truth) is neither a failure nor a success. Queries without a true reference are left out.
- *Successes*: correct queries, the most confident first. Ties go to the lower query index.
- *Nearest true reference* of a query: the true reference with the highest score ``S[q, r]`` in
  similarity.npy (the correct place the method ranked highest; ties: the one closest in index to the
  chosen reference). Without similarity.npy, or when every true entry is -inf, it is the true
  reference closest in index to the chosen one (for an unmatched query: the middle of its true set).
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vprbench.core.errors import UserError
from vprbench.groundtruth.groundtruth import GroundTruth

#: thumbnails are resized to this width (pixels), keeping their aspect ratio
THUMB_WIDTH = 224


@dataclass
class RunData:
    """What inspect reads from a run folder."""

    folder: Path
    config: dict
    metrics: dict
    best: np.ndarray
    confidence: np.ndarray
    correct: np.ndarray
    truth: GroundTruth
    similarity: np.ndarray | None
    unmatched: np.ndarray | None

    @property
    def label(self) -> str:
        method = self.config.get("method", {}).get("label", "?")
        return f"{method} on {self.config.get('dataset', {}).get('label', '?')}"


@dataclass
class Pick:
    """One query to show: its chosen and nearest true reference, with their scores."""

    query: int
    chosen: int
    confidence: float
    chosen_score: float | None
    true_ref: int
    true_score: float | None
    correct: bool


@dataclass
class Selection:
    """The failures and successes to show, and the counts the markdown reports."""

    failures: list[Pick]
    successes: list[Pick]
    counts: dict[str, int] = field(default_factory=dict)


def _not_a_run(folder: Path, why: str) -> UserError:
    return UserError(
        f"{str(folder)!r} is not a vprbench run folder ({why}); give a folder written by "
        "`vprbench run` or `vprbench compare`"
    )


def _read_matches(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from vprbench.results.result_schema import own_file

    own_file(path)
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
        best = np.array([int(r["ref_index"]) for r in rows], dtype=np.int64)
        conf = np.array([float(r["score"]) for r in rows], dtype=np.float64)
        correct = np.array([r["correct"].strip() == "1" for r in rows], dtype=bool)
    except (OSError, KeyError, ValueError, TypeError, AttributeError) as exc:
        raise UserError(
            f"cannot read {str(path)!r} ({' '.join(str(exc).split())[:80]}); expected "
            "query_index,ref_index,score,correct rows as vprbench writes them: re-run"
        ) from None
    return best, np.where(np.isnan(conf), -np.inf, conf), correct


def _load_npy(path: Path, shape: tuple[int, ...], what: str) -> np.ndarray | None:
    from vprbench.results.result_schema import own_file

    if not os.path.lexists(path):
        return None
    own_file(path)
    try:
        data = np.load(path, mmap_mode="r", allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise UserError(f"cannot read {str(path)!r} ({' '.join(str(exc).split())[:80]}); re-run") from None
    if data.shape != shape:
        raise UserError(f"{str(path)!r} is {data.shape}, expected {what} {shape}; re-run to rebuild it")
    if data.dtype.kind not in ("f", "b", "i", "u"):
        raise UserError(f"{str(path)!r} holds {data.dtype} values, expected numbers; re-run to rebuild it")
    if data.dtype.kind == "f" and np.isnan(data).any():
        raise UserError(f"{str(path)!r} holds NaN scores; vprbench writes none: re-run to rebuild it")
    return data


def load_run(folder: str | os.PathLike) -> RunData:
    """Read the files of one run folder (a :class:`UserError` when it is not one)."""
    from vprbench.core.result_marker import check_marker_version, read_marker
    from vprbench.groundtruth.truth_file import NAME, read_truth

    folder = Path(folder)
    if not folder.is_dir():
        raise _not_a_run(folder, "it is a file" if folder.exists() else "no such folder")
    check_marker_version(folder)
    marker = read_marker(folder)
    if marker is None:
        raise _not_a_run(folder, "no .vprbench-result marker")
    if marker["kind"] == "failed-cell":
        raise _not_a_run(folder, "a sweep cell whose method failed; rerun the sweep with --retry-failed")
    if marker["kind"] != "run":
        raise _not_a_run(folder, f"it is a {marker['kind']} folder")
    for name in ("config.json", "matches.csv", NAME):
        if not (folder / name).is_file():
            raise _not_a_run(folder, f"{name} is missing; runs of older vprbench versions lack it: re-run")
    from vprbench.results.result_schema import check_metrics, own_file, read_json_object

    config = read_json_object(folder / "config.json")
    metrics_path = folder / "metrics.json"
    metrics = check_metrics(read_json_object(metrics_path), metrics_path) if metrics_path.is_file() else {}
    if not isinstance(config.get("traverses", {}), (dict, type(None))):
        raise UserError(f"{str(folder / 'config.json')!r}: field 'traverses' is not an object; re-run")
    best, conf, correct = _read_matches(folder / "matches.csv")
    truth = read_truth(own_file(folder / NAME))
    if truth.n_query != best.size or (best >= truth.n_ref).any():
        raise UserError(
            f"{str(folder)!r}: matches.csv has {best.size} queries but {NAME} is for {truth.n_query} "
            f"x {truth.n_ref}; the folder was changed after it was written: re-run"
        )
    shape = (truth.n_query, truth.n_ref)
    similarity = _load_npy(folder / "similarity.npy", shape, "(n_query, n_ref)")
    unmatched = (
        _load_npy(folder / "unmatched.npy", shape[:1], "(n_query,)") if similarity is not None else None
    )
    return RunData(folder, config, metrics, best, conf, correct, truth, similarity, unmatched)


# ---- choosing the queries --------------------------------------------------------------------------


def _finite_row(run: RunData, q: int) -> np.ndarray | None:
    if run.similarity is None or (run.unmatched is not None and bool(run.unmatched[q])):
        return None
    return np.asarray(run.similarity[q], dtype=np.float64)


def nearest_true(refs: np.ndarray, chosen: int, row: np.ndarray | None) -> int:
    """The true reference to show beside the chosen one (see the module docstring); -1 if none."""
    refs = np.asarray(refs, dtype=np.int64)
    if refs.size == 0:
        return -1
    candidates = refs
    if row is not None:
        values = row[refs]
        finite = np.isfinite(values)
        if finite.any():
            top = values[finite].max()
            candidates = refs[finite & (values == top)]
    if chosen < 0:
        return int(candidates[(candidates.size - 1) // 2])
    return int(candidates[np.argmin(np.abs(candidates - chosen))])  # first = lowest index on ties


def _score(row: np.ndarray | None, r: int) -> float | None:
    if row is None or r < 0:
        return None
    v = float(row[r])
    return v if math.isfinite(v) else None


def _pick(run: RunData, q: int) -> Pick:
    row = _finite_row(run, q)
    chosen = int(run.best[q])
    true_ref = nearest_true(run.truth.refs(q), chosen, row)
    chosen_score = _score(row, chosen)
    if run.similarity is None and chosen >= 0 and math.isfinite(run.confidence[q]):
        chosen_score = float(run.confidence[q])  # no S: the confidence stands in for the chosen one
    return Pick(
        q,
        chosen,
        float(run.confidence[q]),
        chosen_score,
        true_ref,
        _score(row, true_ref),
        bool(run.correct[q]),
    )


def _order(queries: np.ndarray, conf: np.ndarray) -> np.ndarray:
    """Most confident first, ties by query index (lexsort: last key first)."""
    return queries[np.lexsort((queries, -conf[queries]))]


def select(run: RunData, n: int) -> Selection:
    """The ``n`` most confident failures and successes (definitions in the module docstring)."""
    counted = run.truth.has_positive
    ignored = np.zeros_like(counted)
    if run.truth.ignore is not None:
        matched = run.best >= 0
        ignored[matched] = run.truth.ignore.contains(np.flatnonzero(matched), run.best[matched])
    correct = run.correct & counted
    unmatched = (run.best < 0) & counted
    wrong = counted & ~run.correct & ~ignored & ~unmatched
    fail_order = np.concatenate([_order(np.flatnonzero(wrong), run.confidence), np.flatnonzero(unmatched)])
    success_order = _order(np.flatnonzero(correct), run.confidence)
    counts = {
        "queries": int(run.best.size),
        "counted": int(counted.sum()),
        "correct": int(correct.sum()),
        "wrong": int(wrong.sum()),
        "unmatched": int(unmatched.sum()),
        "ignored": int((ignored & counted & ~run.correct).sum()),
        "no_truth": int((~counted).sum()),
    }
    return Selection(
        [_pick(run, int(q)) for q in fail_order[:n]], [_pick(run, int(q)) for q in success_order[:n]], counts
    )


# ---- thumbnails ------------------------------------------------------------------------------------


class MissingImage(UserError):
    """A frame recorded in config.json is not where it was."""


def _traverse_folder(record: dict, images_root: str | None) -> str:
    """Where a traverse's files are now: the recorded folder, or with ``--images-root`` the folder
    of the same name under it (else the root itself)."""
    folder = record["folder"]
    if images_root is None:
        return folder
    inner = os.path.join(images_root, os.path.basename(folder.rstrip("/\\")))
    first = record["files"][0] if isinstance(record["files"][0], str) else ""
    return inner if os.path.isfile(os.path.join(inner, first)) else images_root


def _bad_record(role: str, field: str, why: str) -> UserError:
    return UserError(
        f"config.json field traverses.{role}.{field} {why}; inspect reads only image files inside the "
        "traverse folders recorded at run time (or under --images-root): re-run to rebuild the folder"
    )


def _confined(folder: str, name: object, role: str, i: int) -> str:
    """``folder/name`` when ``name`` is a relative image path that stays inside ``folder`` once every
    symbolic link is resolved; else a :class:`UserError` naming the field."""
    from vprbench.data.traverse import IMAGE_SUFFIXES

    field = f"files[{i}]"
    if not isinstance(name, str) or not name or "\0" in name:
        raise _bad_record(role, field, f"is {name!r}, not a file name")
    parts = name.replace("\\", "/").split("/")
    if os.path.isabs(name) or name.startswith(("/", "\\")) or ".." in parts:
        raise _bad_record(role, field, f"is {name!r}, a path that leaves the traverse folder")
    if os.path.splitext(name)[1].lower() not in IMAGE_SUFFIXES:
        raise _bad_record(role, field, f"is {name!r}, not an image file name")
    path = os.path.join(folder, name)
    if not Path(os.path.realpath(path)).is_relative_to(os.path.realpath(folder)):
        raise _bad_record(role, field, f"is {name!r}, which a symbolic link leads out of {folder!r}")
    return path


def image_paths(config: dict, role: str, images_root: str | None = None) -> list[str] | None:
    """The frame files of the run's ``role`` traverse, or None when it has none recorded; every one
    checked to lie inside its traverse folder (see :func:`_confined`)."""
    record = (config.get("traverses") or {}).get(role) if isinstance(config.get("traverses"), dict) else None
    if not isinstance(record, dict) or not record.get("files") or not record.get("folder"):
        return None
    if not isinstance(record["folder"], str) or not os.path.isabs(record["folder"]):
        raise _bad_record(role, "folder", f"is {record['folder']!r}, not an absolute folder path")
    if not isinstance(record["files"], list):
        raise _bad_record(role, "files", f"is a {type(record['files']).__name__}, not a list of file names")
    folder = _traverse_folder(record, images_root)
    return [_confined(folder, f, role, i) for i, f in enumerate(record["files"])]


def no_images_reason(config: dict, role: str) -> str:
    """Why a traverse has no image files to show (for the placeholders and the markdown)."""
    record = (config.get("traverses") or {}).get(role)
    if not isinstance(record, dict):
        return "frames not recorded (a run of an older vprbench)"
    return record.get("frames") or "no image files"


def _thumbnail(path: str) -> np.ndarray:
    import cv2

    from vprbench.data.traverse import read_image

    image = read_image(path)
    if image.ndim == 2:
        image = cv2.cvtColor(image, cv2.COLOR_GRAY2RGB)
    else:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    h, w = image.shape[:2]
    if w > THUMB_WIDTH:
        size = (THUMB_WIDTH, max(1, round(h * THUMB_WIDTH / w)))
        image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    return image


def check_images(config: dict, picks: list[Pick], images_root: str | None = None) -> None:
    """Refuse, naming the first missing file, when a frame to show is not where config.json says."""
    for role, indices in (("query", [p.query for p in picks]), ("reference", _refs(picks))):
        paths = image_paths(config, role, images_root)
        if paths is None:
            continue
        for i in indices:
            if i >= len(paths):
                raise _bad_record(role, "files", f"lists {len(paths)} frames, but the run has frame {i}")
            if not os.path.isfile(paths[i]):
                record = config["traverses"][role]
                where = f"under --images-root {images_root!r}" if images_root else f"in {record['folder']!r}"
                raise MissingImage(
                    f"{role} image {paths[i]!r} (frame {i}) is missing: config.json records the "
                    f"{role} frames {where}; move the images back or give --images-root FOLDER (the "
                    f"folder that now holds {os.path.basename(record['folder'])!r})"
                )


def _refs(picks: list[Pick]) -> list[int]:
    return [r for p in picks for r in (p.chosen, p.true_ref) if r >= 0]


def load_thumbnails(
    config: dict, picks: list[Pick], images_root: str | None = None, cache: dict | None = None
) -> dict[tuple[str, int], np.ndarray]:
    """RGB thumbnails of every frame the picks show, keyed ``(role, index)``; frames without files
    are left out (drawn as placeholders). ``cache`` (path -> thumbnail) is shared across runs."""
    check_images(config, picks, images_root)
    cache = {} if cache is None else cache
    out: dict[tuple[str, int], np.ndarray] = {}
    for role, indices in (("query", [p.query for p in picks]), ("reference", _refs(picks))):
        paths = image_paths(config, role, images_root)
        if paths is None:
            continue
        for i in indices:
            if paths[i] not in cache:
                cache[paths[i]] = _thumbnail(paths[i])
            out[(role, i)] = cache[paths[i]]
    return out
