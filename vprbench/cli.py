"""The command line: ``vprbench list | info | check | run | compare | report``."""

from __future__ import annotations

import datetime as _dt
from contextlib import nullcontext
import functools
import json
import re
import sys
import warnings
from pathlib import Path
from typing import Any, Callable

import click

from .errors import UserError
from .pairing import dataset_option_defaults, method_config, resolve_pair
from .terminal import make_console, metrics_row, metrics_table, progress_factory



def dataset_options(func: Callable) -> Callable:
    """Options shared by ``run`` and ``compare`` that choose the pair and the run settings."""
    options = [
        click.option("--dataset", "dataset_name", help="Named dataset (see `vprbench list datasets`)."),
        click.option("--root", type=click.Path(file_okay=False), help="Folder of a dataset's files."),
        click.option("--reference", help="Traverse name of --dataset, or a folder of images."),
        click.option("--query", help="Traverse name of --dataset, or a folder of images."),
        click.option("--tolerance", type=float,
                     help="Correct within K frames (index-aligned) or metres (positioned datasets)."),
        click.option("--ground-truth", "ground_truth", type=click.Path(),
                     help="Ground-truth file: VPR-Bench .npy, boolean .npy/.npz matrix, or CSV."),
        click.option("--clip-ground-truth", is_flag=True,
                     help="Drop ground-truth indices past the ends of the traverse instead of failing."),
        click.option("--set", "set_options", multiple=True, metavar="KEY=VALUE",
                     help="Method or dataset option, e.g. --set method.ds=20 --set dataset.n=500."),
        click.option("--seed", type=int, default=0, show_default=True, help="Seed for every random choice."),
        click.option("--device", default=None, help="cpu (default) or cuda, for methods that use torch."),
        click.option("--repeats", type=click.IntRange(min=1), default=1, show_default=True,
                     help="Timed runs; timings are medians over them."),
        click.option("--warmup", type=click.IntRange(min=0), default=1, show_default=True,
                     help="Untimed runs before the timed ones."),
        click.option("--no-cache", is_flag=True, help="Decode images again instead of using the cache."),
        click.option("--output", type=click.Path(), help="Folder for the results (default: runs/...)."),
        click.option("--force", is_flag=True, help="Replace an existing result folder."),
    ]
    for option in reversed(options):
        func = option(func)
    return func


def _default_output(stem: str) -> Path:
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = Path("runs") / f"{stamp}-{_safe(stem)}"
    path, n = base, 1
    while path.exists():
        n += 1
        path = base.with_name(f"{base.name}-{n}")
    return path


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._+=,-]+", "_", text).strip("_")[:120] or "run"


def handle_errors(func: Callable) -> Callable:
    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except UserError as exc:
            raise click.ClickException(str(exc)) from None
    return wrapper


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="vprbench")
def cli() -> None:
    """Benchmark visual place recognition methods on reference-query traverse pairs."""


@cli.command("list")
@click.argument("kind", type=click.Choice(["methods", "datasets", "all"]), default="all")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
@handle_errors
def list_cmd(kind: str, as_json: bool) -> None:
    """List registered methods and/or datasets."""
    from .registry import dataset_class, list_datasets, list_methods, method_class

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
            table.add_row(*map(escape, (d["name"], ", ".join(d["traverses"]), " -> ".join(d["default_pair"]),
                                        "in file" if d["tolerance_unit"] == "file" else f"{d['tolerance']:g} {d['tolerance_unit']}",
                                        d["needs"] if d["looks_in"] == "built in"
                                        else f"{d['needs']} (looks in {d['looks_in']})")))
        console.print(table)


@cli.command("info")
@click.argument("name")
@click.option("--n-ref", type=int, default=1000, show_default=True,
              help="Number of reference places for the model size.")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
@handle_errors
def info_cmd(name: str, n_ref: int, as_json: bool) -> None:
    """Defaults, stages and model size of a method (or the description of a dataset)."""
    from .registry import dataset_class, list_datasets, list_methods, method_class

    if name in list_methods():
        cls = method_class(name)
        data = cls.describe()
        data["model"] = {"n_ref": n_ref, **cls().model_size(n_ref)}
    elif name in list_datasets():
        data = dataset_class(name).describe()
    else:
        raise UserError(f"no method or dataset {name!r}; methods: {', '.join(list_methods())}; "
                        f"datasets: {', '.join(list_datasets())}")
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


