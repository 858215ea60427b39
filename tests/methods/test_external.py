"""external-descriptors, external-similarity, external-command: outside methods, same evaluator."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import METRICS, pair_args

from vprbench.algorithms.descriptors import descriptor_similarity
from vprbench.algorithms.patchnorm import patch_normalise
from vprbench.algorithms.resize import Preprocess
from vprbench.api.command import group_alive
from vprbench.core.errors import UserError
from vprbench.core.registry import get_dataset, get_method
from vprbench.data.dataset import folder_pair
from vprbench.data.images import load_traverse
from vprbench.methods.external_command import THUMBS_SCRIPT
from vprbench.run.runner import run_method

pytestmark = pytest.mark.usefixtures("own_cache")


@pytest.fixture(scope="module")
def nordland_pair():
    return get_dataset("nordland-100").pair("summer", "winter")


@pytest.fixture
def tiny_pair(tiny_folders):
    return folder_pair(*tiny_folders, tolerance=0)


def save(path: Path, array) -> str:
    np.save(path, np.asarray(array))
    return str(path)


def descriptor_files(folder: Path, ref, query) -> dict[str, str]:
    """external-descriptors' options naming the reference and query descriptors saved in ``folder``."""
    ref_file, query_file = save(folder / "r.npy", ref), save(folder / "q.npy", query)
    return {"ref_descriptors": ref_file, "query_descriptors": query_file}


def front_end(pair, interpolation: str):
    """The sad/seqslam front end as an outside tool would write it: patch-normalised 64x32, flat."""
    prep = Preprocess(width=64, height=32, interpolation=interpolation)
    return [patch_normalise(load_traverse(t, prep)).reshape(len(t), -1) for t in (pair.reference, pair.query)]


def builtin_features(pair, name: str):
    """The front end of the built-in method ``name`` (its defaults) as an outside tool would write it."""
    method = get_method(name)
    method.setup()
    prep = method.preprocess()
    return [
        np.asarray(method.extract(load_traverse(t, prep), t, role)).reshape(len(t), -1)
        for t, role in ((pair.reference, "reference"), (pair.query, "query"))
    ]


def test_descriptors_from_outside_give_the_metrics_of_sad(nordland_pair, tmp_path):
    ref, query = builtin_features(nordland_pair, "sad")
    config = {**descriptor_files(tmp_path, ref, query), "metric": "l1"}
    outside = run_method("external-descriptors", config, nordland_pair, warmup=0)
    builtin = run_method("sad", {}, nordland_pair, warmup=0)
    assert {k: outside.metrics[k] for k in METRICS} == {k: builtin.metrics[k] for k in METRICS}
    np.testing.assert_array_equal(outside.result.best, builtin.result.best)
    assert outside.timing["extract_s"] > 0 and outside.timing["match_s"] > 0
    assert outside.metrics["recall_at_1"] < 1  # summer -> winter is not trivial: a real comparison


def test_descriptors_with_seqslam_back_end_give_the_metrics_of_seqslam(nordland_pair, tmp_path):
    ref, query = builtin_features(nordland_pair, "seqslam")
    config = {**descriptor_files(tmp_path, ref, query), "metric": "l1", "backend": "seqslam"}
    outside = run_method("external-descriptors", config, nordland_pair, warmup=0)
    builtin = run_method("seqslam", {}, nordland_pair, warmup=0)
    assert {k: outside.metrics[k] for k in METRICS} == {k: builtin.metrics[k] for k in METRICS}
    assert (outside.result.best == -1).sum() == outside.method.max_unmatched(100) == 10


def test_cosine_and_l2_scores(tiny_pair, tmp_path):
    rng = np.random.default_rng(1)
    ref = rng.normal(size=(12, 5))
    query = ref * rng.uniform(0.5, 3.0, size=(12, 1)) + rng.normal(scale=0.05, size=(12, 5))
    files = descriptor_files(tmp_path, ref, query)
    cos = run_method("external-descriptors", files, tiny_pair, warmup=0).result.scores
    rn = ref / np.linalg.norm(ref, axis=1, keepdims=True)
    qn = query / np.linalg.norm(query, axis=1, keepdims=True)
    np.testing.assert_allclose(cos, qn @ rn.T, rtol=1e-6, atol=1e-6)
    l2 = run_method("external-descriptors", {**files, "metric": "l2"}, tiny_pair, warmup=0).result.scores
    np.testing.assert_allclose(l2, -np.linalg.norm(query[:, None] - ref[None], axis=2), rtol=1e-5)
    # scaled queries: cosine ignores the scale, so every place is found; L2 does not
    assert (cos.argmax(axis=1) == np.arange(12)).all()


