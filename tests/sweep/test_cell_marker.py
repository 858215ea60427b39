"""A sweep cell has one marker, ``.vprbench-result`` with the cell's record, written once, last, after
its files are synced; cells of the previous layout (that marker and ``cell.json``) still read and
resume (the committed fixture ``tests/fixtures/schema/sweep-two-markers``: one complete cell, one
failed cell); a newer version in either is one line saying to upgrade."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from helpers import SYNTH, one_line_error, run_cli, write_spec

from vprbench.results.schema import SCHEMA_VERSION
from vprbench.sweep import store as store_module
from vprbench.sweep.store import Store

pytestmark = pytest.mark.usefixtures("own_cache")

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "schema" / "sweep-two-markers"
#: the spec that wrote the fixture (its relative path resolves from the spec's folder)
FIXTURE_SPEC = """
[sweep]
warmup = 0

[[method]]
name = "prior"

[[method]]
name = "external-similarity"
options = { similarity = "missing-sim.npy" }

[[pair]]
dataset = "synthetic"
options = { n = 6 }
"""


def markers_of(folder: Path) -> dict[str, dict]:
    store = Store(folder)
    store.open()
    try:
        return {key: marker for key, (_, marker) in store.markers().items()}
    finally:
        store.close()


def test_a_cell_has_one_marker_written_once_after_its_files_are_synced(
    tmp_path: Path, capsys, monkeypatch
) -> None:
    from vprbench.run import writer

    events: list[tuple[str, frozenset[str]]] = []
    real_marker, real_sync, real_run_marker = (
        store_module.write_marker,
        store_module._fsync_tree,
        writer.write_marker,
    )

    def marker(folder, kind, pending=(), cell=None):
        events.append(("marker", frozenset(p.name for p in Path(folder).iterdir())))
        real_marker(folder, kind, pending, cell)

    def sync(folder: Path) -> None:
        events.append(("sync", frozenset(p.name for p in folder.iterdir())))
        real_sync(folder)

    def run_marker(*args, **kwargs):
        events.append(("run marker", frozenset()))
        real_run_marker(*args, **kwargs)

    monkeypatch.setattr(store_module, "write_marker", marker)
    monkeypatch.setattr(store_module, "_fsync_tree", sync)
    monkeypatch.setattr(writer, "write_marker", run_marker)
    out = tmp_path / "sweep"
    code, _, err = run_cli(capsys, "sweep", str(write_spec(tmp_path, SYNTH)), "--output", str(out))
    assert code == 0, err
    assert [e for e, _ in events] == ["sync", "marker"]  # once, by the store, after the sync
    assert "metrics.json" in events[0][1] and ".vprbench-result" not in events[1][1]
    [cell] = [p for p in (out / "cells").iterdir() if not p.name.startswith(".")]
    assert not (cell / "cell.json").exists()
    data = json.loads((cell / ".vprbench-result").read_text())
    assert data["kind"] == "run" and data["written_by"] == "vprbench"
    assert data["cell"]["status"] == "ok" and cell.name.endswith(data["cell"]["key"])
    assert markers_of(out) == {data["cell"]["key"]: data["cell"]}


def test_cells_of_the_previous_version_read_and_resume(tmp_path: Path, capsys) -> None:
    sweep = Path(shutil.copytree(FIXTURE, tmp_path / "old"))
    cells = sorted(p for p in (sweep / "cells").iterdir())
    assert all((p / "cell.json").is_file() for p in cells)  # the two-marker layout
    markers = markers_of(sweep)
    assert sorted(m["status"] for m in markers.values()) == ["failed", "ok"]
    ok = next(p for p in cells if (p / "metrics.json").is_file())
    from vprbench.results.inspection import load_run

    assert load_run(ok).metrics["auc_pr"] == json.loads((ok / "metrics.json").read_text())["auc_pr"]
    code, out, err = run_cli(capsys, "report", str(sweep), str(FIXTURE.parent / "run-v1"))
    assert code == 0, err
    assert "| prior |" in out and "1 sweep cell(s) failed" in out
    spec = write_spec(tmp_path, FIXTURE_SPEC)
    code, _, err = run_cli(capsys, "sweep", str(spec), "--output", str(sweep))
    assert code != 0 and "1 failed, kept" in err  # the complete cell is kept, the failed one too
    assert sorted(p.name for p in (sweep / "cells").iterdir()) == [p.name for p in cells]
    assert (ok / "cell.json").is_file()  # not rewritten
    code, _, err = run_cli(capsys, "sweep", str(spec), "--output", str(sweep), "--retry-failed")
    one_line_error(code, err, "1 cell(s) failed", "--retry-failed")  # its file is still missing
    failed = next(p for p in (sweep / "cells").iterdir() if p != ok and not p.name.startswith("."))
    assert sorted(p.name for p in failed.iterdir()) == [".vprbench-result"]  # rewritten in one marker
    assert json.loads((failed / ".vprbench-result").read_text())["kind"] == "failed-cell"
    assert sorted(m["status"] for m in markers_of(sweep).values()) == ["failed", "ok"]
    for args in (("report", str(failed)), ("inspect", str(failed))):
        code, _, err = run_cli(capsys, *args)
        one_line_error(code, err, "sweep cell whose method failed", "--retry-failed")


@pytest.mark.parametrize("where", ["record", "marker", "old record"])
def test_a_cell_of_a_newer_vprbench_is_one_line_to_upgrade(tmp_path: Path, capsys, where: str) -> None:
    if where == "old record":
        sweep = Path(shutil.copytree(FIXTURE, tmp_path / "old"))
        path = next((sweep / "cells").glob("prior*/cell.json"))
        data = json.loads(path.read_text())
        data["schema_version"] = SCHEMA_VERSION + 1
    else:
        sweep = tmp_path / "sweep"
        code, _, err = run_cli(capsys, "sweep", str(write_spec(tmp_path, SYNTH)), "--output", str(sweep))
        assert code == 0, err
        path = next((sweep / "cells").glob("*/.vprbench-result"))
        data = json.loads(path.read_text())
        if where == "record":
            data["cell"]["schema_version"] = SCHEMA_VERSION + 1
        else:
            data.update(schema=2, version="9.0.0")
    path.write_text(json.dumps(data))
    field = "schema" if where == "marker" else "schema_version"
    code, _, err = run_cli(capsys, "report", str(sweep), str(FIXTURE.parent / "run-v1"))
    one_line_error(code, err, path.name, "written by", f"({field} ", "upgrade vprbench")


def test_a_failed_cell_keeps_the_end_of_a_long_traceback(tmp_path: Path) -> None:
    from vprbench.core.result_marker import MAX_MARKER_BYTES
    from vprbench.sweep.spec_parse import parse_spec

    [cell] = parse_spec({"method": [{"name": "prior"}], "pair": [{"dataset": "synthetic"}]}, tmp_path).cells()
    trace = "frame\n" * 100_000 + "ValueError: the cause"
    store = Store(tmp_path / "sweep")
    store.open()
    try:
        folder = store.write_outcome(cell, {"status": "failed", "error": "boom", "traceback": trace})
    finally:
        store.close()
    path = folder / ".vprbench-result"
    assert path.stat().st_size < MAX_MARKER_BYTES
    _, record = Store(tmp_path / "sweep").markers()[cell.key]
    assert record["traceback"].endswith("ValueError: the cause") and len(record["traceback"]) < len(trace)
    assert record["error"] == "boom" and record["status"] == "failed"
