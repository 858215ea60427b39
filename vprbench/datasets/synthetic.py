"""A procedural, seeded route of any length, and a query drive of it under appearance change."""

from __future__ import annotations

import functools

import numpy as np

from vprbench.api import Dataset, Option, Traverse, register_dataset
from vprbench.datasets._common import ReferenceQuery

#: low-resolution world columns per metre of route; a frame sees ``VIEW`` columns
COLS_PER_M = 4
VIEW = 40
WORLD_ROWS = 20
KINDS = ("frames", "descriptors")
#: part of the cache key: bump when rendering changes, so cached frames of older renders are not reused
RENDER_VERSION = 2


@register_dataset
class Synthetic(ReferenceQuery, Dataset):
    """A synthetic route: ``n`` reference places one metre apart, and a query drive of the same route.

    The world is a seeded low-resolution strip (smooth value noise plus blocky "buildings" and
    vertical "poles"); a frame is a crop of it centred on the camera's position, upsampled to
    ``width`` x ``height``. The query drives the route at a speed that varies smoothly within
    ``1 +- speed_jitter`` (so it has ``n`` frames but not one per metre), is shifted sideways by up
    to ``shift`` world columns, and sees a changed world (a second texture over everything,
    re-painted buildings, parked cars) through a changed camera (darker, lower contrast, a gamma
    curve, slowly varying illumination, blur and pixel noise), all scaled by ``change`` (0 = none;
    the default 1.6 leaves single-frame ``sad`` at recall@1 of about 0.54 on 500 places).

    Positions are metres along the route, so the ground truth is a distance tolerance (default
    2 m). Frames are rendered on demand: ``--set n=20000`` costs no memory until a method decodes.

    ``kind=descriptors`` renders nothing: ``dim``-wide descriptors are made directly for ``n``
    references (1 m apart, up to 10^8) and ``queries`` queries (0 = n) spread evenly over the route,
    the queries seen through ``descriptor_noise`` (default 3: recall@1 about 0.73 on 20 000 x 2 000);
    see :mod:`vprbench.datasets.synthetic_descriptors`. Match them with ``--method
    external-descriptors``.
    """

    name = "synthetic"
    layout = (
        "procedural and seeded, any length (`--set n=20000`; `seed`, `change`, `speed_jitter`, `shift`, "
        "`noise`)"
    )
    truth_note = "2 m along the route"
    list_order = 20
    summary = "procedural seeded route of any length with an appearance-changed query"
    default_tolerance = 2.0
    tolerance_unit = "metres"
    options = {
        "n": Option(200, "places on the route (1 m apart; up to 10^6 with kind=frames)", low=2, high=10**8),
        "seed": Option(
            0, "seed of the world, the query's speed and its changes (--seed sets it)", low=0, high=2**32 - 1
        ),
        "width": Option(128, "frame width in pixels", low=8, high=2048),
        "height": Option(64, "frame height in pixels", low=8, high=2048),
        "speed_jitter": Option(0.2, "relative variation of the query's speed", low=0, high=0.99),
        "shift": Option(2.0, "largest lateral shift of the query camera (world columns)", low=0, high=64),
        "change": Option(1.6, "strength of the query world's changes (0 = none)", low=0, high=100),
        "noise": Option(10.0, "grey-level noise of the query camera (std)", low=0, high=255),
        "kind": Option("frames", "frames (rendered) or descriptors (made directly)", choices=KINDS),
        "dim": Option(256, "kind=descriptors: descriptor width", low=1, high=65536),
        "descriptor_noise": Option(3.0, "kind=descriptors: query noise (std per dimension)", low=0, high=1e3),
        "queries": Option(0, "kind=descriptors: number of queries (0 = n)", low=0, high=10**8),
    }

    def check_config(self) -> None:
        from vprbench.api import UserError

        c = self.config
        if c["kind"] == "frames" and c["n"] > 1_000_000:
            raise UserError(
                f"dataset 'synthetic': n={c['n']} frames is more than the 1 000 000 it renders; "
                "use --set kind=descriptors for larger pairs"
            )
        if c["kind"] == "frames" and c["queries"]:
            raise UserError("dataset 'synthetic': option 'queries' needs --set kind=descriptors")

    @classmethod
    def example(cls, workdir) -> dict:
        return {"n": 40}

    @functools.cached_property
    def world(self) -> np.ndarray:
        return make_world(self.config["n"], self.config["seed"])

    @functools.cached_property
    def query_world(self) -> np.ndarray:
        return change_world(self.world, self.config["seed"], self.config["change"])

    def positions(self, name: str) -> np.ndarray:
        """Camera positions along the route in metres (x) with the lateral shift (y, world columns)."""
        n, seed = self.config["n"], self.config["seed"]
        if name == "reference":
            return np.stack([np.arange(n, dtype=np.float64), np.zeros(n)], axis=1)
        rng = np.random.default_rng([seed, 1])
        speed = 1.0 + self.config["speed_jitter"] * smooth_noise(rng, n, period=25)
        along = np.concatenate([[0.0], np.cumsum(speed[:-1])])
        along *= (n - 1) / along[-1]  # same start and end as the reference
        lateral = self.config["shift"] * smooth_noise(rng, n, period=40)
        return np.stack([along, lateral], axis=1)

    def traverse(self, name: str) -> Traverse:
        self.check_traverse_name(name)
        if self.config["kind"] == "descriptors":
            return self.descriptor_traverse(name)
        pos = self.positions(name)
        c = self.config
        key = f"{self.label}/render-v{RENDER_VERSION}/{name}"
        if name == "reference":
            loader = lambda i: render(self.world, pos[i, 0], pos[i, 1], c["width"], c["height"])  # noqa: E731
        else:
            rng = np.random.default_rng([c["seed"], 2])
            light = 1.0 + 0.25 * c["change"] * smooth_noise(rng, c["n"], period=60)

            def loader(i: int) -> np.ndarray:
                frame = render(self.query_world, pos[i, 0], pos[i, 1], c["width"], c["height"])
                return change_appearance(frame, light[i], c["change"], c["noise"], seed=(c["seed"], 3, i))

        frames = [f"{key}/{i}" for i in range(c["n"])]
        return Traverse(
            name=name,
            frames=frames,
            loader=loader,
            positions=np.stack([pos[:, 0], np.zeros(len(pos))], axis=1),
            source_key=key,
        )

    def descriptor_traverse(self, name: str) -> Traverse:
        """Descriptors made directly (:mod:`datasets.synthetic_descriptors`), no frames."""
        from vprbench.datasets.descriptors import no_images
        from vprbench.datasets.synthetic_descriptors import make_descriptors, query_positions

        c = self.config
        n = c["n"] if name == "reference" else (c["queries"] or c["n"])
        along = (
            np.arange(n, dtype=np.float64) if name == "reference" else query_positions(c["n"], n, c["seed"])
        )
        noise = c["descriptor_noise"] * (0.1 if name == "reference" else 1.0)
        made: list[np.ndarray] = []

        def descriptors() -> np.ndarray:  # made on first use, once per traverse
            if not made:
                made.append(make_descriptors(along, c["dim"], noise, c["seed"], int(name == "query")))
            return made[0]

        return Traverse(
            name=name,
            frames=[f"{name}/{i}" for i in range(n)],
            loader=no_images,
            positions=np.stack([along, np.zeros(n)], axis=1),
            source_key=f"{self.label}/descriptors/{name}",
            descriptors=descriptors,
        )