def test_npz_csv_and_keys(tiny_pair, tmp_path):
    ref = np.eye(12, 7, dtype=np.float32) + 0.1
    np.savez(tmp_path / "both.npz", ref=ref, query=ref)
    np.savetxt(tmp_path / "q.csv", ref, delimiter=",")
    config = {"ref_descriptors": f"{tmp_path / 'both.npz'}:ref", "query_descriptors": str(tmp_path / "q.csv")}
    res = run_method("external-descriptors", config, tiny_pair, warmup=0).result
    assert res.best.tolist()[:7] == list(range(7))
    with pytest.raises(UserError, match="holds arrays"):
        run_method(
            "external-descriptors",
            {**config, "ref_descriptors": str(tmp_path / "both.npz")},
            tiny_pair,
            warmup=0,
        )


@pytest.mark.parametrize(
    "bad, message",
    [
        (np.zeros((11, 4)), "has 11 rows but the reference traverse 'ref' has 12 images"),
        (np.zeros((12, 3)), "dimensions differ: reference 3, query 4"),
        (np.zeros(12), r"shape \(12,\); expected \(12, D\)"),
        (np.where(np.arange(48).reshape(12, 4) == 21, np.nan, 1.0), r"1 row\(s\) hold NaN or inf \(rows 5\)"),
        (np.array([None] * 12, dtype=object), "could not read"),
    ],
)
def test_descriptor_errors_are_one_line_user_errors(tiny_pair, tmp_path, bad, message):
    if bad.dtype == object:
        np.save(tmp_path / "r.npy", bad, allow_pickle=True)
    else:
        save(tmp_path / "r.npy", bad)
    config = {
        "ref_descriptors": str(tmp_path / "r.npy"),
        "query_descriptors": save(tmp_path / "q.npy", np.ones((12, 4))),
    }
    with pytest.raises(UserError, match=message) as err:
        run_method("external-descriptors", config, tiny_pair, warmup=0)
    assert "\n" not in str(err.value)


def test_missing_options_and_files_name_the_option(tiny_pair, tmp_path):
    with pytest.raises(UserError, match="ref_descriptors"):
        run_method("external-descriptors", {}, tiny_pair, warmup=0)
    with pytest.raises(UserError, match="query_descriptors: file .* does not exist"):
        run_method(
            "external-descriptors",
            {
                "ref_descriptors": save(tmp_path / "r.npy", np.ones((12, 2))),
                "query_descriptors": str(tmp_path / "nope.npy"),
            },
            tiny_pair,
        )
    with pytest.raises(UserError, match="metric.* must be one of"):
        get_method("external-descriptors", metric="hamming")


def test_similarity_file_orientation_and_distances(tiny_pair, tmp_path):
    rng = np.random.default_rng(2)
    sim = rng.uniform(size=(12, 12)) + 2 * np.eye(12)
    res = run_method("external-similarity", {"similarity": save(tmp_path / "s.npy", sim)}, tiny_pair).result
    np.testing.assert_allclose(res.scores, sim, rtol=1e-6)
    assert (res.best == np.arange(12)).all()
    dist = run_method(
        "external-similarity",
        {"similarity": save(tmp_path / "d.npy", -sim), "higher_is_better": False},
        tiny_pair,
    ).result
    assert (dist.best == np.arange(12)).all()


