"""The command line: ``vprbench list | info | check | run | compare | report``."""

from __future__ import annotations

import datetime as _dt
import functools
import json
import os
import re
import signal
import sys
import warnings
from contextlib import nullcontext
from pathlib import Path
from typing import Any, Callable

import click

from .errors import UserError
from .pairing import dataset_option_defaults, method_config, resolve_pair
from .sweep_cli import sweep_options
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
        click.option("--seed", type=int, default=0, show_default=True,
                     help="Seed of every random choice: the method's, the dataset's (e.g. synthetic's "
                          "world) and the query resampling's, unless set apart with --set dataset.seed=..."),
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


def _output_path(output: str | None, stem: str) -> Path:
    """``--output`` as given, else a fresh ``runs/STAMP-STEM``."""
    if output is None:
        return _default_output(stem)
    if not output.strip():
        raise UserError("--output is empty; give a folder path such as runs/my-run, or leave it out")
    return Path(output)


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
                      ground_truth, clip_ground_truth, seed: int = 0):
    """Route ``--set`` options to the methods (each gets the keys it has) and the dataset, then
    resolve the pair: shared by ``run`` and ``compare``. ``--seed`` also seeds the dataset
    (its ``seed`` option, e.g. synthetic's world) and the query resampling (``resample_seed``)
    unless those are set with ``--set``."""
    from .config import parse_set_options, split_set_options
    from .registry import method_class

    union: dict[str, Any] = {}
    for name in names:
        union.update(method_class(name).default_config)
    which = (f"method {names[0]!r}" if len(names) == 1
             else f"any of the compared methods ({', '.join(names)})")
    method_over, dataset_over = split_set_options(
        parse_set_options(set_options), union, dataset_option_defaults(dataset_name, reference, query),
        methods=which)
    dataset_keys = dataset_option_defaults(dataset_name, reference, query)
    for key in ("seed", "resample_seed"):
        if key in dataset_keys:
            dataset_over.setdefault(key, seed)
    configs = {name: method_config(name, method_over, device) for name in names}
    pair = resolve_pair(dataset_name, root, reference, query, tolerance, ground_truth,
                        clip_ground_truth, dataset_over)
    return configs, pair


def _check_run_settings(seed: int, tolerance: float | None) -> None:
    """Seed and tolerance, before anything is read (the tolerance's unit is checked with the pair)."""
    from .method import check_seed
    from .pairing import check_tolerance

    try:
        check_seed(seed)
    except UserError:
        raise UserError(f"--seed must be a whole number from 0 to {2**32 - 1} (2**32 - 1), got {seed}; "
                        "give e.g. --seed 0") from None
    if tolerance is not None:
        check_tolerance(tolerance, "frames or metres")


def _arg_inputs(root, reference, query, ground_truth) -> list[tuple[str, str]]:
    """The inputs named on the command line that exist as paths."""
    given = (("--root", root), ("--reference", reference), ("--query", query),
             ("--ground-truth", ground_truth))
    return [(label, value) for label, value in given if value and os.path.lexists(value)]


def _pair_inputs(pair, configs: dict[str, dict]) -> list[tuple[str, str]]:
    """The folders of every image of the pair, its ground-truth file, and method options that name
    existing files or folders (e.g. ``load_model``)."""
    folders: dict[str, str] = {}
    for role, trav in (("reference", pair.reference), ("query", pair.query)):
        if trav.is_files:
            for frame in trav.frames:
                folders.setdefault(os.path.dirname(os.path.abspath(frame)), role)
    out = [(f"(folder of {role} images)", folder) for folder, role in folders.items()]
    if pair.config.get("ground_truth_file"):
        out.append(("--ground-truth", pair.config["ground_truth_file"]))
    for name, config in configs.items():
        for key, value in config.items():
            if key != "save_model" and isinstance(value, str) and value and os.path.lexists(value):
                out.append((f"({name} option {key})", value))
    return out


def _check_model_files(configs: dict[str, dict], force: bool, inputs: list, out: Path) -> None:
    """``save_model`` paths follow the output rules: new, or (--force) a model file vprbench wrote."""
    from .output import check_new_file, is_vprbench_npz

    seen: dict[str, str] = {}
    for name, config in configs.items():
        path = config.get("save_model")
        if not path or not isinstance(path, str):
            continue
        key = os.path.realpath(path)
        if key in seen:
            raise UserError(f"--set save_model={path}: both {seen[key]!r} and {name!r} would write it; "
                            "run them one at a time with a path each")
        seen[key] = name
        check_new_file(path, force, inputs, recognise=is_vprbench_npz, what="save_model", outputs=[out])


