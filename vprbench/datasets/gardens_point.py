"""Gardens Point Walking: one campus route walked three times, aligned by index."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vprbench.api import Dataset, Traverse, register_dataset


@register_dataset
class GardensPoint(Dataset):
    """Gardens Point Walking (QUT): day_left, day_right, night_right, 200 frames each.

    ``ImageNNN.jpg`` shows the same place in every folder. Default pair: day_right (reference)
    to night_right (query), condition change only, as VPR_Tutorial; tolerance 2 frames as in
    VPR-Bench's ground truth. The night traverse is 640x360 and the day ones 960x540: every method
    resizes frames itself, so the sizes need not match.
    """

    name = "gardens-point"
    layout = "`ROOT/{day_left,day_right,night_right}/ImageNNN.jpg`"
    list_order = 30
    summary = "Gardens Point Walking (local copy): day_left, day_right, night_right"
    traverses = ("day_left", "day_right", "night_right")
    default_reference = "day_right"
    default_query = "night_right"
    default_tolerance = 2
    needs = "a folder with day_left/, day_right/, night_right/ of ImageNNN.jpg frames"
    root_folder = "gardens_point_walking"

    @classmethod
    def example(cls, workdir: Path) -> dict:
        """Three folders of six tiny frames in the Gardens Point layout (for conformance tests)."""
        import cv2

        rng = np.random.default_rng(0)
        base = [rng.integers(0, 256, (27, 48, 3), dtype=np.uint8) for _ in range(6)]
        for name in cls.traverses:
            folder = workdir / name
            folder.mkdir(parents=True, exist_ok=True)
            for i, image in enumerate(base):
                cv2.imwrite(str(folder / f"Image{i:03d}.jpg"), image)
        return {"root": workdir}

    def traverse(self, name: str) -> Traverse:
        self.check_traverse_name(name)
        return Traverse.from_folder(self.root / name, name=name, role=name)
