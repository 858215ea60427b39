"""Dataset formats on fixtures built in tmp folders: layouts, ground truth, bad input, the image cache."""

from __future__ import annotations

import csv
import json
import os
import warnings
from pathlib import Path

import numpy as np
import pytest
from helpers import METRICS

from vprbench.algorithms.resize import Preprocess
from vprbench.api.method import MatchResult
from vprbench.core.errors import UserError
from vprbench.core.registry import dataset_class, get_dataset
from vprbench.data.dataset import folder_pair
from vprbench.data.images import load_traverse
from vprbench.datasets._common import latlon_to_utm, utm_zone, write_images
from vprbench.datasets.oxford import PRESETS, distance_subsample
from vprbench.datasets.vprbench_format import write_vprbench_ground_truth
from vprbench.groundtruth.groundtruth import GroundTruth
from vprbench.results.evaluate import evaluate
from vprbench.run.runner import run_method

MINE = ("nordland", "oxford-robotcar", "vprbench-format", "vpr-tutorial-format", "utm-folders", "folders")


def example(name: str, tmp_path: Path, **over):
    cls = dataset_class(name)
    kwargs = cls.example(tmp_path)
    return cls(**{**kwargs, **over}), Path(kwargs["root"])


def result_from_best(best, n_ref, confidence=None) -> MatchResult:
    best = np.asarray(best)
    conf = np.linspace(1.0, 0.5, len(best)) if confidence is None else np.asarray(confidence, float)
    return MatchResult(best=best, confidence=conf)


# ---- geodesy ---------------------------------------------------------------------------------------


def test_latlon_to_utm_known_points():
    # central meridian: easting 500 km; northing = k0 x meridian arc (4 984 944.378 m to 45 deg)
    np.testing.assert_allclose(latlon_to_utm(45.0, -75.0, 18), [500000.0, 0.9996 * 4984944.378], atol=0.01)
    np.testing.assert_allclose(latlon_to_utm(0.0, 3.0, 31), [500000.0, 0.0], atol=1e-6)
    assert utm_zone(-1.2577) == 30 and utm_zone(3.0) == 31 and utm_zone(179.9) == 60
    # 1 km east of Oxford: the grid distance matches the great-circle distance to 0.1 %
    pts = latlon_to_utm(np.array([51.752, 51.752]), np.array([-1.2577, -1.2577 + 1000 / 69050.0]), 30)
    assert abs(np.linalg.norm(pts[1] - pts[0]) - 1000.0) < 2.0
    south = latlon_to_utm(-33.8688, 151.2093, 56, south=True)  # Sydney
    assert 330000 < south[0] < 340000 and 6250000 < south[1] < 6260000


# ---- list datasets / roots -------------------------------------------------------------------------


@pytest.mark.parametrize("name", MINE)
def test_describe_says_what_and_where(name):
    info = dataset_class(name).describe()
    assert info["needs"] and "$VPRBENCH_DATA/" in info["looks_in"]


@pytest.mark.parametrize("name", MINE)
def test_missing_root_explains_what_to_put_where(name, monkeypatch):
    monkeypatch.delenv("VPRBENCH_DATA", raising=False)
    cls = dataset_class(name)
    with pytest.raises(UserError, match="VPRBENCH_DATA") as info:
        cls().pair()
    assert cls.root_folder in str(info.value) and "--root" in str(info.value)


def test_vprbench_data_is_searched(tmp_path, monkeypatch):
    cls = dataset_class("utm-folders")
    kwargs = cls.example(tmp_path)
    monkeypatch.setenv("VPRBENCH_DATA", str(Path(kwargs["root"]).parent))
    (Path(kwargs["root"]).parent / "utm_folders").rename(Path(kwargs["root"]).parent / cls.root_folder)
    assert len(cls().pair().query) == 8


# ---- nordland --------------------------------------------------------------------------------------