def _prepare(out: Path, force: bool, names, set_options, device, dataset_name, root, reference, query,
             tolerance, ground_truth, clip_ground_truth, runs: int = 1, query_factor: int = 1, seed: int = 0):
    """Check the settings and the output, resolve configurations and pair, check the output again
    against every input and the free space for ``runs`` run folders (queries up to
    ``query_factor`` times longer): all before any image is decoded. Returns (configs, pair, inputs,
    the id of the result --force may replace)."""
    from .output import check_free_space, check_output, result_id, run_size_estimate

    early = _arg_inputs(root, reference, query, ground_truth)
    check_output(out, force, early)
    configs, pair = _configs_and_pair(names, set_options, device, dataset_name, root, reference, query,
                                      tolerance, ground_truth, clip_ground_truth, seed)
    inputs = early + _pair_inputs(pair, configs)
    check_output(out, force, inputs)
    _check_model_files(configs, force, inputs, out)
    check_free_space(out, runs * run_size_estimate(len(pair.query) * query_factor, len(pair.reference)))
    return configs, pair, inputs, result_id(out)


@cli.command("run")
@click.option("--method", "method_name", default="sad", show_default=True, help="Method name.")
@dataset_options
@handle_errors
def run_cmd(method_name, dataset_name, root, reference, query, tolerance, ground_truth,
            clip_ground_truth, set_options, seed, device, repeats, warmup, no_cache, output, force):
    """Run one method on one pair and write its run folder."""
    from .output import write_policy, write_run
    from .runner import run_method

    _check_run_settings(seed, tolerance)
    out = _output_path(output, method_name)
    configs, pair, inputs, seen = _prepare(out, force, [method_name], set_options, device, dataset_name,
                                           root, reference, query, tolerance, ground_truth,
                                           clip_ground_truth, seed=seed)
    progress, factory = progress_factory()
    with write_policy(force, inputs, [out]):
        with (progress or nullcontext()):
            run = run_method(method_name, configs[method_name], pair, seed=seed, repeats=repeats,
                             warmup=warmup, use_cache=not no_cache, progress=factory)
        write_run(run, out, force=force, inputs=inputs, seen=seen)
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
@sweep_options  # --seeds, --workers, --scheduler, --bootstrap: through the sweep engine (sweep_cli)
@handle_errors
def compare_cmd(method_names, robustness, dataset_name, root, reference, query, tolerance, ground_truth,
                clip_ground_truth, set_options, seed, device, repeats, warmup, no_cache, output, force,
                **sweep):
    """Run several methods on one pair: a run folder each, summary.csv and report.md."""
    from .output import atomic_folder, write_policy, write_run_files
    from .plots import plot_pr_curves
    from .registry import list_methods, method_class
    from .report import markdown_table, tidy_table, wide_table
    from .runner import run_method

    _check_run_settings(seed, tolerance)
    names = list(dict.fromkeys(method_names)) or [n for n in list_methods() if method_class(n).in_default_compare]
    if robustness:
        from .robustness import method_set

        names = method_set(names)
    if any(v is not None for v in sweep.values()):
        from .sweep_cli import compare_sweep

        if robustness:
            raise UserError("--robustness does not combine with --seeds/--workers/--scheduler; "
                            "use a sweep spec with a pair per resampling (vprbench sweep)")
        return compare_sweep(names, dataset_name=dataset_name, root=root, reference=reference,
                             query=query, tolerance=tolerance, ground_truth=ground_truth,
                             clip_ground_truth=clip_ground_truth, set_options=set_options, seed=seed,
                             device=device, repeats=repeats, warmup=warmup, no_cache=no_cache,
                             output=_output_path(output, "compare"), force=force, **sweep)
    out = _output_path(output, "compare")
    configs, pair, inputs, seen = _prepare(out, force, names, set_options, device, dataset_name, root,
                                           reference, query, tolerance, ground_truth, clip_ground_truth,
                                     runs=len(names) * (7 if robustness else 1) + 1,
                                     query_factor=2 if robustness else 1, seed=seed)
    if robustness:
        with write_policy(force, inputs, [out]):
            return _robustness(names, configs, pair, seed, repeats, warmup, no_cache, out, force,
                               inputs, seen)
    progress, factory = progress_factory()
    runs = []
    with write_policy(force, inputs, [out]), atomic_folder(out, force, "compare", inputs, seen) as tmp:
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