def smooth_noise(rng: np.random.Generator, n: int, period: int) -> np.ndarray:
    """Noise in [-1, 1] that varies smoothly over about ``period`` samples."""
    knots = rng.uniform(-1, 1, size=n // period + 3)
    x = np.arange(n) / period
    return np.interp(x, np.arange(knots.size), knots)


def make_world(n_places: int, seed: int) -> np.ndarray:
    """The low-resolution world strip (WORLD_ROWS x columns), uint8."""
    rng = np.random.default_rng([seed, 0])
    cols = n_places * COLS_PER_M + VIEW + 8
    world = np.zeros((WORLD_ROWS, cols), dtype=np.float32)
    # smooth value noise at two scales
    for scale, amp in ((16, 70.0), (4, 35.0)):
        coarse = rng.uniform(-1, 1, size=(WORLD_ROWS // 4 + 2, cols // scale + 2)).astype(np.float32)
        along = np.stack([np.interp(np.arange(cols) / scale, np.arange(coarse.shape[1]), r) for r in coarse])
        world += amp * _upsample_rows(along, np.arange(WORLD_ROWS) / 4.0)
    # buildings: blocks of constant brightness standing on the ground line
    n_blocks = max(1, cols // 12)
    starts = rng.integers(0, cols, n_blocks)
    widths = rng.integers(3, 14, n_blocks)
    tops = rng.integers(2, WORLD_ROWS // 2 + 3, n_blocks)
    levels = rng.uniform(-90, 90, n_blocks)
    for s, w, t, v in zip(starts, widths, tops, levels):
        world[t : WORLD_ROWS - 4, s : s + w] += v
    # poles
    for s in rng.integers(0, cols, max(1, cols // 30)):
        world[1 : WORLD_ROWS - 3, s] -= 100
    world[WORLD_ROWS - 4 :, :] = world[WORLD_ROWS - 4 :, :] * 0.3 + 60  # road
    world += 128
    return np.clip(world, 0, 255).astype(np.uint8)


def change_world(world: np.ndarray, seed: int, change: float) -> np.ndarray:
    """The world as the query sees it: a "season" later, scaled by ``change``.

    Local changes that patch normalisation cannot undo: a second noise field over everything
    (foliage, snow), a third of the buildings re-painted, and parked "cars" by the road.
    """
    rng = np.random.default_rng([seed, 4])
    rows, cols = world.shape
    out = world.astype(np.float32)
    coarse = rng.uniform(-1, 1, size=(rows // 4 + 2, cols // 6 + 2)).astype(np.float32)
    along = np.stack([np.interp(np.arange(cols) / 6, np.arange(coarse.shape[1]), r) for r in coarse])
    out += change * 55.0 * _upsample_rows(along, np.arange(rows) / 4.0)
    n_blocks = max(1, cols // 30)
    for s, w, t, v in zip(
        rng.integers(0, cols, n_blocks),
        rng.integers(4, 16, n_blocks),
        rng.integers(2, rows // 2 + 3, n_blocks),
        rng.uniform(-80, 80, n_blocks),
    ):
        out[t : rows - 4, s : s + w] += change * v
    n_cars = max(1, cols // 40)
    for s, w, v in zip(
        rng.integers(0, cols, n_cars), rng.integers(4, 9, n_cars), rng.uniform(-90, 90, n_cars)
    ):
        out[rows - 7 : rows - 3, s : s + w] = 128 + change * v
    return np.clip(out, 0, 255).astype(np.uint8)


def _upsample_rows(grid: np.ndarray, rows: np.ndarray) -> np.ndarray:
    out = np.empty((rows.size, grid.shape[1]), dtype=np.float32)
    for j, y in enumerate(rows):
        lo = int(np.floor(y))
        hi = min(lo + 1, grid.shape[0] - 1)
        out[j] = grid[lo] * (1 - (y - lo)) + grid[hi] * (y - lo)
    return out


def render(world: np.ndarray, along_m: float, lateral: float, width: int, height: int) -> np.ndarray:
    """The frame seen at ``along_m`` metres with a sideways offset, upsampled to width x height."""
    import cv2

    x0 = along_m * COLS_PER_M + 4 + lateral
    # sub-pixel crop of the view window, then upsample
    matrix = np.array([[1.0, 0.0, -x0], [0.0, 1.0, 0.0]], dtype=np.float32)
    crop = cv2.warpAffine(
        world, matrix, (VIEW, WORLD_ROWS), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT
    )
    return cv2.resize(crop, (width, height), interpolation=cv2.INTER_CUBIC)


def change_appearance(
    frame: np.ndarray, light: float, change: float, noise: float, seed: tuple
) -> np.ndarray:
    """Night-like change: darker, less contrast, gamma, blur and noise (0 = no change).

    The steps before the blur act on each grey level alone, so a uint8 grey frame looks them up in a
    table of its 256 levels (:func:`_tone_levels`: the same operations on the same values, the same
    bits); the noise is the generator's standard normals scaled, the stream ``normal(0, noise)`` draws.
    """
    import cv2

    if frame.dtype == np.uint8 and frame.ndim == 2:
        img = cv2.LUT(frame, _tone_levels(change) * light * (1.0 - 0.3 * change))
    else:
        img = _tone(frame, change) * light * (1.0 - 0.3 * change)
    if change > 0:
        img = cv2.GaussianBlur(img, (0, 0), sigmaX=0.5 + 1.0 * change)
    rng = np.random.default_rng(list(seed))
    grain = rng.standard_normal(img.shape)
    grain *= noise
    img = img * 255.0
    img += grain
    return np.clip(img, 0, 255, out=img).astype(np.uint8)


def _tone(frame: np.ndarray, change: float) -> np.ndarray:
    """Gamma and contrast of :func:`change_appearance`, float32 in [0, 1] (before the light)."""
    img = frame.astype(np.float32) / 255.0
    gamma = 1.0 + 0.8 * change
    img = img**gamma
    return 0.5 + (img - 0.5) * (1.0 - 0.35 * change)


@functools.lru_cache(maxsize=16)
def _tone_levels(change: float) -> np.ndarray:
    """:func:`_tone` of the 256 grey levels (read-only)."""
    out = _tone(np.arange(256, dtype=np.uint8), change)
    out.setflags(write=False)
    return out
