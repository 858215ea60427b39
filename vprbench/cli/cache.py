"""``vprbench cache info | clear``: what the preprocessed-image cache holds, and emptying it."""

from __future__ import annotations

import json

import click


def _mib(n: int) -> str:
    return f"{n / 2**20:.1f} MiB"


@click.group("cache")
def cache_cmd() -> None:
    """Show or empty the cache of preprocessed images (and external-command outputs)."""


@cache_cmd.command("info")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def cache_info_cmd(as_json: bool) -> None:
    """Where the cache is, what it holds and its size cap ($VPRBENCH_CACHE_MAX_MB)."""
    from vprbench.data.cache import cache_info

    info = cache_info()
    if as_json:
        click.echo(json.dumps(info, indent=2))
        return
    cap = _mib(info["max_bytes"]) if info["max_bytes"] else "none"
    click.echo(f"cache folder: {info['folder']}")
    click.echo(f"  preprocessed traverses: {info['entries']} entries, {_mib(info['bytes'])} (cap {cap})")
    click.echo(
        f"  external-command outputs: {info['external_command_entries']} entries, "
        f"{_mib(info['external_command_bytes'])}"
    )
    if info["foreign_files"]:
        click.echo(f"  not written by vprbench, left alone: {len(info['foreign_files'])} file(s)")
        for path in info["foreign_files"][:20]:
            click.echo(f"    {path}")


@cache_cmd.command("clear")
def cache_clear_cmd() -> None:
    """Remove every cache entry (only the cache's own files; other files in the folder stay)."""
    from vprbench.data.cache import cache_dir, clear_cache

    freed, foreign = clear_cache()
    left = (
        f"; left {foreign} file(s) vprbench did not write (`vprbench cache info` lists them)"
        if foreign
        else ""
    )
    click.echo(f"cleared {cache_dir()}: {_mib(freed)} freed{left}")
