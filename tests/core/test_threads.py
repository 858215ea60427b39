"""The thread policy (set once per run, recorded in config.json) and the warm-up's reuse of decoding."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import cv2
import numpy as np
import pytest
from click.testing import CliRunner
from helpers import BIN, method_args

import vprbench.run.runner as runner
from vprbench.algorithms.resize import Preprocess
from vprbench.api.method import MatchResult, Method
from vprbench.cli.main import cli
from vprbench.core import threads as thr
from vprbench.core.registry import register_method
from vprbench.run.testing import hard_pair

SEEN: list[dict] = []


@register_method
class ThreadProbe(Method):
    """Records, inside each pass, the pools it runs under and the images it was given."""

    name = "test-thread-probe"

    def preprocess(self):
        return Preprocess(width=8, height=4)

    def extract(self, images, traverse, role):
        import torch  # imported by the method, as torch-based methods do

        SEEN.append(
            {
                "stage": "extract",
                "role": role,
                "images": id(images),
                "torch": torch.get_num_threads(),
                "opencv": cv2.getNumThreads(),
                "cpu_count": os.cpu_count(),
                "omp": os.environ.get("OMP_NUM_THREADS"),
            }
        )
        return images.reshape(len(images), -1).astype(np.float32)

    def fit(self, reference_features):
        SEEN.append({"stage": "fit"})

    def match(self, ref, query):
        return MatchResult.from_scores(-np.abs(query[:, None, :] - ref[None, :, :]).sum(-1))


@pytest.fixture(autouse=True)
def _clear():
    SEEN.clear()


@pytest.mark.parametrize("threads", [1, 2])
def test_pools_are_set_inside_the_run_recorded_and_restored(threads):
    import torch

    before = (torch.get_num_threads(), cv2.getNumThreads(), os.cpu_count(), os.environ.get("OMP_NUM_THREADS"))
    run = runner.run_method("test-thread-probe", {}, hard_pair(), warmup=1, repeats=2, threads=threads)
    extracts = [s for s in SEEN if s["stage"] == "extract"]
    assert len(extracts) == 6
    # the timed passes (after the warm-up) run with every pool at the count asked for
    for seen in extracts[2:]:
        assert (seen["torch"], seen["opencv"], seen["cpu_count"], seen["omp"]) == (threads,) * 3 + (
            str(threads),
        )
    record = run.settings["threads"]
    assert record["policy"] == "fixed" and record["threads"] == threads
    assert record["torch"] == threads and record["opencv"] == threads
    assert record.get("blas", threads) == threads
    after = (torch.get_num_threads(), cv2.getNumThreads(), os.cpu_count(), os.environ.get("OMP_NUM_THREADS"))
    assert after == before


def test_auto_threads_leave_out_the_busy_cores(monkeypatch):
    monkeypatch.setattr(thr, "cpu_count", lambda: 4)
    monkeypatch.setattr(thr, "_own_load", lambda: 0.0)
    monkeypatch.setattr(thr, "_loadavg_now", lambda: (0.1, 0))
    assert thr.auto_threads() == {"policy": "auto", "threads": 4, "cores": 4, "busy_cores": 0}
    monkeypatch.setattr(thr, "_loadavg_now", lambda: (1.0, 0))  # one busy process for a while
    assert thr.auto_threads()["threads"] == 3
    monkeypatch.setattr(thr, "_loadavg_now", lambda: (1.0, 2))  # two more just started: the load lags
    assert thr.auto_threads()["threads"] == 2
    monkeypatch.setattr(thr, "_own_load", lambda: 1.0)  # the load this process's own earlier runs made
    assert thr.auto_threads()["threads"] == 2
    monkeypatch.setattr(thr, "_loadavg_now", lambda: (1.0, 0))
    assert thr.auto_threads()["threads"] == 4
    monkeypatch.setattr(thr, "_loadavg_now", lambda: (9.0, 3))  # never fewer than one thread
    assert thr.auto_threads() == {"policy": "auto", "threads": 1, "cores": 4, "busy_cores": 8}
    # a record chosen once (a compare's) is used as it is
    assert thr.resolve_threads({"policy": "auto", "threads": 3}) == {"policy": "auto", "threads": 3}


def test_own_load_is_small_for_a_fresh_process_and_bounded():
    own = thr._own_load()
    assert 0.0 <= own <= thr.cpu_count() + 0.5


def test_run_without_threads_uses_every_core_whatever_the_load(monkeypatch):
    monkeypatch.setattr(thr, "busy_cores", lambda: 64)  # a loaded machine changes nothing by default
    run = runner.run_method("test-thread-probe", {}, hard_pair(), warmup=0, repeats=1)
    record = run.settings["threads"]
    assert record["policy"] == "cores" and record["threads"] == thr.cpu_count()
    assert all(s["torch"] == thr.cpu_count() for s in SEEN if s["stage"] == "extract")


def test_threads_auto_uses_the_automatic_count(monkeypatch):
    monkeypatch.setattr(
        thr, "auto_threads", lambda: {"policy": "auto", "threads": 1, "cores": 2, "busy_cores": 1}
    )
    run = runner.run_method("test-thread-probe", {}, hard_pair(), warmup=0, repeats=1, threads="auto")
    assert run.settings["threads"]["policy"] == "auto"
    assert all(s["torch"] == 1 and s["opencv"] == 1 for s in SEEN if s["stage"] == "extract")


def test_warmup_decodes_once_and_trains_every_pass(monkeypatch):
    calls = []
    real = runner.load_traverse

    def counting(trav, prep, **kw):
        calls.append(trav.name)
        return real(trav, prep, **kw)

    monkeypatch.setattr(runner, "load_traverse", counting)
    runner.run_method("test-thread-probe", {}, hard_pair(), warmup=2, repeats=3, use_cache=False)
    assert len(calls) == 2  # reference and query, decoded and resized once for all five passes
    extracts = [s for s in SEEN if s["stage"] == "extract"]
    assert len({s["images"] for s in extracts if s["role"] == "reference"}) == 1  # the same arrays
    assert len({s["images"] for s in extracts if s["role"] == "query"}) == 1
    assert sum(s["stage"] == "fit" for s in SEEN) == 5  # training is timed, so every pass trains


def test_cli_run_records_the_threads_in_config_json(tmp_path):
    out = tmp_path / "run"
    args = ["run", "--method", "sad", "--dataset", "synthetic", "--set", "dataset.n=30"]
    res = CliRunner().invoke(cli, args + ["--threads", "1", "--output", str(out), "--warmup", "0"])
    assert res.exit_code == 0, res.output
    record = json.loads((out / "config.json").read_text())["threads"]
    assert record["policy"] == "fixed" and record["threads"] == 1 and record["opencv"] == 1
    for value in ("0", "two"):
        bad = CliRunner().invoke(cli, args + ["--threads", value, "--output", str(tmp_path / "bad")])
        assert bad.exit_code != 0 and "--threads" in bad.output and not (tmp_path / "bad").exists()


@pytest.mark.subprocess
def test_compare_refuses_threads_where_the_runs_choose_their_own(tmp_path):
    args = ["compare", "--method", "sad", "--dataset", "synthetic", "--set", "dataset.n=30", "--threads", "1"]
    for extra in (["--robustness"], ["--workers", "2"]):
        res = CliRunner().invoke(cli, args + extra + ["--output", str(tmp_path / "c")])
        assert res.exit_code != 0 and "drop --threads" in res.output and "Traceback" not in res.output
        assert not (tmp_path / "c").exists()


@pytest.mark.slow
def test_compare_runs_every_method_with_the_threads_chosen_once(tmp_path, monkeypatch):
    chosen = iter([{"policy": "auto", "threads": 1, "cores": 2, "busy_cores": 1}])
    monkeypatch.setattr(thr, "auto_threads", lambda: next(chosen))  # a second choice would raise
    args = [
        "compare",
        *method_args("sad", "seqslam"),
        "--dataset",
        "synthetic",
        "--threads",
        "auto",
    ]
    res = CliRunner().invoke(
        cli, args + ["--set", "dataset.n=40", "--warmup", "0", "--output", str(tmp_path / "c")]
    )
    assert res.exit_code == 0, res.output
    records = [
        json.loads(p.read_text())["threads"] for p in sorted((tmp_path / "c").glob("cells/*/config.json"))
    ]
    assert len(records) == 2 and all(r["policy"] == "auto" and r["threads"] == 1 for r in records)


def test_openmp_threads_wait_passively_unless_the_user_chose(monkeypatch):
    monkeypatch.delenv("OMP_WAIT_POLICY", raising=False)
    assert thr.thread_env(3) == {var: "3" for var in thr.THREAD_VARS} | {"OMP_WAIT_POLICY": "PASSIVE"}
    assert "OMP_WAIT_POLICY" not in os.environ  # the environment for a worker leaves this one alone
    assert thr.set_wait_policy() == "PASSIVE" and os.environ["OMP_WAIT_POLICY"] == "PASSIVE"
    monkeypatch.setenv("OMP_WAIT_POLICY", "active")  # the user's choice is kept, everywhere
    assert thr.set_wait_policy() == "active" and os.environ["OMP_WAIT_POLICY"] == "active"
    assert thr.thread_env(1)["OMP_WAIT_POLICY"] == "active"
    run = runner.run_method("test-thread-probe", {}, hard_pair(), warmup=0, repeats=1, threads=1)
    assert run.settings["threads"]["omp_wait_policy"] == "active"
    monkeypatch.delenv("OMP_WAIT_POLICY")  # a run in a process nobody set it in sets it (for torch)
    run = runner.run_method("test-thread-probe", {}, hard_pair(), warmup=0, repeats=1, threads=1)
    assert run.settings["threads"]["omp_wait_policy"] == "PASSIVE"


@pytest.mark.subprocess
@pytest.mark.parametrize("chosen", [None, "active"])
def test_the_console_entry_sets_the_wait_policy_each_run_records(tmp_path, chosen):
    """A fresh ``vprbench`` process: passive before any command imports torch, or the user's value."""
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    if chosen:
        env["OMP_WAIT_POLICY"] = chosen
    out = tmp_path / "run"
    args = ["run", "--method", "sad", "--dataset", "synthetic", "--set", "dataset.n=20", "--warmup", "0"]
    proc = subprocess.run(
        [str(BIN / "vprbench"), *args, "--output", str(out)], env=env, capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr
    record = json.loads((out / "config.json").read_text())["threads"]
    assert record["omp_wait_policy"] == (chosen or "PASSIVE")
    assert record["policy"] == "cores" and record["threads"] == thr.cpu_count()


TRAIN = """
import hashlib, sys
import numpy as np, torch
from vprbench.api.torchtrain import adam_full_batch, causal_windows, rnn_classifier
torch.set_num_threads(2)
codes = (np.random.default_rng(0).random((100, 64)) < 0.5).astype(np.float32)
net = rnn_classifier(64, 100, 512, 100, 0, "cpu")
x, labels, loss = causal_windows(codes, 10, "cpu"), torch.arange(100), torch.nn.CrossEntropyLoss()
adam_full_batch(net.parameters(), lambda: loss(net(x), labels), 3, 1e-3)
print(hashlib.sha256(b"".join(p.detach().numpy().tobytes() for p in net.parameters())).hexdigest())
"""


@pytest.mark.slow
@pytest.mark.subprocess
def test_the_wait_policy_changes_no_bit_of_a_trained_network():
    """flynet+rnn's training at Nordland-100's sizes on two threads, spinning or passive: the same
    weights (the policy is read when torch loads, so each is a fresh process; both run at once)."""
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", TRAIN],
            env={k: v for k, v in os.environ.items() if k not in thr.THREAD_VARS}
            | {"OMP_WAIT_POLICY": policy},
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for policy in ("ACTIVE", "PASSIVE")
    ]
    outputs = [proc.communicate(timeout=300) for proc in procs]
    assert all(proc.returncode == 0 for proc in procs), [err for _, err in outputs]
    digests = {out.strip() for out, _ in outputs}
    assert len(digests) == 1 and len(next(iter(digests))) == 64