def test_nordland_sections_subsamples_and_natural_sort(tmp_path):
    ds, root = example("nordland", tmp_path)
    pair = ds.pair()
    assert (pair.reference.name, pair.query.name) == ("summer", "winter")
    np.testing.assert_array_equal(pair.reference.original_index, [2, 4, 6, 8, 10, 12])
    assert [Path(f).name for f in pair.query.frames] == [
        "2.png",
        "4.png",
        "6.png",
        "8.png",
        "10.png",
        "12.png",
    ]
    # tolerance counts frames of the full traverse: 3 frames = the neighbouring place only at step 2
    gt = ds.pair(tolerance=3).ground_truth
    np.testing.assert_array_equal(gt.refs(2), [1, 2, 3])
    np.testing.assert_array_equal(ds.pair(tolerance=20).ground_truth.refs(0), np.arange(6))
    whole = get_dataset("nordland", root=root, length=0)
    assert (
        len(whole.traverse("spring")) == 14 and whole.pair().ground_truth.description == "frame tolerance 20"
    )


def test_nordland_defaults_are_the_paper_protocol_and_refuse_short_folders(tmp_path):
    cls = dataset_class("nordland")
    assert (cls.default_reference, cls.default_tolerance, cls.default_config["length"]) == (
        "summer",
        20,
        1000,
    )
    _, root = example("nordland", tmp_path)
    with pytest.raises(UserError, match="1000 places .* need frame 999.*length=0"):
        get_dataset("nordland", root=root).pair()
    with pytest.raises(UserError, match="start=20"):
        get_dataset("nordland", root=root, start=20, length=0).pair()
    with pytest.raises(UserError, match=r"'step' must be in \[1, inf\]"):
        get_dataset("nordland", root=root, step=0)


def test_nordland_unaligned_or_missing_seasons(tmp_path):
    _, root = example("nordland", tmp_path)
    (root / "winter" / "13.png").unlink()
    with pytest.raises(UserError, match="index-aligned.*summer/ has 14.*winter/ has 13"):
        get_dataset("nordland", root=root, length=0).pair()
    for f in (root / "spring").iterdir():
        f.unlink()
    (root / "spring").rmdir()
    with pytest.raises(UserError, match="no folder spring/.*found: summer, fall, winter"):
        get_dataset("nordland", root=root, length=4).pair("summer", "spring")


def test_nordland_paper_run_is_one_command(tmp_path, capsys):
    from helpers import run_cli

    _, root = example("nordland", tmp_path)
    code, out, err = run_cli(
        capsys,
        "run",
        "--method",
        "sad",
        "--dataset",
        "nordland",
        "--root",
        str(root),
        "--set",
        "length=5",
        "--set",
        "step=2",
        "--query",
        "fall",
        "--warmup",
        "0",
        "--output",
        str(tmp_path / "out"),
    )
    assert code == 0, err
    config = json.loads((tmp_path / "out" / "config.json").read_text())
    assert "length" in json.dumps(config) and (tmp_path / "out" / "metrics.json").is_file()


# ---- oxford robotcar -------------------------------------------------------------------------------


def test_oxford_presets_interpolation_and_distance_ground_truth(tmp_path):
    ds, root = example("oxford-robotcar", tmp_path)
    pair = ds.pair(tolerance=2.5)
    ref, qry = pair.reference, pair.query
    assert Path(ref.frames[0]).parent.parent.parent.name == PRESETS["overcast"]
    # frames every 0.25 s at 8 m/s: 2 m apart; the night run is 1 m further east
    np.testing.assert_allclose(np.diff(ref.positions[:, 0]), 2.0, atol=1e-6)
    np.testing.assert_allclose(qry.positions[:, 0] - ref.positions[:, 0], 1.0, atol=1e-6)
    np.testing.assert_array_equal(pair.ground_truth.refs(4), [4, 5])  # 1 m away each; 3 and 6 are 3 m
    assert ds.pair().ground_truth.description == "distance tolerance 50 m"
    assert (
        get_dataset("oxford-robotcar", root=root).pair("overcast", PRESETS["night"]).query.name
        == PRESETS["night"]
    )


def test_oxford_subsampling_by_travelled_distance(tmp_path):
    _, root = example("oxford-robotcar", tmp_path)
    trav = get_dataset("oxford-robotcar", root=root, spacing=5.0).traverse("overcast")
    np.testing.assert_array_equal(trav.original_index, [0, 3, 6, 9])  # 6 m travelled >= 5 m each time
    cut = get_dataset("oxford-robotcar", root=root, spacing=5.0, start=1, length=2).traverse("overcast")
    np.testing.assert_array_equal(cut.original_index, [3, 6])
    path = np.stack([np.r_[0, 1, 1.5, 4, 9, 9.5], np.zeros(6)], axis=1)
    np.testing.assert_array_equal(distance_subsample(path, 4.0), [0, 3, 4])
    np.testing.assert_array_equal(distance_subsample(path, 0.0), np.arange(6))


