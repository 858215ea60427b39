"""Oxford RobotCar: run folders of timestamped images, positioned by each run's GPS/INS log."""

from __future__ import annotations

import csv
import hashlib
import os
from pathlib import Path
from typing import Any

import numpy as np

from vprbench.api import Dataset, Option, Traverse, UserError, read_image, register_dataset
from vprbench.datasets._common import STRICT, OwnGrid

#: The FlyNet paper's traverses (it names conditions, not runs; see the class docstring).
PRESETS = {
    "overcast": "2014-12-09-13-21-02",
    "day": "2015-05-19-14-06-38",
    "night": "2014-12-10-18-10-50",
}
POSITION_FILES = ("gps/ins.csv", "gps/gps.csv", "rtk.csv")
#: Bayer pattern -> OpenCV conversion code name (OpenCV names a pattern by its second row)
BAYER = {
    "gbrg": "COLOR_BayerGR2BGR",
    "rggb": "COLOR_BayerBG2BGR",
    "bggr": "COLOR_BayerRG2BGR",
    "grbg": "COLOR_BayerGB2BGR",
}


@register_dataset
class OxfordRobotCar(OwnGrid, Dataset):
    """Oxford RobotCar runs as downloaded: ``ROOT/<run>/stereo/centre/<timestamp>.png`` + ``gps/ins.csv``.

    A traverse is one run folder, named by its run (``2014-12-16-18-44-24``) or by a preset of the
    FlyNet paper: ``overcast`` (reference) = ``2014-12-09-13-21-02``, ``day`` =
    ``2015-05-19-14-06-38`` and ``night`` = ``2014-12-10-18-10-50`` (queries). The paper names
    only the conditions (overcast autumn for training, overcast summer "day" and autumn "night" for
    testing, "the same subsets as" LoST-X); these three runs are the overcast-autumn, overcast-summer
    and autumn-night runs that QUT's MPF and LoST-era code use for that trio. Point a preset at
    another run by naming the run instead.

    Image time stamps are the file names (UNIX microseconds). Each is placed by linear
    interpolation of the run's position log: ``gps/ins.csv``, else ``gps/gps.csv``, else
    ``rtk.csv`` (``positions`` names another file in the run), using its UTM ``easting`` and
    ``northing`` columns, or ``latitude``/``longitude`` converted to UTM with pure numpy when those
    are absent. Rows with empty or non-numeric cells count as missing; an image outside the log's
    time span, or whose neighbouring log rows are more than ``max_gap`` seconds apart, is refused.
    A reference is correct within 50 m (the paper's tolerance, ``--tolerance``).

    ``camera`` is the image folder inside a run (``stereo/centre``; ``mono_left`` etc. also work).
    Raw RobotCar frames are Bayer mosaics: single-channel images are demosaiced with ``bayer``
    (``gbrg`` for the Bumblebee stereo camera; ``rggb`` for the mono cameras; ``none`` to keep the
    mosaic), colour images are used as they are. ``spacing`` keeps a frame each time the vehicle
    has travelled that many metres along the log since the last kept one (0: every frame; the
    paper's "50 m (10 frames)" is about ``spacing=5``); then ``start`` and ``length`` (0: to the end)
    cut the kept frames, e.g. ``--set spacing=5 --set length=1000`` for 1 000 places.
    ``strict=true`` refuses non-image files instead of skipping them with a warning.
    """

    name = "oxford-robotcar"
    layout = (
        "`ROOT/<run>/stereo/centre/<µs>.png` + `ROOT/<run>/gps/ins.csv` (else `gps.csv`, `rtk.csv`); "
        "presets `overcast` = 2014-12-09-13-21-02, `day` = 2015-05-19-14-06-38, `night` = "
        "2014-12-10-18-10-50, or any run folder name; `--set spacing=5` subsamples by distance travelled"
    )
    truth_note = "50 m (the paper's)"
    list_order = 50
    summary = "Oxford RobotCar runs (images + gps/ins.csv); presets overcast, day, night"
    traverses = tuple(PRESETS)
    default_reference = "overcast"
    default_query = "night"
    default_tolerance = 50.0
    tolerance_unit = "metres"
    options = {
        "camera": Option("stereo/centre", "camera folder inside each run"),
        "positions": Option("auto", "position log inside each run (auto = gps/ins.csv, then the others)"),
        "spacing": Option(0.0, "keep frames at least this many metres apart (0 = all)", low=0),
        "start": Option(0, "first kept frame", low=0),
        "length": Option(0, "kept frames from start (0 = to the end)", low=0),
        "max_gap": Option(
            1.0, "largest time gap (s) bridged when interpolating positions", low=1e-6, high=3600
        ),
        "bayer": Option(
            "gbrg", "Bayer pattern of the raw images (none = already colour)", choices=(*BAYER, "none")
        ),
        "strict": STRICT,
    }
    needs = (
        "a folder per run (e.g. 2014-12-09-13-21-02/) with stereo/centre/<timestamp>.png images "
        "and gps/ins.csv, as the RobotCar downloads extract"
    )
    root_folder = "oxford_robotcar"

    def run_folder(self, name: str) -> Path:
        return self.root / PRESETS.get(name, name)

    def check_traverse_name(self, name: str) -> None:
        if name in PRESETS:
            return
        if name and "/" not in name and name not in (".", "..") and (self.root / name).is_dir():
            return
        from vprbench.api import did_you_mean

        runs = sorted(p.name for p in self.root.iterdir() if p.is_dir())
        raise UserError(
            f"dataset {self.name!r} has no traverse {name!r}{did_you_mean(name, [*PRESETS, *runs])}; "
            "choose a preset "
            f"({', '.join(PRESETS)}) or a run folder of {self.root}: {', '.join(runs) or '(none)'}"
        )

    def traverse(self, name: str) -> Traverse:
        self.check_traverse_name(name)
        run = self.run_folder(name)
        if not run.is_dir():
            raise UserError(
                f"oxford-robotcar: traverse {name!r} is run {run.name}, not found under {self.root}; "
                f"extract that run there ({self.needs}) or name a run folder you have"
            )
        full = self._full_traverse(name, run)
        keep = distance_subsample(full.positions, self.config["spacing"])
        start, length = self.config["start"], self.config["length"]
        if start >= len(keep):
            raise UserError(
                f"oxford-robotcar {name}: start={start}, but only {len(keep)} frames are kept "
                f"(spacing={self.config['spacing']:g} m); choose a smaller start"
            )
        keep = keep[start : start + length] if length else keep[start:]
        return full.subset(keep, name=name)

    def _full_traverse(self, name: str, run: Path) -> Traverse:
        from vprbench.datasets._common import list_image_tree

        files = list_image_tree(
            run / self.config["camera"],
            role=f"oxford-robotcar {name} images",
            strict=self.config["strict"],
            recursive=False,
        )
        stamps = image_timestamps(files)
        log = self._position_file(run)
        times, metres = read_position_log(log, self.setup_grid())
        positions = interpolate_positions(times, metres, stamps, self.config["max_gap"], str(log))
        pattern = self.config["bayer"]
        loader = source_key = None
        if pattern != "none":
            paths = [str(p) for p in files]
            loader = lambda i, _p=paths: demosaic(read_image(_p[i]), pattern)  # noqa: E731
            source_key = _files_key(paths, f"bayer={pattern}")
        return Traverse(
            name=name,
            frames=[str(p) for p in files],
            loader=loader,
            positions=positions,
            timestamps=stamps / 1e6,
            source_key=source_key,
        )

    def _position_file(self, run: Path) -> Path:
        choice = self.config["positions"]
        candidates = POSITION_FILES if choice == "auto" else (choice,)
        for rel in candidates:
            if (run / rel).is_file():
                return run / rel
        raise UserError(
            f"oxford-robotcar: run {run.name} has no position log ({' or '.join(candidates)}); "
            "download the run's GPS/INS archive into it"
        )

    @classmethod
    def example(cls, workdir: Path) -> dict[str, Any]:
        """Two runs of 10 grey frames 2 m apart along a street, each with a 10 Hz gps/ins.csv."""
        root = workdir / "oxford_robotcar"
        write_example_run(root / PRESETS["overcast"], 1418131262_000000, offset_m=0.0, variant=0)
        write_example_run(root / PRESETS["night"], 1418234500_000000, offset_m=1.0, variant=1)
        return {"root": root}