def test_similarity_shape_errors(tiny_folders, tmp_path):
    pair = folder_pair(*tiny_folders, tolerance=0)
    sub = type(pair)(
        pair.dataset,
        pair.reference,
        pair.query.subset(range(5)),
        pair.ground_truth.__class__.frame_tolerance(5, 12, 0, query_to_ref=np.arange(5)),
    )
    ref_by_query = np.random.default_rng(0).uniform(size=(12, 5))
    with pytest.raises(UserError, match="reference x query.*transpose=true"):
        run_method("external-similarity", {"similarity": save(tmp_path / "t.npy", ref_by_query)}, sub)
    ok = run_method("external-similarity", {"similarity": str(tmp_path / "t.npy"), "transpose": True}, sub)
    np.testing.assert_allclose(ok.result.scores, ref_by_query.T, rtol=1e-6)
    with pytest.raises(UserError, match="has 4 columns"):
        run_method("external-similarity", {"similarity": save(tmp_path / "w.npy", np.ones((5, 4)))}, sub)


# ---- external-command -------------------------------------------------------------------------

COUNTING = (
    THUMBS_SCRIPT
    + """
import os
with open(sys.argv[3], "a") as fh:  # the folder of the first image: which traverse this call saw
    fh.write(os.path.basename(os.path.dirname(next(filter(None, paths)))) + "\\n")
"""
)


def counting_command(tmp_path: Path) -> tuple[str, Path]:
    script = tmp_path / "net.py"
    script.write_text(COUNTING)
    calls = tmp_path / "calls.txt"
    return f"{sys.executable} {script} {{images}} {{out}} {calls}", calls


@pytest.mark.slow
def test_command_runs_once_per_traverse_and_is_cached(tiny_pair, tmp_path):
    command, calls = counting_command(tmp_path)
    first = run_method("external-command", {"command": command}, tiny_pair, warmup=1, repeats=2)
    assert calls.read_text().split() == ["ref", "query"]  # warm-up ran it; repeats were cached
    assert (first.result.best == np.arange(12)).all()
    stage = first.timing["stages"]["extract/command"]["median"]
    assert 0 < stage <= first.timing["extract_s"]  # its time is reported as extraction
    again = run_method("external-command", {"command": command}, tiny_pair, warmup=0)
    assert len(calls.read_text().split()) == 2 and again.metrics == first.metrics
    run_method("external-command", {"command": command, "cache": False}, tiny_pair, warmup=0)
    assert len(calls.read_text().split()) == 4


@pytest.mark.slow
def test_command_descriptors_equal_the_descriptor_files(tiny_pair, tmp_path):
    command, _ = counting_command(tmp_path)
    via_command = run_method("external-command", {"command": command}, tiny_pair, warmup=0)
    entries = sorted((tmp_path / "cache" / "external-command").glob("*/meta.json"))
    metas = {json.loads(p.read_text())["traverse"]: p.parent / "descriptors.npy" for p in entries}
    files = {"ref_descriptors": str(metas["ref"]), "query_descriptors": str(metas["query"])}
    via_files = run_method("external-descriptors", files, tiny_pair, warmup=0)
    np.testing.assert_array_equal(via_command.result.scores, via_files.result.scores)


def test_command_on_in_memory_frames(tmp_path):
    pair = get_dataset("synthetic", n=12).pair()
    command, calls = counting_command(tmp_path)
    run = run_method("external-command", {"command": command}, pair, warmup=0)
    assert run.result.best.shape == (12,) and calls.read_text().split() == ["frames", "frames"]


@pytest.mark.parametrize(
    "command, message",
    [
        (
            "{python} -c 'import sys; sys.exit(\"no weights here\")' {out}",
            "exited with status 1.*no weights here",
        ),
        ("{python} -c 'pass' {out}", "wrote no {out} file"),
        ("{python} -c 'import numpy, sys; numpy.save(sys.argv[1], numpy.ones((3, 2)))' {out}", "has 3 rows"),
        ("no-such-program-vprbench {out}", "not found"),
    ],
)
def test_command_failures_are_user_errors(tiny_pair, command, message):
    command = command.replace("{python}", sys.executable)
    with pytest.raises(UserError, match=message):
        run_method("external-command", {"command": command}, tiny_pair, warmup=0)


