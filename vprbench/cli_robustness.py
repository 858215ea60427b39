"""``vprbench compare --robustness``: every method under the standard query resamplings, one
folder with robustness.md, robustness.csv, robustness.png and every run's folder under runs/."""

from __future__ import annotations

from contextlib import nullcontext

from .config import safe_name as _safe
from .terminal import make_console, progress_factory


def robustness_compare(
    names, configs, pair, seed, repeats, warmup, no_cache, out, force, inputs, seen
) -> None:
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

        with progress or nullcontext():
            result = run_robustness(
                names, configs, pair, seed, repeats, warmup, not no_cache, progress=factory, on_run=keep
            )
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
