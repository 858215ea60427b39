"""Help where a user is stuck: 'did you mean' for names, hints that name the fix, and a compare that
never silently drops a method given twice."""

from __future__ import annotations

from pathlib import Path

import pytest
from helpers import assert_user_error, method_args, run_cli

from vprbench.core.suggest import close_names, did_you_mean


def test_close_names_ignore_case_and_dashes_and_say_nothing_when_far() -> None:
    assert close_names("gardens_point", ["gardens-point", "nordland"]) == ["gardens-point"]
    assert close_names("SAD", ["sad", "mpf"]) == ["sad"]
    assert close_names("xyzzy", ["sad", "mpf"]) == []
    assert did_you_mean("sda", ["sad", "seqslam"]) == " (did you mean 'sad'?)"
    assert did_you_mean(None, ["sad"]) == ""


@pytest.mark.parametrize(
    "args, needle",
    [
        (("run", "--method", "sda"), "unknown method 'sda' (did you mean 'sad'?)"),
        (("run", "--dataset", "gardens_point"), "(did you mean 'gardens-point'?)"),
        (("run", "--dataset", "synthetic", "--set", "nn=3"), "no such option (did you mean 'n'?)"),
        (("run", "--dataset", "synthetic", "--set", "method.patc=3"), "(did you mean 'patch'?)"),
        (("run", "--dataset", "synthetic", "--set", "dataset.nn=3"), "(did you mean 'n'?)"),
        (
            ("run", "--dataset", "synthetic", "--reference", "refrence", "--query", "query"),
            "(did you mean 'reference'?)",
        ),
    ],
)
def test_mistyped_names_get_a_suggestion(capsys, args, needle) -> None:
    code, _, err = run_cli(capsys, *args)
    assert_user_error(code, err, needle)


def test_a_traverse_name_without_dataset_names_the_dataset_that_has_it(capsys, tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    code, _, err = run_cli(capsys, "run", "--reference", "summer", "--query", "winter", "--tolerance", "1")
    assert_user_error(code, err, "--reference 'summer' is not a folder", "add --dataset nordland-100")


def test_out_of_range_ground_truth_names_the_clip_option(capsys, tiny_folders, tmp_path) -> None:
    ref, qry = tiny_folders
    gt = tmp_path / "gt.csv"
    gt.write_text("query_index,ref_index\n" + "".join(f"{i},{i + 3}\n" for i in range(12)))
    args = ("run", "--reference", str(ref), "--query", str(qry), "--ground-truth", str(gt), "--warmup", "0")
    code, _, err = run_cli(capsys, *args, "--output", str(tmp_path / "a"))
    assert_user_error(code, err, "names reference 12", "--clip-ground-truth")
    code, _, err = run_cli(capsys, *args, "--clip-ground-truth", "--output", str(tmp_path / "b"))
    assert code == 0, err  # the fix the message names works


def test_compare_refuses_a_method_given_twice(capsys, tmp_path: Path) -> None:
    code, _, err = run_cli(
        capsys,
        "compare",
        *method_args("sad", "sad"),
        "--dataset",
        "synthetic",
        "--output",
        str(tmp_path / "c"),
    )
    assert_user_error(code, err, "--method sad is given more than once")
    assert not (tmp_path / "c").exists()


def test_third_party_warnings_stay_out_unless_verbose(capsys, tmp_path: Path, monkeypatch) -> None:
    import warnings

    import vprbench.run.runner

    original = vprbench.run.runner.run_method

    def chatty(*args, **kwargs):
        # as Dask's scheduler says it, from inside the library
        warnings.warn_explicit(
            "Port 8787 is already in use.", UserWarning, "node.py", 1, module="distributed.node"
        )
        warnings.warn("vprbench's own warning")
        return original(*args, **kwargs)

    monkeypatch.setattr(vprbench.run.runner, "run_method", chatty)
    monkeypatch.delenv("VPRBENCH_VERBOSE", raising=False)
    args = ("run", "--method", "sad", "--dataset", "synthetic", "--set", "n=20", "--warmup", "0")
    with warnings.catch_warnings():
        code, _, err = run_cli(capsys, *args, "--output", str(tmp_path / "a"))
    assert code == 0, err
    assert "Port 8787" not in err and "vprbench's own warning" in err
    monkeypatch.setenv("VPRBENCH_VERBOSE", "")  # restored after the test
    with warnings.catch_warnings():
        code, _, err = run_cli(capsys, "--verbose", *args, "--output", str(tmp_path / "b"))
    assert code == 0 and "warning: Port 8787 is already in use." in err, err
