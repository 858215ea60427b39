"""Nordland: NRK's four-season railway footage, aligned by frame index."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from vprbench.api import Dataset, GroundTruth, Option, Traverse, UserError, register_dataset
from vprbench.datasets._common import STRICT

EMBEDDED = Path(__file__).resolve().parent / "data" / "nordland100"
SEASONS = ("spring", "summer", "fall", "winter")


@register_dataset
class Nordland100(Dataset):
    """FlyNet's Nordland-Subset-100, embedded in the package (NRK, CC BY 3.0).

    100 consecutive frames of the summer, fall and winter traverses, aligned by index, stored at
    256x144 (see ``data/nordland100/ATTRIBUTION.md`` for what was changed). The default pair is
    summer (reference) to winter (query), FlyNet's hardest. The default tolerance is 2 frames:
    the paper's 20 frames is for 1 000 places sampled along the full route, far more than the
    neighbourhood of these closely spaced frames.
    """

    name = "nordland-100"
    layout = (
        "embedded: FlyNet's 100-frame subset, summer, fall, winter (NRK, CC BY 3.0; "
        "`vprbench/datasets/data/nordland100/ATTRIBUTION.md`)"
    )
    list_order = 10
    summary = "embedded: FlyNet's 100-frame Nordland subset (summer, fall, winter)"
    traverses = ("summer", "fall", "winter")
    default_reference = "summer"
    default_query = "winter"
    default_tolerance = 2
    needs = "nothing (embedded in the package)"

    def traverse(self, name: str) -> Traverse:
        self.check_traverse_name(name)
        return Traverse.from_folder(EMBEDDED / name, name=name, role=name)


@register_dataset
class Nordland(Dataset):
    """The full Nordland dataset: four season folders of frames aligned by index.

    Layout: ``ROOT/{spring,summer,fall,winter}/`` each holding the same number of frames, sorted
    naturally (``2.png`` before ``10.png``); frame i of every season shows the same place. Only the
    two seasons of a run must be present.

    Defaults follow the FlyNet paper: summer is the reference, winter the query (fall and spring
    are the other test traverses), a match is correct within 20 frames, and a run uses 1 000
    places (``length=1000`` from ``start=0``, every frame: ``step=1``). Choose a section with
    ``--set start=S``, a 1-in-k subsample with ``--set step=k``, and ``--set length=0`` for every
    frame to the end. The tolerance counts frames of the full traverse (the folders' frames), not
    of the selection, so it means the same stretch of track whatever ``step`` is: with ``step=10``
    a 20-frame tolerance accepts the two neighbouring places on each side. Selected frames keep
    their frame numbers (``original_index``), which the run output reports.

    ``strict=true`` refuses folders with non-image files instead of skipping them with a warning.
    """

    name = "nordland"
    layout = (
        "`ROOT/{spring,summer,fall,winter}/`, index-aligned, natural sort; `--set start=S --set length=N "
        "--set step=k` (`length=0` = all; default the first 1 000 places, the paper's size)"
    )
    truth_note = "±20 frames of the full traverse (the paper's)"
    list_order = 40
    summary = "full Nordland: spring/summer/fall/winter, index-aligned, paper protocol by default"
    traverses = SEASONS
    default_reference = "summer"
    default_query = "winter"
    default_tolerance = 20
    options = {
        "start": Option(0, "first frame used", low=0),
        "length": Option(1000, "frames used from start (0 = to the end)", low=0),
        "step": Option(1, "use every step-th frame", low=1),
        "strict": STRICT,
    }
    needs = (
        "season folders spring/, summer/, fall/, winter/ (at least the two compared), each "
        "with the same number of index-aligned frames"
    )
    root_folder = "nordland"

    @property
    def full_lengths(self) -> dict[str, int]:
        """Frame count of each traverse read so far, before start/length/step (to check alignment)."""
        return self.__dict__.setdefault("_full_lengths", {})

    def selection(self, n_frames: int) -> np.ndarray:
        """Frame numbers chosen by start/length/step from a traverse of ``n_frames``."""
        start, length, step = self.config["start"], self.config["length"], self.config["step"]
        if start >= n_frames:
            raise UserError(
                f"nordland: start={start}, but the traverses have {n_frames} frames "
                f"(0..{n_frames - 1}); choose a smaller start"
            )
        if length == 0:
            return np.arange(start, n_frames, step)
        last = start + (length - 1) * step
        if last >= n_frames:
            raise UserError(
                f"nordland: {length} places from frame {start} every {step} need frame {last}, but the "
                f"traverses have {n_frames} frames; lower length, start or step (length=0: to the end)"
            )
        return np.arange(start, last + 1, step)

    def traverse(self, name: str) -> Traverse:
        self.check_traverse_name(name)
        folder = self.root / name
        if not folder.is_dir():
            present = [s for s in SEASONS if (self.root / s).is_dir()]
            raise UserError(
                f"nordland: no folder {name}/ under {self.root} (found: "
                f"{', '.join(present) or 'none'}); {self.needs}"
            )
        full = Traverse.from_folder(folder, name=name, role=f"nordland {name}", strict=self.config["strict"])
        self.full_lengths[name] = len(full)
        return full.subset(self.selection(len(full)), name=name)

    def ground_truth(self, reference: Traverse, query: Traverse, tolerance: float) -> GroundTruth:
        lengths = {n: self.full_lengths[n] for n in (reference.name, query.name) if n in self.full_lengths}
        if len(set(lengths.values())) > 1:
            detail = ", ".join(f"{n}/ has {k}" for n, k in lengths.items())
            raise UserError(
                f"nordland: seasons must be index-aligned with equal frame counts, but {detail}; "
                "give the complete season folders"
            )
        return super().ground_truth(reference, query, tolerance)

    @classmethod
    def example(cls, workdir: Path) -> dict[str, Any]:
        """Four season folders of 14 tiny frames; 6 places from frame 2, every second frame."""
        from vprbench.datasets._common import write_images

        root = workdir / "nordland"
        for k, season in enumerate(SEASONS):
            write_images(root / season, [f"{i}.png" for i in range(14)], variant=k % 2)
        return {"root": root, "start": 2, "length": 6, "step": 2}
