"""``vprbench list | info | check``: what is registered, what each plugin offers, and its conformance."""

from __future__ import annotations

import json
import sys

import click

from vprbench.cli._options import count_option, json_option
from vprbench.cli._prepare import handle_errors
from vprbench.core.errors import UserError
from vprbench.core.terminal import make_console


@click.command("list")
@click.argument("kind", type=click.Choice(["methods", "datasets", "all"]), default="all")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
@click.option("--markdown", is_flag=True, help="The README's tables (Markdown), written from the registry.")
@handle_errors
def list_cmd(kind: str, as_json: bool, markdown: bool) -> None:
    """List registered methods and/or datasets."""
    from vprbench.core.registry import dataset_class, list_datasets, list_methods, method_class

    if markdown:
        if as_json:
            raise UserError("vprbench list: --json and --markdown are two outputs; give one of them")
        from vprbench.cli._plugin_tables import KINDS, markdown_table

        click.echo("\n\n".join(markdown_table(k) for k in KINDS if kind in (k, "all")))
        return
    data: dict[str, list] = {}
    if kind in ("methods", "all"):
        data["methods"] = [method_class(n).describe() for n in list_methods()]
    if kind in ("datasets", "all"):
        data["datasets"] = [dataset_class(n).describe() for n in list_datasets()]
    if as_json:
        for items in data.values():
            for item in items:
                item.pop("doc", None)
        click.echo(json.dumps(data, indent=2))
        return
    from rich.markup import escape
    from rich.table import Table

    console = make_console()
    if "methods" in data:
        table = Table(title="methods", title_style="bold")
        for col in ("name", "summary", "stages"):
            table.add_column(col)
        for m in data["methods"]:
            table.add_row(*map(escape, (m["name"], m["summary"], ", ".join(m["stages"]))))
        console.print(table)
    if "datasets" in data:
        table = Table(title="datasets", title_style="bold")
        for col in ("name", "traverses", "default pair", "tolerance", "needs / looks in"):
            table.add_column(col)
        for d in data["datasets"]:
            table.add_row(
                *map(
                    escape,
                    (
                        d["name"],
                        ", ".join(d["traverses"]),
                        " -> ".join(d["default_pair"]),
                        "in file"
                        if d["tolerance_unit"] == "file"
                        else f"{d['tolerance']:g} {d['tolerance_unit']}",
                        d["needs"]
                        if d["looks_in"] == "built in"
                        else f"{d['needs']} (looks in {d['looks_in']})",
                    ),
                )
            )
        console.print(table)


@click.command("info")
@click.argument("name")
@count_option("--n-ref", 1, 1000, "Number of reference places for the model size.")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
@handle_errors
def info_cmd(name: str, n_ref: int, as_json: bool) -> None:
    """Defaults, stages and model size of a method (or the description of a dataset)."""
    from vprbench.core.registry import dataset_class, list_datasets, list_methods, method_class

    if name in list_methods():
        cls = method_class(name)
        data = cls.describe()
        data["model"] = {"n_ref": n_ref, **cls().model_size(n_ref)}
        if getattr(cls, "exact_sad", False):
            from vprbench.algorithms.sad import sad_kernel

            data["sad_kernel"] = sad_kernel()
    elif name in list_datasets():
        data = dataset_class(name).describe()
    else:
        raise UserError(
            f"no method or dataset {name!r}; methods: {', '.join(list_methods())}; "
            f"datasets: {', '.join(list_datasets())}"
        )
    if as_json:
        click.echo(json.dumps(data, indent=2))
        return
    click.echo(f"{data['name']}: {data['summary']}")
    for key, value in data.items():
        if key in ("name", "summary", "doc", "defaults", "options"):
            continue
        click.echo(f"  {key}: {json.dumps(value) if isinstance(value, (dict, list)) else value}")
    if data.get("options"):
        click.echo("  options (default, allowed values, meaning):")
        for key, spec in data["options"].items():
            line = f"    {key} = {json.dumps(spec['default'])}"
            line += f"  {spec['range']}" if spec["range"] else ""
            click.echo(line + (f"  {spec['doc']}" if spec["doc"] else ""))
    if data.get("doc"):
        click.echo("\n" + data["doc"])


@click.command("check")
@click.argument("names", nargs=-1, required=True)
@json_option
@handle_errors
def check_cmd(names: tuple[str, ...], as_json: bool = False) -> None:
    """Run the conformance checks on methods or datasets (all of them: `vprbench check '*'`)."""
    from vprbench.core.registry import list_datasets, list_methods
    from vprbench.run.testing import run_checks

    methods = [n for pattern in names for n in list_methods(pattern)]
    datasets = [n for pattern in names for n in list_datasets(pattern)]
    unknown = [n for n in names if not list_methods(n) and not list_datasets(n)]
    if unknown:
        raise UserError(
            f"no method or dataset {unknown[0]!r}; methods: {', '.join(list_methods())}; "
            f"datasets: {', '.join(list_datasets())}"
        )

    def show(result) -> None:
        mark = "ok  " if result.passed else "FAIL"
        click.echo(
            f"{mark} {result.kind} {result.name}: {result.check}"
            + ("" if result.passed else f"\n     {result.error}")
        )

    from vprbench.cli._json_out import document, emit, human_to_stderr

    with human_to_stderr(as_json):
        results = run_checks(list(dict.fromkeys(methods)), list(dict.fromkeys(datasets)), on_result=show)
        failed = sum(not r.passed for r in results)
        click.echo(f"{len(results) - failed} passed, {failed} failed")
    if as_json:
        rows = [
            {
                "kind": r.kind,
                "name": r.name,
                "check": r.check,
                "passed": bool(r.passed),
                "error": r.error or None,
            }
            for r in results
        ]
        emit(document("check", rows=rows, passed=len(results) - failed, failed=failed))
    if failed:
        sys.exit(1)
