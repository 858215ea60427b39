"""Build the embedded Nordland sample (datasets/data/nordland100) from FlyNet's Nordland-Subset-100.

Usage: python scripts/make_embedded_nordland.py ../shared/data/nordland_subset_100

Each frame is resized with area interpolation to 256x144 and saved as JPEG (quality 90), which
keeps the three seasons under 5 MB inside the package. File names are unchanged.
"""

import sys
from pathlib import Path

import cv2

SIZE = (256, 144)
QUALITY = 90


def main(source: str) -> None:
    out_root = Path(__file__).resolve().parents[1] / "vprbench" / "datasets" / "data" / "nordland100"
    total = 0
    for season in ("summer", "fall", "winter"):
        out = out_root / season
        out.mkdir(parents=True, exist_ok=True)
        for i in range(100):
            image = cv2.imread(str(Path(source) / season / f"{i}.png"), cv2.IMREAD_COLOR)
            if image is None:
                raise SystemExit(f"missing {season}/{i}.png under {source}")
            small = cv2.resize(image, SIZE, interpolation=cv2.INTER_AREA)
            path = out / f"{i}.jpg"
            cv2.imwrite(str(path), small, [cv2.IMWRITE_JPEG_QUALITY, QUALITY])
            total += path.stat().st_size
    print(f"wrote {out_root} ({total / 1e6:.2f} MB)")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "../shared/data/nordland_subset_100")
