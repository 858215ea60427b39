"""The plugin kit: `vprbench.api` is the one import of a plugin. The built-ins import vprbench only
through it (and pure kernels), the example plugin in examples/ loads through an entry point as a
third-party package's would and passes the conformance checks, and one SequenceBackEnd serves every
method with a SeqSLAM back end."""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import vprbench.api as api
from vprbench.core.registry import get_method, list_methods, method_class

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "kit_plugin.py"
PLUGIN_FILES = sorted((ROOT / "vprbench" / "methods").glob("*.py")) + sorted(
    (ROOT / "vprbench" / "datasets").glob("*.py")
)


def vprbench_imports(path: Path) -> list[tuple[str, list[str]]]:
    """(module, names) of every ``from vprbench... import`` and ``import vprbench...`` in the file."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "vprbench":
            found.append((node.module, [a.name for a in node.names]))
        elif isinstance(node, ast.Import):
            found += [(a.name, []) for a in node.names if a.name.split(".")[0] == "vprbench"]
    return found


def allowed(module: str, package: str) -> bool:
    """The kit, its modules, pure kernels, a module of the plugin's own package (its helpers), or
    what a run records (``results/``, a floor above the kit: the frame names other tools know,
    which external-descriptors matches hloc's files by)."""
    return (
        module == "vprbench.api"
        or module.startswith(("vprbench.api.", "vprbench.algorithms", "vprbench.results."))
        or module.startswith(f"vprbench.{package}.")
    )


@pytest.mark.parametrize("path", [p for p in PLUGIN_FILES if p.name != "__init__.py"], ids=lambda p: p.name)
def test_builtin_plugins_import_vprbench_only_through_the_kit(path):
    package = path.parent.name
    bad = [m for m, _ in vprbench_imports(path) if not allowed(m, package)]
    assert not bad, (
        f"{path.name} imports {bad}: import from vprbench.api (add the name there if it is missing)"
    )


def test_the_example_imports_the_kit_alone():
    assert {m for m, _ in vprbench_imports(EXAMPLE)} == {"vprbench.api"}


def test_every_kit_name_resolves_and_the_issue_names_are_there():
    need = {"Method", "MatchResult", "Option", "Preprocess", "register_method", "Dataset", "Traverse"}
    need |= {"GroundTruth", "register_dataset", "SequenceBackEnd", "PatchNormalised", "UserError"}
    assert need <= set(api.__all__)
    assert all(hasattr(api, name) for name in api.__all__)
    assert len(set(api.__all__)) == len(api.__all__)


def test_every_seqslam_back_end_goes_through_sequence_back_end():
    seq = [n for n in list_methods() if n == "seqslam" or n.endswith("+seqslam")]
    external = [n for n in list_methods() if n.startswith("external-")]
    assert seq and external
    for name in seq + external:
        assert issubclass(method_class(name), api.SequenceBackEnd), name
    # the back end is optional for the external methods: off, nothing is unmatched and 1 frame is enough
    off = get_method("external-similarity", similarity="unused.npy")
    on = get_method("external-similarity", similarity="unused.npy", backend="seqslam", ds=10)
    assert (off.min_length(), off.max_unmatched(50)) == (1, 0)
    assert on.min_length() == get_method("seqslam").min_length() == 11  # ds + 1 frames
    assert on.max_unmatched(50) == 10  # ds/2 at either end


def test_back_end_options_are_checked_across_each_other():
    with pytest.raises(api.UserError, match="vmin <= vmax"):
        get_method("flynet+seqslam", vmin=1.5, vmax=1.0)
    with pytest.raises(api.UserError, match="vmin <= vmax"):
        get_method("external-similarity", similarity="unused.npy", vmin=1.5, vmax=1.0)


RUN = """
import json
from vprbench.core.registry import list_methods, method_class
from vprbench.run.testing import run_checks
names = [n for n in list_methods() if n.startswith("example-")]
results = run_checks(names)
failed = [[r.name, r.check, r.error] for r in results if not r.passed]
module = method_class(names[0]).__module__ if names else None
print(json.dumps({"names": names, "module": module, "n": len(results), "failed": failed}))
"""


@pytest.mark.slow
def test_the_example_loads_as_a_third_party_plugin_and_passes_conformance(tmp_path):
    """An installed package is found through its dist-info's entry points: the same folder layout
    pip writes, on PYTHONPATH, with the example module importable beside it."""
    dist = tmp_path / "site" / "kit_example-0.0.1.dist-info"
    dist.mkdir(parents=True)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: kit-example\nVersion: 0.0.1\n")
    (dist / "entry_points.txt").write_text("[vprbench.methods]\nexample = kit_plugin\n")
    path = os.pathsep.join([str(tmp_path / "site"), str(EXAMPLE.parent)])
    env = {**os.environ, "PYTHONPATH": path + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.run(
        [sys.executable, "-c", RUN], capture_output=True, text=True, env=env, cwd=tmp_path, timeout=600
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["names"] == ["example-cosine", "example-cosine+seqslam"] and out["module"] == "kit_plugin"
    assert out["n"] >= 10 and out["failed"] == [], out["failed"]


def test_the_kit_imports_no_heavy_library():
    """A plugin's one import stays light: torch, OpenCV and matplotlib load only where used."""
    heavy = "('torch', 'cv2', 'matplotlib')"
    code = f"import sys, vprbench.api; print(sorted(m for m in {heavy} if m in sys.modules))"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "[]", proc.stdout + proc.stderr