def test_command_template_is_checked():
    with pytest.raises(UserError, match="unknown placeholder {img}"):
        get_method("external-command", command="net {img} {out}")
    with pytest.raises(UserError, match="must contain {out}"):
        get_method("external-command", command="net {images}")
    with pytest.raises(UserError, match="needs --set command"):
        get_method("external-command").setup()


def test_descriptor_similarity_self_match_is_exact():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(50, 64)).astype(np.float32)
    for metric in ("cosine", "l2", "l1"):
        assert (descriptor_similarity(x, x, metric).argmax(axis=1) == np.arange(50)).all()


def test_cli_run_with_outside_descriptors(tmp_path, capsys, monkeypatch):
    """The README's worked example: descriptors from a file give a run folder with metrics and timing."""
    from vprbench.cli import main as cli

    ref, query = front_end(get_dataset("nordland-100").pair("summer", "fall"), "area")
    out = tmp_path / "run"
    monkeypatch.setattr(
        sys,
        "argv",
        [
            "vprbench",
            "run",
            "--method",
            "external-descriptors",
            "--dataset",
            "nordland-100",
            "--reference",
            "summer",
            "--query",
            "fall",
            "--set",
            f"ref_descriptors={save(tmp_path / 'r.npy', ref)}",
            "--set",
            f"query_descriptors={save(tmp_path / 'q.npy', query)}",
            "--set",
            "metric=l1",
            "--output",
            str(out),
        ],
    )
    try:
        cli.main()
    except SystemExit as exc:
        assert exc.code in (0, None), capsys.readouterr().err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["recall_at_1"] == 1.0 and metrics["timing"]["extract_s"] > 0
    config = json.loads((out / "config.json").read_text())
    assert "external-descriptors" in json.dumps(config)


# ---- declared options, hardening (issue 12) ---------------------------------------------------

EXTERNAL = ("external-descriptors", "external-similarity", "external-command")


@pytest.mark.parametrize("name", EXTERNAL)
def test_options_are_declared_with_docs_ranges_and_choices(name):
    from vprbench.core.registry import method_class

    options = method_class(name).describe()["options"]
    for key, spec in options.items():
        assert spec["doc"], key
        default = spec["default"]
        numeric = isinstance(default, (int, float)) and not isinstance(default, bool)
        if numeric or key in ("backend", "metric"):
            assert spec["range"], key
    assert options["backend"]["range"] == "{none, seqslam}"
    method = get_method(name)
    assert set(vars(method)) == {"config", "opts", "seed", "timer"}  # check_config sets no state
    assert method_class(name).seeded is False and not method_class(name).sequential


def test_seqslam_back_end_makes_the_instance_sequential():
    method = get_method("external-similarity", backend="seqslam")
    method.setup()
    assert method.sequential is True


@pytest.mark.parametrize("value", [0, -1, float("nan"), float("inf")])
def test_timeout_must_be_positive_and_finite(value):
    with pytest.raises(UserError, match="timeout"):
        get_method("external-command", command="net {out}", timeout=value)
    assert get_method("external-command").config["timeout"] == 3600.0


@pytest.mark.parametrize(
    "command, message",
    [
        ("net {images} {out} {n}", "unknown placeholder {n}"),
        ("net {images} {out} {role}", "unknown placeholder {role}"),
        ("net {out:d}", r"placeholder {out:d} takes no format spec or conversion"),
        ("net {n:>99999999999} {out}", "unknown placeholder {n}"),
        ("net {images:>99999999999} {out}", "takes no format spec"),
        ("net {out!r}", r"placeholder {out!r} takes no format spec"),
    ],
)
def test_only_bare_images_and_out_are_placeholders(command, message):
    with pytest.raises(UserError, match=message) as err:
        get_method("external-command", command=command)
    assert "\n" not in str(err.value)


def test_literal_braces_reach_the_command(tiny_pair, tmp_path):
    script = tmp_path / "net.py"
    script.write_text(THUMBS_SCRIPT + "assert sys.argv[3] == '{x}', sys.argv[3]\n")
    command = f"{sys.executable} {script} {{images}} {{out}} {{{{x}}}}"
    run = run_method("external-command", {"command": command}, tiny_pair, warmup=0)
    assert (run.result.best == np.arange(12)).all()