def image_timestamps(files: list[Path]) -> np.ndarray:
    """UNIX microseconds from ``<timestamp>.png`` file names (int64)."""
    bad = [p.name for p in files if not p.stem.isdigit()]
    if bad:
        raise UserError(
            f"oxford-robotcar: image {bad[0]!r} is not named <timestamp>.png (UNIX microseconds), "
            f"as RobotCar's are ({len(bad)} such file(s)); remove or rename them"
        )
    return np.array([int(p.stem) for p in files], dtype=np.int64)


def read_position_log(path: Path, grid) -> tuple[np.ndarray, np.ndarray]:
    """(times in microseconds, N x 2 easting/northing metres), sorted, rows with missing cells dropped."""
    from vprbench.datasets._common import read_csv_rows

    every = read_csv_rows(path)
    header = [h.strip().lower() for h in (every[0] if every else [])]
    rows = every[1:]
    cols = {
        name: header.index(name)
        for name in ("timestamp", "easting", "northing", "latitude", "longitude")
        if name in header
    }
    metric = "easting" in cols and "northing" in cols
    if "timestamp" not in cols or not (metric or ("latitude" in cols and "longitude" in cols)):
        raise UserError(
            f"{path}: expected a header with timestamp and easting,northing or "
            f"latitude,longitude; got {','.join(header) or 'nothing'}"
        )
    wanted = [cols["timestamp"]] + (
        [cols["easting"], cols["northing"]] if metric else [cols["latitude"], cols["longitude"]]
    )
    values = np.full((len(rows), 3), np.nan)
    for i, row in enumerate(rows):
        try:
            values[i] = [float(row[c]) for c in wanted]
        except (ValueError, IndexError):
            pass  # a missing row: the gap check decides whether an image needs it
    values = values[np.isfinite(values).all(axis=1)]
    if len(values) < 2:
        raise UserError(f"{path}: fewer than two usable rows of timestamp and position; is the log complete?")
    values = values[np.argsort(values[:, 0], kind="stable")]
    metres = values[:, 1:] if metric else grid.to_metres(values[:, 1], values[:, 2], str(path))
    return values[:, 0].astype(np.int64), np.asarray(metres, dtype=np.float64)