def _robustness(names, configs, pair, seed, repeats, warmup, no_cache, out, force, inputs, seen) -> None:
    from rich.markup import escape
    from rich.table import Table

    from .output import atomic_folder, write_run_files
    from .robustness import derived, markdown, pivot, plot, run_robustness

    progress, factory = progress_factory()
    with atomic_folder(out, force, "robustness", inputs, seen) as tmp:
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
@click.option("--force", is_flag=True, help="Replace an existing --output file (one vprbench wrote).")
@handle_errors
def report_cmd(run_dirs, fmt, output, force) -> None:
    """Tabulate run folders (a compare folder stands for the runs inside it)."""
    from .output import check_new_file, write_text_atomic
    from .report import render

    folders: list[Path] = []
    for d in map(Path, run_dirs):
        try:
            if not (d / "metrics.json").is_file() and d.is_dir():
                inner = sorted(p for p in d.iterdir() if (p / "metrics.json").is_file())
                folders.extend(inner or [d])
            else:
                folders.append(d)
        except OSError as exc:
            raise UserError(f"cannot read run folder {str(d)!r} ({exc.strerror or exc}); "
                            "check its permissions") from None
    if output:
        inputs = [("run folder", d) for d in run_dirs]
        check_new_file(output, force, inputs, recognise=_is_report_file, what="--output")
    from .sweep.report import is_sweep_folder, render_sweep

    sweep_dir = len(run_dirs) == 1 and is_sweep_folder(run_dirs[0])
    text = render_sweep(run_dirs[0], fmt) if sweep_dir else render(folders, fmt)
    if output:
        write_text_atomic(output, text, force=force, inputs=inputs, recognise=_is_report_file,
                          what="--output")
        click.echo(f"wrote {output}")
    else:
        click.echo(text, nl=False)


def _is_report_file(path: Path) -> bool:
    """Whether ``path`` looks like a report vprbench wrote (markdown, CSV or JSON), so that
    --force may replace it."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(1 << 16)
        if head.startswith(b"| dataset | method |") or head.startswith(b"dataset,method,run,metric,value"):
            return True
        if not head.lstrip().startswith(b"[") or os.path.getsize(path) > 64 << 20:
            return False
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return False
    return isinstance(data, list) and all(isinstance(r, dict) and {"dataset", "method", "run"} <= set(r)
                                          for r in data)


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    click.echo(f"warning: {message}", err=True)


class Stopped(BaseException):
    """SIGTERM or SIGHUP arrived: raised like KeyboardInterrupt so that every temporary file and
    folder is removed on the way out (not an Exception, so nothing swallows it)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def _stop_signals() -> dict:
    """Make SIGTERM and SIGHUP raise :class:`Stopped` once (later ones are ignored while the first
    unwinds); returns the handlers to put back."""
    if sys.platform == "win32":
        return {}
    import threading

    if threading.current_thread() is not threading.main_thread():
        return {}
    seen: list[int] = []

    def handler(signum, frame) -> None:
        if not seen:
            seen.append(signum)
            raise Stopped(signum)

    previous = {}
    for sig in (signal.SIGTERM, signal.SIGHUP):
        if signal.getsignal(sig) in (signal.SIG_DFL, None):
            previous[sig] = signal.signal(sig, handler)
    return previous


def main() -> None:
    """Console entry point: user errors are one line and exit code 2; interrupts (SIGINT, SIGTERM,
    SIGHUP) remove what the run had started to write and exit 130, 143 or 129."""
    warnings.showwarning = _show_warning
    previous = _stop_signals()
    try:
        code = cli.main(standalone_mode=False)
    except click.ClickException as exc:
        click.echo(f"error: {exc.format_message()}", err=True)
        sys.exit(2)
    except (click.exceptions.Abort, KeyboardInterrupt) as exc:
        if isinstance(exc.__context__, EOFError):  # click turns EOFError into Abort
            text = " ".join(str(exc.__context__).split())[:300] or "unexpected end of a file"
            click.echo(f"error: {text}; a file is truncated or empty: check the inputs and the cache "
                       "(vprbench --no-cache)", err=True)
            sys.exit(2)
        click.echo("interrupted; no unfinished result was left behind", err=True)
        sys.exit(130)
    except Stopped as exc:
        click.echo(f"stopped by {signal.Signals(exc.signum).name}; no unfinished result was left behind",
                   err=True)
        sys.exit(128 + exc.signum)
    except UserError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(2)
    except OSError as exc:
        where = f" ({exc.filename})" if exc.filename else ""
        click.echo(f"error: {exc.strerror or exc}{where}; check the path and its permissions", err=True)
        sys.exit(2)
    except MemoryError:
        click.echo("error: out of memory; use a smaller pair or smaller options", err=True)
        sys.exit(2)
    except Exception as exc:  # noqa: BLE001 (never a traceback; VPRBENCH_DEBUG=1 shows it)
        if os.environ.get("VPRBENCH_DEBUG"):
            raise
        text = " ".join(str(exc).split())[:300]
        click.echo(f"error: internal error ({type(exc).__name__}: {text}); please report it "
                   "(VPRBENCH_DEBUG=1 shows the traceback)", err=True)
        sys.exit(1)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    sys.exit(code if isinstance(code, int) else 0)


from .cache_cli import cache_cmd  # noqa: E402  (the cache commands live in their own module)
from .sweep_cli import sweep_cmd  # noqa: E402  (sweeps live in their own module)

cli.add_command(sweep_cmd)
cli.add_command(cache_cmd)