@cli.command("check")
@click.argument("names", nargs=-1, required=True)
@handle_errors
def check_cmd(names: tuple[str, ...]) -> None:
    """Run the conformance checks on methods or datasets (all of them: `vprbench check '*'`)."""
    from .registry import list_datasets, list_methods
    from .testing import run_checks

    methods = [n for pattern in names for n in list_methods(pattern)]
    datasets = [n for pattern in names for n in list_datasets(pattern)]
    unknown = [n for n in names if not list_methods(n) and not list_datasets(n)]
    if unknown:
        raise UserError(f"no method or dataset {unknown[0]!r}; methods: {', '.join(list_methods())}; "
                        f"datasets: {', '.join(list_datasets())}")

    def show(result) -> None:
        mark = "ok  " if result.passed else "FAIL"
        click.echo(f"{mark} {result.kind} {result.name}: {result.check}"
                   + ("" if result.passed else f"\n     {result.error}"))

    results = run_checks(list(dict.fromkeys(methods)), list(dict.fromkeys(datasets)), on_result=show)
    failed = sum(not r.passed for r in results)
    click.echo(f"{len(results) - failed} passed, {failed} failed")
    if failed:
        sys.exit(1)


def _configs_and_pair(names, set_options, device, dataset_name, root, reference, query, tolerance,
                      ground_truth, clip_ground_truth):
    """Route ``--set`` options to the methods (each gets the keys it has) and the dataset, then
    resolve the pair: shared by ``run`` and ``compare``."""
    from .config import parse_set_options, split_set_options
    from .registry import method_class

    union: dict[str, Any] = {}
    for name in names:
        union.update(method_class(name).default_config)
    method_over, dataset_over = split_set_options(
        parse_set_options(set_options), union, dataset_option_defaults(dataset_name, reference, query))
    configs = {name: method_config(name, method_over, device) for name in names}
    pair = resolve_pair(dataset_name, root, reference, query, tolerance, ground_truth,
                        clip_ground_truth, dataset_over)
    return configs, pair


@cli.command("run")
@click.option("--method", "method_name", default="sad", show_default=True, help="Method name.")
@dataset_options
@handle_errors
def run_cmd(method_name, dataset_name, root, reference, query, tolerance, ground_truth,
            clip_ground_truth, set_options, seed, device, repeats, warmup, no_cache, output, force):
    """Run one method on one pair and write its run folder."""
    from .output import check_output, write_run
    from .runner import run_method

    out = Path(output) if output else _default_output(method_name)
    configs, pair = _configs_and_pair([method_name], set_options, device, dataset_name, root, reference,
                                      query, tolerance, ground_truth, clip_ground_truth)
    check_output(out, force)
    progress, factory = progress_factory()
    with (progress or nullcontext()):
        run = run_method(method_name, configs[method_name], pair, seed=seed, repeats=repeats, warmup=warmup,
                         use_cache=not no_cache, progress=factory)
    write_run(run, out, force=force)
    from rich.markup import escape

    console = make_console()
    console.print(metrics_table([metrics_row(run)], f"{pair.label}  ({run.metrics['n_queries']} queries, "
                                             f"{pair.ground_truth.description})"))
    console.print(escape(f"wrote {out}/"))


@cli.command("compare")
@click.option("--method", "method_names", multiple=True,
              help="Method to compare (repeatable; default: every built-in method).")
@click.option("--robustness", is_flag=True,
              help="Also run every method under the standard query resamplings (speeds, offset, "
                   "pauses, reverse), with front ends and the prior control added.")
@dataset_options
@handle_errors
def compare_cmd(method_names, robustness, dataset_name, root, reference, query, tolerance, ground_truth,
                clip_ground_truth, set_options, seed, device, repeats, warmup, no_cache, output, force):
    """Run several methods on one pair: a run folder each, summary.csv and report.md."""
    from .output import atomic_folder, check_output, write_run_files
    from .plots import plot_pr_curves
    from .registry import list_methods, method_class
    from .report import markdown_table, tidy_table, wide_table
    from .runner import run_method

    names = list(dict.fromkeys(method_names)) or [n for n in list_methods() if method_class(n).in_default_compare]
    if robustness:
        from .robustness import method_set

        names = method_set(names)
    out = Path(output) if output else _default_output("compare")
    configs, pair = _configs_and_pair(names, set_options, device, dataset_name, root, reference, query,
                                      tolerance, ground_truth, clip_ground_truth)
    check_output(out, force)
    if robustness:
        return _robustness(names, configs, pair, seed, repeats, warmup, no_cache, out, force)
    progress, factory = progress_factory()
    runs = []
    with atomic_folder(out, force) as tmp:
        with (progress or nullcontext()):
            for name in names:
                run = run_method(name, configs[name], pair, seed=seed, repeats=repeats, warmup=warmup,
                                 use_cache=not no_cache, progress=factory)
                folder = tmp / _safe(run.method.label)
                folder.mkdir()
                write_run_files(run, folder)
                runs.append((run, folder))
        wide = wide_table([folder for _, folder in runs])
        wide["run"] = [folder.name for _, folder in runs]
        tidy_table(wide).to_csv(tmp / "summary.csv", index=False)
        plot_pr_curves({r.method.label: r.curve for r, _ in runs}, tmp / "pr_curves.png", title=pair.label)
        (tmp / "report.md").write_text(
            f"# vprbench compare: {pair.label}\n\n"
            f"{len(pair.query)} queries against {len(pair.reference)} references; ground truth: "
            f"{pair.ground_truth.description}; seed {seed}, {repeats} timed repeat(s) after {warmup} warm-up.\n\n"
            + markdown_table(wide) + "\n![PR curves](pr_curves.png)\n")
    from rich.markup import escape

    make_console().print(metrics_table([metrics_row(r) for r, _ in runs], f"{pair.label}  ({pair.ground_truth.description})"))
    make_console().print(escape(f"wrote {out}/ (report.md, summary.csv, one folder per method)"))