def interpolate_positions(
    times: np.ndarray, metres: np.ndarray, stamps: np.ndarray, max_gap_s: float, where: str
) -> np.ndarray:
    """Positions at ``stamps`` by linear interpolation; refuses stamps outside or in gaps of the log."""
    outside = (stamps < times[0]) | (stamps > times[-1])
    if outside.any():
        first = int(stamps[outside][0])
        raise UserError(
            f"{where}: {int(outside.sum())} image(s) lie outside the log's time span "
            f"{times[0]}..{times[-1]} (first: {first}); use the log of this run or remove "
            "those images"
        )
    hi = np.clip(np.searchsorted(times, stamps, side="left"), 1, len(times) - 1)
    gap = (times[hi] - times[hi - 1]) / 1e6
    exact = times[hi - 1] == stamps
    bad = (gap > max_gap_s) & ~exact & (times[hi] != stamps)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise UserError(
            f"{where}: rows are missing around image {int(stamps[i])}: the log has a "
            f"{gap[i]:.2f} s gap there ({int(bad.sum())} image(s) in gaps over "
            f"max_gap={max_gap_s:g} s); use a complete log or raise max_gap"
        )
    t = stamps.astype(np.float64)
    return np.stack([np.interp(t, times.astype(np.float64), metres[:, k]) for k in (0, 1)], axis=1)


def distance_subsample(positions: np.ndarray, spacing: float) -> np.ndarray:
    """Indices that keep a frame each time ``spacing`` metres have been travelled since the last one."""
    n = len(positions)
    if spacing <= 0 or n == 0:
        return np.arange(n)
    travelled = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(positions, axis=0), axis=1))]
    keep = [0]
    while True:
        j = int(np.searchsorted(travelled, travelled[keep[-1]] + spacing, side="left"))
        if j >= n:
            break
        keep.append(j)
    return np.asarray(keep, dtype=np.int64)


def demosaic(image: np.ndarray, pattern: str) -> np.ndarray:
    """A single-channel Bayer mosaic to BGR; colour images pass through."""
    import cv2

    if image.ndim == 3:
        return image
    return cv2.cvtColor(image, getattr(cv2, BAYER[pattern]))


def _files_key(paths: list[str], extra: str) -> str:
    digest = hashlib.sha1(extra.encode())
    for path in paths:
        st = os.stat(path)
        digest.update(f"{os.path.abspath(path)}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
    return f"oxford:{digest.hexdigest()}"


def write_example_run(run: Path, t0_us: int, offset_m: float, variant: int, n: int = 10) -> None:
    """A tiny RobotCar run: ``n`` grey frames 0.25 s (2 m) apart and a 10 Hz position log around them."""
    from vprbench.datasets._common import write_images

    stamps = t0_us + np.arange(n) * 250_000
    write_images(run / "stereo" / "centre", [f"{t}.png" for t in stamps], variant=variant, grey=True)
    log_t = np.arange(t0_us - 500_000, stamps[-1] + 500_001, 100_000)
    east = 620000.0 + 8.0 * (log_t - t0_us) / 1e6 + offset_m
    north = np.full(log_t.shape, 5734890.0)
    (run / "gps").mkdir(parents=True, exist_ok=True)
    with open(run / "gps" / "ins.csv", "w", newline="") as fh:
        out = csv.writer(fh)
        out.writerow(["timestamp", "ins_status", "northing", "easting", "utm_zone"])
        out.writerows(
            [int(t), "INS_SOLUTION_GOOD", f"{no:.3f}", f"{e:.3f}", "30U"]
            for t, e, no in zip(log_t, east, north)
        )
