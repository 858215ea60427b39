"""``vprbench weights list | get NAME``: released weights of the learned baselines, fetched into the cache."""

from __future__ import annotations

import json
import sys

import click

from vprbench.cli._prepare import handle_errors


@click.group("weights")
def weights_cmd() -> None:
    """List or download the released weights of the learned baselines (netvlad, cosplace, ...)."""


@weights_cmd.command("list")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
@handle_errors
def weights_list_cmd(as_json: bool) -> None:
    """Every known release file: its method, whether it is in the weights cache, and its URL."""
    from vprbench.data.weights import DEFAULT_FILES, catalog, weights_dir

    folder = weights_dir()
    rows = []
    for entry in catalog().values():
        path = folder / entry.name
        rows.append(
            {
                "name": entry.name,
                "method": entry.method,
                "default": DEFAULT_FILES.get(entry.method) == entry.name,
                "present": path.is_file(),
                "bytes": path.stat().st_size if path.is_file() else None,
                "url": entry.url,
            }
        )
    if as_json:
        click.echo(json.dumps({"folder": str(folder), "files": rows}, indent=2))
        return
    click.echo(f"weights folder: {folder}")
    for row in rows:
        mark = "present" if row["present"] else "absent "
        default = " (default)" if row["default"] else ""
        click.echo(f"  {mark} {row['method']:<12} {row['name']}{default}\n           {row['url']}")


@weights_cmd.command("get")
@click.argument("name")
@click.option(
    "--to", "folder", type=click.Path(file_okay=False), default=None, help="Folder (default: the cache)."
)
@handle_errors
def weights_get_cmd(name: str, folder: str | None) -> None:
    """Download NAME (a file from `weights list`, or a method name for its default file) over HTTPS,
    resuming an interrupted download; nothing is left under the final name unless it is complete."""
    from vprbench.algorithms.weights_io import sha256_file
    from vprbench.data.weights import fetch, lookup

    entry = lookup(name)
    bar: dict = {}

    def progress(done: int, total: int | None) -> None:
        if "bar" not in bar:
            bar["bar"] = click.progressbar(length=total or 0, label=entry.name, file=sys.stderr)
            bar["bar"].__enter__()
            bar["done"] = 0
        if total:
            bar["bar"].update(done - bar["done"])
        bar["done"] = done

    try:
        path = fetch(entry, folder, progress)
    finally:
        if "bar" in bar:
            bar["bar"].__exit__(None, None, None)
    click.echo(f"{path}  ({path.stat().st_size} bytes, sha256 {sha256_file(path)})")