def _robustness(names, configs, pair, seed, repeats, warmup, no_cache, out, force) -> None:
    from rich.markup import escape
    from rich.table import Table

    from .output import atomic_folder, write_run_files
    from .robustness import derived, markdown, pivot, plot, run_robustness

    progress, factory = progress_factory()
    with atomic_folder(out, force) as tmp:
        def keep(condition: str, run) -> None:
            folder = tmp / "runs" / _safe(condition) / _safe(run.method.label)
            folder.mkdir(parents=True)
            write_run_files(run, folder)

        with (progress or nullcontext()):
            result = run_robustness(names, configs, pair, seed, repeats, warmup, not no_cache,
                                    progress=factory, on_run=keep)
        full = result.table
        import pandas as pd

        pd.concat([full, derived(full)], ignore_index=True).to_csv(tmp / "robustness.csv", index=False)
        (tmp / "robustness.md").write_text(markdown(full, pair.label) + "\n![auc_pr](robustness.png)\n")
        plot(full, tmp / "robustness.png", pair.label)
    table = Table(title=escape(f"auc_pr under query resampling: {pair.label}"), title_style="bold")
    p = pivot(full, "auc_pr")
    table.add_column("method")
    for col in p.columns:
        table.add_column(escape(str(col)), justify="right")
    for method, row in p.iterrows():
        table.add_row(escape(str(method)), *[f"{v:.3f}" for v in row])
    make_console().print(table)
    make_console().print(escape(f"wrote {out}/ (robustness.md, robustness.csv, robustness.png, runs/)"))


@cli.command("report")
@click.argument("run_dirs", nargs=-1, required=True, type=click.Path())
@click.option("--format", "fmt", type=click.Choice(["markdown", "csv", "json"]), default="markdown",
              show_default=True)
@click.option("--output", type=click.Path(dir_okay=False), help="Write to this file instead of stdout.")
@click.option("--force", is_flag=True, help="Replace an existing --output file.")
@handle_errors
def report_cmd(run_dirs, fmt, output, force) -> None:
    """Tabulate run folders (a compare folder stands for the runs inside it)."""
    from .report import render

    folders: list[Path] = []
    for d in map(Path, run_dirs):
        if not (d / "metrics.json").is_file() and d.is_dir():
            inner = sorted(p for p in d.iterdir() if (p / "metrics.json").is_file())
            folders.extend(inner or [d])
        else:
            folders.append(d)
    text = render(folders, fmt)
    if output:
        path = Path(output)
        if path.exists() and not force:
            raise UserError(f"{output!r} exists; choose another --output or pass --force")
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_text(text)
        tmp.replace(path)
        click.echo(f"wrote {output}")
    else:
        click.echo(text, nl=False)


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    click.echo(f"warning: {message}", err=True)


def main() -> None:
    """Console entry point: user errors are one line and exit code 2."""
    warnings.showwarning = _show_warning
    try:
        code = cli.main(standalone_mode=False)
    except click.ClickException as exc:
        click.echo(f"error: {exc.format_message()}", err=True)
        sys.exit(2)
    except click.exceptions.Abort:
        click.echo("aborted", err=True)
        sys.exit(130)
    except KeyboardInterrupt:
        click.echo("interrupted; no result was written", err=True)
        sys.exit(130)
    except UserError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(2)
    sys.exit(code if isinstance(code, int) else 0)


from .sweep_cli import sweep_cmd  # noqa: E402  (sweeps live in their own module)

cli.add_command(sweep_cmd)