def test_oxford_lat_lon_log_is_converted_to_utm(tmp_path):
    _, root = example("oxford-robotcar", tmp_path)
    run = root / PRESETS["night"]
    times = [int(Path(f).stem) for f in sorted((run / "stereo" / "centre").iterdir())]
    (run / "gps" / "ins.csv").unlink()
    lat = 51.75 + np.arange(-1, len(times) + 1) * 1e-5
    stamps = [times[0] - 250_000] + times + [times[-1] + 250_000]
    with open(run / "gps" / "gps.csv", "w", newline="") as fh:
        out = csv.writer(fh)
        out.writerow(["timestamp", "num_satellites", "latitude", "longitude"])
        out.writerows([t, 9, f"{a:.9f}", "-1.25"] for t, a in zip(stamps, lat))
    trav = get_dataset("oxford-robotcar", root=root).traverse("night")
    np.testing.assert_allclose(
        trav.positions, latlon_to_utm(lat[1:-1], np.full(len(times), -1.25), 30), atol=1e-3
    )


def _rewrite_log(run: Path, keep) -> None:
    path = run / "gps" / "ins.csv"
    rows = list(csv.reader(open(path, newline="")))
    with open(path, "w", newline="") as fh:
        csv.writer(fh).writerows([rows[0]] + [r for i, r in enumerate(rows[1:]) if keep(i, r)])


def test_oxford_refuses_images_outside_the_log_or_in_gaps(tmp_path):
    _, root = example("oxford-robotcar", tmp_path)
    run = root / PRESETS["overcast"]
    _rewrite_log(run, lambda i, r: 10 <= i <= 40)  # rows every 0.1 s; drop 5 before and some after
    with pytest.raises(UserError, match="outside the log's time span"):
        get_dataset("oxford-robotcar", root=root).traverse("overcast")
    _, root = example("oxford-robotcar", tmp_path / "b")
    run = root / PRESETS["overcast"]
    _rewrite_log(run, lambda i, r: not 14 <= i <= 30)  # 1.7 s of rows missing
    with pytest.raises(UserError, match="rows are missing around image .* gap"):
        get_dataset("oxford-robotcar", root=root).traverse("overcast")
    assert len(get_dataset("oxford-robotcar", root=root, max_gap=2.0).traverse("overcast")) == 10
    _, root = example("oxford-robotcar", tmp_path / "c")
    run = root / PRESETS["overcast"]
    # empty cells and NaN positions count as missing rows
    _rewrite_log(
        run, lambda i, r: True if not 12 <= i <= 30 else r.__setitem__(3, "" if i % 2 else "nan") is None
    )
    with pytest.raises(UserError, match="rows are missing"):
        get_dataset("oxford-robotcar", root=root).traverse("overcast")


def test_oxford_bad_names_missing_runs_and_logs(tmp_path):
    _, root = example("oxford-robotcar", tmp_path)
    cam = root / PRESETS["night"] / "stereo" / "centre"
    write_images(cam, ["frame_a.png"])
    with pytest.raises(UserError, match="'frame_a.png' is not named <timestamp>.png"):
        get_dataset("oxford-robotcar", root=root).traverse("night")
    with pytest.raises(UserError, match="is run 2015-05-19-14-06-38, not found"):
        get_dataset("oxford-robotcar", root=root).traverse("day")
    (root / PRESETS["overcast"] / "gps" / "ins.csv").unlink()
    with pytest.raises(UserError, match="no position log"):
        get_dataset("oxford-robotcar", root=root).traverse("overcast")


def test_oxford_demosaics_raw_bayer_frames(tmp_path):
    _, root = example("oxford-robotcar", tmp_path)
    colour = get_dataset("oxford-robotcar", root=root).traverse("overcast")
    raw = get_dataset("oxford-robotcar", root=root, bayer="none").traverse("overcast")
    assert colour.load(0).ndim == 3 and raw.load(0).ndim == 2
    # GBRG: a red-only mosaic (red at odd rows, even columns) must come out red
    from vprbench.datasets.oxford import demosaic

    mosaic = np.zeros((8, 8), np.uint8)
    mosaic[1::2, 0::2] = 200
    b, g, r = demosaic(mosaic, "gbrg")[3:5, 3:5].reshape(-1, 3).mean(axis=0)
    assert r > 150 and b < 10 and g < 10