@pytest.mark.slow
def test_a_hanging_command_times_out_and_leaves_nothing_running(tiny_pair, tmp_path):
    pgid = tmp_path / "pgid"
    command = (
        f"{sys.executable} -c 'import os, sys, time; "
        f'open(sys.argv[1], "w").write(str(os.getpgrp())); time.sleep(60)\' {pgid} {{out}}'
    )
    start = time.monotonic()
    with pytest.raises(UserError, match=r"external-command: command .*time.sleep.*timeout=1 s") as err:
        run_method("external-command", {"command": command, "timeout": 1}, tiny_pair, warmup=0)
    assert time.monotonic() - start < 10 and "\n" not in str(err.value)
    assert not group_alive(int(pgid.read_text()))


@pytest.mark.subprocess
def test_a_background_child_does_not_keep_vprbench_waiting(tiny_pair, tmp_path):
    script = tmp_path / "net.py"
    child = "subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)'])\n"
    script.write_text("import subprocess, sys\n" + child + THUMBS_SCRIPT)
    start = time.monotonic()
    config = {"command": f"{sys.executable} {script} {{images}} {{out}}", "timeout": 30}
    run = run_method("external-command", config, tiny_pair, warmup=0)
    assert (run.result.best == np.arange(12)).all() and time.monotonic() - start < 20


ODD_NAMES = [
    "Image1²2.png",
    "with space.png",
    "quote'and\"double.png",
    "new\nline.png",
    "tab\tand\rcr.png",
    "sep\u2028line.png",
    "trailing.png ",
    "ünï 画像.png",
    "{out}.png",
    "a{{b}}.png",
    "-dash.png",
    "back\\slash.png",
]


@pytest.mark.slow
def test_any_file_name_reaches_the_command(tiny_pair, tmp_path):
    """Odd names (the issue's Image1²2.jpg, spaces, quotes, newlines) give the descriptors of the images."""
    import shutil

    from vprbench.data.traverse import Traverse

    traverses = []
    for trav in (tiny_pair.reference, tiny_pair.query):
        folder = tmp_path / f"odd-{trav.name}"
        folder.mkdir()
        frames = [str(folder / name) for name in ODD_NAMES]
        for source, target in zip(trav.frames, frames):
            shutil.copyfile(source, target)
        traverses.append(Traverse(f"odd-{trav.name}", frames))
    odd = type(tiny_pair)(tiny_pair.dataset, traverses[0], traverses[1], tiny_pair.ground_truth)
    command, calls = counting_command(tmp_path)
    plain = run_method("external-command", {"command": command}, tiny_pair, warmup=0)
    renamed = run_method("external-command", {"command": command}, odd, warmup=0)
    assert len(calls.read_text().split()) == 4  # run on the odd names too, not taken from the cache
    np.testing.assert_array_equal(renamed.result.scores, plain.result.scores)


@pytest.mark.subprocess
def test_sigterm_to_vprbench_stops_the_command(tiny_folders, tmp_path):
    """`vprbench run` with a sleeping command: SIGTERM ends vprbench, and the sleeper with it."""
    pgid = tmp_path / "pgid"
    sleeper = tmp_path / "sleeper.py"
    sleeper.write_text(
        "import os, subprocess, sys, time\n"
        "subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(120)'])\n"
        "open(sys.argv[1], 'w').write(str(os.getpgrp()))\ntime.sleep(120)\n"
    )
    env = {**os.environ, "VPRBENCH_CACHE": str(tmp_path / "cache")}
    proc = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "from vprbench.cli.main import main; main()",
            "run",
            "--method",
            "external-command",
            *pair_args(tiny_folders[0], tiny_folders[1], 0),
            "--set",
            f"command={sys.executable} {sleeper} {pgid} {{out}}",
            "--output",
            str(tmp_path / "run"),
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 60
        while not (pgid.is_file() and pgid.read_text()) and time.monotonic() < deadline:
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.05)
        group = int(pgid.read_text())
        assert group_alive(group)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode != 0 and "Traceback" not in err
    assert not group_alive(group) and not (tmp_path / "run").exists()
