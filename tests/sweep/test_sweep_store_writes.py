"""A sweep cell is written like every result: its files, synced, then its one marker
(.vprbench-result, with the cell's record) in a hidden temporary folder, then moved into place by the
no-replace rename."""

from __future__ import annotations

import json
from pathlib import Path

from vprbench.sweep import store as store_module
from vprbench.sweep.spec_parse import parse_spec
from vprbench.sweep.store import Store


def one_cell(tmp_path: Path):
    spec = parse_spec({"method": [{"name": "prior"}], "pair": [{"dataset": "synthetic"}]}, tmp_path)
    [cell] = spec.cells()
    return cell


def test_a_cell_is_synced_whole_before_it_is_renamed(tmp_path: Path, monkeypatch) -> None:
    cell = one_cell(tmp_path)
    synced: list[set[str]] = []
    placed: list[tuple[str, str]] = []
    real_sync, real_place = store_module._fsync_tree, store_module._place_folder

    def sync(folder: Path) -> None:
        synced.append({p.name for p in folder.iterdir()})
        real_sync(folder)

    def place(tmp: Path, final: Path) -> None:
        placed.append((tmp.name, final.name))
        real_place(tmp, final)

    monkeypatch.setattr(store_module, "_fsync_tree", sync)
    monkeypatch.setattr(store_module, "_place_folder", place)
    store = Store(tmp_path / "sweep")
    store.open()
    try:
        final = store.write_outcome(cell, {"status": "ok", "files": {"metrics.json": b"{}"}})
        again = store.write_outcome(cell, {"status": "failed", "error": "boom"})  # replaces its own cell
    finally:
        store.close()
    assert synced == [{"metrics.json"}, set()]  # every file synced before the marker is written
    assert [f for _, f in placed] == [cell.folder_name] * 2 and all(t.startswith(".") for t, _ in placed)
    marker = json.loads((final / ".vprbench-result").read_text())
    assert final == again and marker["kind"] == "failed-cell" and marker["cell"]["status"] == "failed"
    assert sorted(p.name for p in final.iterdir()) == [".vprbench-result"]
    assert [p.name for p in (tmp_path / "sweep" / "cells").iterdir()] == [cell.folder_name]  # no leftovers