# ---- vprbench-format -------------------------------------------------------------------------------


def test_vprbench_format_drops_padding_with_a_warning(tmp_path):
    ds, root = example("vprbench-format", tmp_path)
    with pytest.warns(UserWarning, match="dropped 1 reference index"):
        gt = ds.pair().ground_truth
    with pytest.warns(UserWarning, match="--tolerance 3 is ignored"):
        assert np.array_equal(ds.pair(tolerance=3).ground_truth.indices, gt.indices)
    np.testing.assert_array_equal(gt.refs(0), [0, 1])
    np.testing.assert_array_equal(gt.refs(7), [6, 7])


def test_vprbench_format_and_ground_truth_route_agree(tmp_path):
    ds, root = example("vprbench-format", tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = run_method("sad", {}, ds.pair(), warmup=0)
    b = run_method(
        "sad",
        {},
        folder_pair(
            root / "ref", root / "query", ground_truth=root / "ground_truth_new.npy", clip_ground_truth=True
        ),
        warmup=0,
    )
    assert a.metrics == b.metrics


def test_vprbench_format_refuses_files_of_another_pair(tmp_path):
    ds, root = example("vprbench-format", tmp_path)
    write_vprbench_ground_truth(root / "ground_truth_new.npy", [[q] for q in range(8)] + [[3]])
    with pytest.raises(UserError, match="names query 8"):
        ds.pair()
    write_vprbench_ground_truth(root / "ground_truth_new.npy", [[q] for q in range(7)] + [[40, 41]])
    with pytest.raises(UserError, match="query 7 .* images that do not exist"):
        ds.pair()
    (root / "ground_truth_new.npy").unlink()
    with pytest.raises(UserError, match="no ground-truth file"):
        ds.pair()


class _RunsCode:
    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.mkdir, (self.marker,))


def test_vprbench_format_refuses_a_pickle_that_runs_code(tmp_path):
    ds, root = example("vprbench-format", tmp_path)
    marker = tmp_path / "pwned"
    rows = np.empty((1, 2), dtype=object)
    rows[0, 0], rows[0, 1] = 0, _RunsCode(str(marker))
    np.save(root / "ground_truth_new.npy", rows, allow_pickle=True)
    assert not marker.exists()
    with pytest.raises(UserError, match="refused ground-truth file"):
        ds.pair()
    assert not marker.exists()


@pytest.mark.slow
def test_vprbench_format_on_gardens_point_matches_the_cli_ground_truth_route(gardens, tmp_path, capsys):
    from helpers import run_cli

    root = tmp_path / "gp"
    root.mkdir()
    (root / "ref").symlink_to(gardens / "day_right")
    (root / "query").symlink_to(gardens / "night_right")
    (root / "ground_truth_new.npy").symlink_to(gardens / "vprbench_format" / "ground_truth_new.npy")
    code, _, err = run_cli(
        capsys,
        "run",
        "--method",
        "sad",
        "--dataset",
        "vprbench-format",
        "--root",
        str(root),
        "--warmup",
        "0",
        "--output",
        str(tmp_path / "a"),
    )
    assert code == 0, err
    assert "dropped 3 reference index(es)" in err  # rows 198 and 199 list 200 and 201
    code, _, err = run_cli(
        capsys,
        "run",
        "--method",
        "sad",
        "--reference",
        str(root / "ref"),
        "--query",
        str(root / "query"),
        "--ground-truth",
        str(root / "ground_truth_new.npy"),
        "--clip-ground-truth",
        "--warmup",
        "0",
        "--output",
        str(tmp_path / "b"),
    )
    assert code == 0, err
    a, b = (json.loads((tmp_path / d / "metrics.json").read_text()) for d in "ab")
    for key in METRICS:
        assert a[key] == b[key], key
    assert a["n_queries"] == 200


# ---- vpr-tutorial-format ---------------------------------------------------------------------------


def test_vpr_tutorial_hard_set_by_default(tmp_path):
    ds, root = example("vpr-tutorial-format", tmp_path)
    gt = ds.pair().ground_truth
    assert gt.ignore is None and [list(gt.refs(q)) for q in range(8)] == [[q] for q in range(8)]
    soft = get_dataset("vpr-tutorial-format", root=root, soft="correct").pair().ground_truth
    np.testing.assert_array_equal(soft.refs(4), [2, 3, 4, 5, 6])


