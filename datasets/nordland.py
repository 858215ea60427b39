"""Nordland: NRK's four-season railway footage, aligned by frame index."""

from __future__ import annotations

from pathlib import Path

from vprbench.dataset import Dataset
from vprbench.registry import register_dataset
from vprbench.traverse import Traverse

EMBEDDED = Path(__file__).resolve().parent / "data" / "nordland100"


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
    summary = "embedded: FlyNet's 100-frame Nordland subset (summer, fall, winter)"
    traverses = ("summer", "fall", "winter")
    default_reference = "summer"
    default_query = "winter"
    default_tolerance = 2
    needs = "nothing (embedded in the package)"

    def traverse(self, name: str) -> Traverse:
        self.check_traverse_name(name)
        return Traverse.from_folder(EMBEDDED / name, name=name, role=name)
