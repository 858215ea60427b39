"""``vprbench inspect RUN_DIR``: pictures of a run's most confident failures and successes."""

from __future__ import annotations

import click

from vprbench.cli._prepare import handle_errors


@click.command("inspect")
@click.argument("run_dir", type=click.Path())
@click.option(
    "--n",
    "n",
    type=click.IntRange(min=1, max=50),
    default=5,
    show_default=True,
    help="Queries per strip (failures, successes).",
)
@click.option(
    "--output", type=click.Path(file_okay=False), help="Folder for the pictures (default: RUN_DIR itself)."
)
@click.option(
    "--images-root",
    type=click.Path(file_okay=False),
    help="Where the run's image folders are now, if they moved since the run.",
)
@click.option("--force", is_flag=True, help="Redo files an earlier `vprbench inspect` wrote.")
@handle_errors
def inspect_cmd(run_dir, n, output, images_root, force) -> None:
    """Show which queries failed, what the method chose instead, and the score matrix.

    Writes inspect_failures.png, inspect_successes.png, inspect_scores.png and inspect.md into
    RUN_DIR (or --output). A compare, robustness or sweep folder stands for each of its
    finished runs.
    """
    from rich.markup import escape

    from vprbench.core.terminal import make_console
    from vprbench.reports.inspect_write import inspect_any

    console = make_console()
    for done in inspect_any(run_dir, output, n, force, images_root):
        names = ", ".join(p.name for p in done.files.values())
        console.print(escape(f"wrote {done.folder}/: {names}"))