def test_vpr_tutorial_soft_only_matches_leave_precision_alone(tmp_path):
    _, root = example("vpr-tutorial-format", tmp_path)
    gt = get_dataset("vpr-tutorial-format", root=root, soft="ignore").pair().ground_truth
    assert gt.ignore is not None
    # queries 0-3 exact, 4-5 one off (soft only), 6-7 far off (wrong); confidence descending
    best = [0, 1, 2, 3, 5, 6, 0, 1]
    metrics, curve, correct = evaluate(result_from_best(best, 8), gt)
    assert metrics["n_ignored"] == 2 and metrics["recall_at_1"] == 0.5
    assert curve.precision[-1] == pytest.approx(4 / 6)  # 4 TP, 2 FP: the soft-only two excluded
    assert curve.recall[-1] == 0.5  # still 8 queries in the denominator
    hard = get_dataset("vpr-tutorial-format", root=root).pair().ground_truth
    plain, curve_hard, _ = evaluate(result_from_best(best, 8), hard)
    assert curve_hard.precision[-1] == pytest.approx(4 / 8) and "n_ignored" not in plain
    assert plain["recall_at_100_precision"] == metrics["recall_at_100_precision"] == 0.5


def test_vpr_tutorial_npy_pair_named_folders_and_orientation(tmp_path):
    root = tmp_path / "stlucia"
    write_images(root / "100909_0845", [f"{i}.jpg" for i in range(6)])
    write_images(root / "180809_1545", [f"{i}.jpg" for i in range(4)], variant=1)
    hard = np.zeros((6, 4), bool)  # [db x q]
    hard[[0, 2, 4, 5], [0, 1, 2, 3]] = True
    np.save(root / "GThard.npy", hard)
    np.save(root / "GTsoft.npy", hard | np.roll(hard, 1, axis=0))
    ds = get_dataset("vpr-tutorial-format", root=root, soft="ignore")
    pair = ds.pair("100909_0845", "180809_1545")
    assert [list(pair.ground_truth.refs(q)) for q in range(4)] == [[0], [2], [4], [5]]
    np.save(root / "GThard.npy", hard.T)  # [q x db] is recognised by its shape
    assert list(ds.pair("100909_0845", "180809_1545").ground_truth.refs(1)) == [2]
    np.save(root / "GThard.npy", np.ones((5, 4)))
    with pytest.raises(UserError, match=r"shape \(5, 4\)"):
        ds.pair("100909_0845", "180809_1545")
    (root / "GTsoft.npy").unlink()
    with pytest.raises(UserError, match="needs GTsoft.npy"):
        ds.pair("100909_0845", "180809_1545")
    with pytest.raises(UserError, match="no traverse 'nope'.*100909_0845, 180809_1545"):
        ds.pair("nope", "180809_1545")
    with pytest.raises(UserError, match="'soft' must be one of"):
        get_dataset("vpr-tutorial-format", root=root, soft="maybe")


def test_ground_truth_ignore_must_match_its_shape():
    gt = GroundTruth.frame_tolerance(3, 3, 0)
    with pytest.raises(UserError, match="ignore set"):
        GroundTruth(gt.indptr, gt.indices, 3, "x", ignore=GroundTruth.frame_tolerance(4, 4, 0))


# ---- utm-folders -----------------------------------------------------------------------------------


def test_utm_folders_positions_and_25m_ground_truth(tmp_path):
    ds, root = example("utm-folders", tmp_path)
    pair = ds.pair()
    np.testing.assert_allclose(pair.reference.positions[1], [543266.0, 4178749.0])
    np.testing.assert_array_equal(pair.ground_truth.refs(3), [1, 2, 3, 4, 5])  # query 3 is 2 m past ref 3
    np.testing.assert_array_equal(ds.pair(tolerance=5).ground_truth.refs(3), [3])


