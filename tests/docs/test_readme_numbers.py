"""Every number of the README's Results and robustness tables is the committed report's, formatted.

The Results tables (auc_pr, recall@1, recall@100%precision) come from
``reports/sweep-results/summary.csv``; each robustness table (one per pair) from the
``robustness_summary.csv`` of the ``reports/robustness-*/`` folder whose ``robustness.md`` names that
pair. A cell is ``mean`` to 3 decimals for a method run once and ``mean ± sd`` over the seeds
otherwise. Editing a table without its report (or the report without the table) fails here.
"""

from __future__ import annotations

import csv
import re
from pathlib import Path

import pytest
from helpers import REPO

README = (REPO / "README.md").read_text(encoding="utf-8")
REPORTS = REPO / "reports"

#: the Results section's bold headings and the metric each table shows
RESULT_METRICS = {
    "auc_pr": "auc_pr",
    "recall@1": "recall_at_1",
    "recall@100%precision": "recall_at_100_precision",
}


def section(title: str) -> str:
    """The README's ``## title`` section, up to the next ``## `` heading."""
    match = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## )", README, re.S | re.M)
    assert match, f"README has no '## {title}' section"
    return match.group(1)


def tables_after(text: str, heading: re.Pattern) -> dict[str, list[list[str]]]:
    """Each markdown table that follows a line matching ``heading`` (group 1 names it): its rows of
    cells, the header first, the ``|---|`` line dropped."""
    tables: dict[str, list[list[str]]] = {}
    name = None
    for line in text.splitlines():
        found = heading.fullmatch(line.strip())
        if found:
            name = found.group(1)
            tables[name] = []
        elif name is not None and line.startswith("|"):
            if not re.fullmatch(r"\|(\s*:?-+:?\s*\|)+", line.strip()):
                tables[name].append([cell.strip() for cell in line.strip().strip("|").split("|")])
        elif name is not None and tables[name] and not line.strip().startswith("|"):
            name = None
    return tables


def formatted(row: dict[str, str]) -> str:
    """The README's cell for a summary row: the value of a single run, else mean ± sd."""
    mean = float(row["mean"])
    if int(row["n"]) == 1:
        return f"{mean:.3f}"
    return f"{mean:.3f} ± {float(row['sd']):.3f}"


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def compare(table: list[list[str]], lookup: dict[tuple[str, str], str], where: str) -> int:
    """Assert each cell equals ``lookup[(method, column)]``; the number of cells checked."""
    header, rows = table[0], table[1:]
    assert rows, f"{where}: the table has no rows"
    wrong = []
    for row in rows:
        assert len(row) == len(header), f"{where}: row {row} has {len(row)} cells, header {len(header)}"
        method = row[0].strip("`")
        for column, cell in zip(header[1:], row[1:]):
            want = lookup.get((method, column))
            if want != cell:
                wrong.append(f"{method} / {column}: README {cell!r}, report {want!r}")
    assert not wrong, f"{where}:\n" + "\n".join(wrong)
    return len(rows) * (len(header) - 1)


def test_results_tables_are_the_sweep_report():
    summary = read_csv(REPORTS / "sweep-results" / "summary.csv")
    tables = tables_after(section("Results"), re.compile(r"\*\*(.+?)\*\*"))
    assert set(RESULT_METRICS) <= set(tables), f"Results tables found: {sorted(tables)}"
    checked = 0
    for heading, metric in RESULT_METRICS.items():
        lookup = {(r["method_label"], r["pair"]): formatted(r) for r in summary if r["metric"] == metric}
        checked += compare(tables[heading], lookup, f"README Results **{heading}**")
    assert checked == 3 * 8 * 5, f"{checked} cells checked: 3 tables of 8 methods x 5 pairs expected"


def robustness_reports() -> dict[str, Path]:
    """``dataset:reference->query`` -> its committed robustness folder (named in robustness.md)."""
    found = {}
    for folder in sorted(REPORTS.glob("robustness-*")):
        first = (folder / "robustness.md").read_text(encoding="utf-8").splitlines()[0]
        match = re.fullmatch(r"# Robustness: (\S+) \(seeds [^)]*\)", first)
        assert match, f"{folder}/robustness.md starts {first!r}"
        found[match.group(1)] = folder
    return found


def test_robustness_tables_are_the_robustness_reports():
    text = section("How much of a sequence method's score is the alignment?")
    pair_line = re.compile(r"((?:Nordland-100|Gardens Point) \S+ → \S+):")
    tables = tables_after(text, pair_line)
    reports = robustness_reports()
    assert len(tables) == 4, f"robustness tables found: {sorted(tables)}"
    for heading, table in tables.items():
        dataset = "nordland-100" if heading.startswith("Nordland") else "gardens-point"
        reference, query = heading.split(" ")[-3], heading.split(" ")[-1]
        key = f"{dataset}:{reference}->{query}"
        assert key in reports, f"README robustness table {heading!r} has no reports/robustness-* folder"
        summary = read_csv(reports[key] / "robustness_summary.csv")
        lookup = {(r["name"], r["condition"]): formatted(r) for r in summary if r["metric"] == "auc_pr"}
        assert compare(table, lookup, f"README robustness {heading!r}") == 6 * 7


@pytest.mark.parametrize(
    "edit",
    [lambda cell: "0.999" if cell != "0.999" else "0.998", lambda cell: cell.replace("±", "+/-") or "x"],
)
def test_an_edited_cell_is_caught(edit):
    summary = read_csv(REPORTS / "sweep-results" / "summary.csv")
    table = tables_after(section("Results"), re.compile(r"\*\*(.+?)\*\*"))["auc_pr"]
    lookup = {(r["method_label"], r["pair"]): formatted(r) for r in summary if r["metric"] == "auc_pr"}
    edited = [row[:] for row in table]
    edited[3][2] = edit(edited[3][2])
    with pytest.raises(AssertionError, match="README"):
        compare(edited, lookup, "README edited")