def test_utm_folders_split_layout_subfolders_and_bad_names(tmp_path):
    root = tmp_path / "pitts"
    base = root / "images" / "test"
    write_images(base / "database" / "000", ["@10.0@20.0@17@T@@@@.jpg", "@10.0@20.0@17@T@@@@30@.jpg"])
    write_images(base / "database" / "001", ["@100.0@20.0@17@T@@@@.jpg"])
    write_images(base / "queries", ["@12.0@21.0@17@T@@@@.jpg"])
    pair = get_dataset("utm-folders", root=root).pair()
    assert len(pair.reference) == 3 and list(pair.ground_truth.refs(0)) == [0, 1]  # two views, one place
    write_images(base / "database" / "001", ["@10.0@20.0@17@T@@@@.jpg"])
    with pytest.raises(UserError, match="appears twice"):
        get_dataset("utm-folders", root=root).pair()
    (base / "database" / "001" / "@10.0@20.0@17@T@@@@.jpg").unlink()
    write_images(base / "queries", ["photo_12.jpg"])
    with pytest.raises(UserError, match="'photo_12.jpg' is not @UTM_east@UTM_north"):
        get_dataset("utm-folders", root=root).pair()
    (base / "queries" / "photo_12.jpg").unlink()
    write_images(base / "queries", ["@east@21.0@.jpg"])
    with pytest.raises(UserError, match="is not @UTM_east"):
        get_dataset("utm-folders", root=root).pair()
    (base / "queries" / "@east@21.0@.jpg").unlink()
    write_images(base / "queries", ["@nan@21.0@.jpg"])
    with pytest.raises(UserError, match="is not @UTM_east@UTM_north"):
        get_dataset("utm-folders", root=root).pair()


# ---- folders + positions CSV -----------------------------------------------------------------------


def test_folders_metres_and_lat_lon_share_one_grid(tmp_path):
    ds, root = example("folders", tmp_path)
    pair = ds.pair(tolerance=3)
    np.testing.assert_allclose(pair.query.positions, pair.reference.positions, atol=0.01)
    np.testing.assert_allclose(np.diff(pair.reference.positions[:, 1]), 5.0, rtol=0.01)
    assert [list(pair.ground_truth.refs(q)) for q in (0, 7)] == [[0], [7]]


def _write_csv(path: Path, rows) -> None:
    with open(path, "w", newline="") as fh:
        csv.writer(fh).writerows(rows)


def test_folders_bad_positions(tmp_path):
    ds, root = example("folders", tmp_path)
    names = [f"{i:04d}.png" for i in range(8)]
    csv_path = root / "reference" / "positions.csv"
    _write_csv(csv_path, [["name", "x", "y"]] + [[n, i, 0] for i, n in enumerate(names[:-1])])
    with pytest.raises(UserError, match="no row for image '0007.png'"):
        ds.pair()
    _write_csv(csv_path, [["name", "x", "y"]] + [[n, i, "nan" if i == 3 else 0] for i, n in enumerate(names)])
    with pytest.raises(UserError, match=r"positions.csv:5: the position of '0003.png' is not a number"):
        ds.pair()
    _write_csv(csv_path, [["name", "x", "y"]] + [[n, i, "" if i == 2 else 0] for i, n in enumerate(names)])
    with pytest.raises(UserError, match="positions.csv:4: expected numbers"):
        ds.pair()
    _write_csv(csv_path, [["file", "a", "b"]] + [[n, i, 0] for i, n in enumerate(names)])
    with pytest.raises(UserError, match="lacks the columns name,x,y"):
        ds.pair()
    _write_csv(
        csv_path, [["name", "x", "y"]] + [[n, i, 0] for i, n in enumerate(names)] + [["gone.png", 1, 1]]
    )
    with pytest.warns(UserWarning, match="ignored 1 row.*gone.png"):
        ds.pair()
    csv_path.unlink()  # falls back to ROOT/positions.csv, which has no reference/ rows
    with pytest.raises(UserError, match="no row for image 'reference/0000.png'"):
        ds.pair()
    (root / "positions.csv").unlink()
    with pytest.raises(UserError, match="no positions for reference/"):
        ds.pair()


def test_folders_non_image_files_warn_or_are_refused(tmp_path):
    ds, root = example("folders", tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # positions.csv beside the images is expected, not a stray file
        ds.pair()
    (root / "reference" / "notes.txt").write_text("x")
    with pytest.warns(UserWarning, match="skipped 1 non-image file.*notes.txt"):
        ds.pair()
    with pytest.raises(UserError, match="non-image files \\(notes.txt\\)"):
        get_dataset("folders", root=root, strict=True).pair()


# ---- shared bad input ------------------------------------------------------------------------------


@pytest.mark.parametrize("name", MINE)
def test_empty_or_missing_traverse_folder(name, tmp_path):
    ds, root = example(name, tmp_path)
    folder = {
        "nordland": root / "winter",
        "oxford-robotcar": root / PRESETS["night"] / "stereo" / "centre",
        "vprbench-format": root / "query",
        "vpr-tutorial-format": root / "query",
        "utm-folders": root / "queries",
        "folders": root / "query",
    }[name]
    for f in folder.iterdir():
        if f.suffix != ".csv":
            f.unlink()
    with pytest.raises(UserError, match="holds no images"):
        ds.pair()
    for f in folder.iterdir():
        f.unlink()
    folder.rmdir()
    with pytest.raises(UserError, match="does not exist|no folder"):
        ds.pair()


@pytest.mark.parametrize("name", ["nordland", "vprbench-format", "vpr-tutorial-format", "utm-folders"])
def test_strict_option_refuses_non_images(name, tmp_path):
    cls = dataset_class(name)
    kwargs = cls.example(tmp_path)
    folder = {
        "nordland": "summer",
        "vprbench-format": "ref",
        "vpr-tutorial-format": "reference",
        "utm-folders": "database",
    }[name]
    (Path(kwargs["root"]) / folder / "Thumbs.db").write_text("x")
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*dropped")
        with pytest.warns(UserWarning, match="skipped 1 non-image file.*Thumbs.db"):
            cls(**kwargs).pair()
    with pytest.raises(UserError, match="non-image files \\(Thumbs.db\\)"):
        cls(**{**kwargs, "strict": True}).pair()


# ---- the preprocessed-image cache ------------------------------------------------------------------


def test_cache_skips_decoding_and_touching_a_file_invalidates_it(tmp_path, monkeypatch):
    import vprbench.data.traverse as traverse_mod

    monkeypatch.setenv("VPRBENCH_CACHE", str(tmp_path / "cache"))
    ds, root = example("vprbench-format", tmp_path)
    trav = ds.traverse("ref")
    calls = []
    real = traverse_mod.read_image
    monkeypatch.setattr(traverse_mod, "read_image", lambda p: calls.append(p) or real(p))
    prep = Preprocess(width=16, height=8)
    first = load_traverse(trav, prep)
    assert len(calls) == 8
    second = load_traverse(trav, prep)
    assert len(calls) == 8 and np.array_equal(first, second)  # no decoding the second time
    load_traverse(trav, Preprocess(width=8, height=8))
    assert len(calls) == 16  # another preprocessing config is another entry
    st = os.stat(trav.frames[3])
    os.utime(trav.frames[3], ns=(st.st_atime_ns, st.st_mtime_ns + 5_000_000_000))
    load_traverse(trav, prep)
    assert len(calls) == 24


def test_cache_covers_demosaiced_frames_and_mixed_sizes(tmp_path, monkeypatch):
    import vprbench.data.traverse as traverse_mod

    monkeypatch.setenv("VPRBENCH_CACHE", str(tmp_path / "cache"))
    _, root = example("oxford-robotcar", tmp_path)
    trav = get_dataset("oxford-robotcar", root=root, spacing=5.0).traverse("night")
    calls = []
    real = traverse_mod.read_image
    monkeypatch.setattr(traverse_mod, "read_image", lambda p: calls.append(p) or real(p))
    import vprbench.datasets.oxford as oxford_mod

    monkeypatch.setattr(oxford_mod, "read_image", traverse_mod.read_image)
    prep = Preprocess(width=16, height=8)
    load_traverse(trav, prep)
    load_traverse(trav, prep)
    assert len(calls) == len(trav) == 4
    # traverses of different image sizes (Gardens Point: day 960x540, night 640x360) just work
    write_images(tmp_path / "big", [f"{i}.png" for i in range(3)], size=(64, 48))
    write_images(tmp_path / "small", [f"{i}.png" for i in range(3)], size=(32, 24))
    pair = folder_pair(tmp_path / "big", tmp_path / "small", tolerance=0)
    # area filtering: on these 3 tiny frames the 2x shrink vs 2x enlargement keeps every match
    run = run_method("sad", {"interpolation": "area"}, pair, warmup=0)
    assert run.result.scores.shape == (3, 3) and run.metrics["recall_at_1"] == 1.0
