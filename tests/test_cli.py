"""Command lines check their --out (and budgets, seeds) before any work starts (issue 15, item 7)."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

import experiments.checks.long_run as long_run
import experiments.reproduce_paper as reproduce_paper
import experiments.studies.probe_residual as probe_residual
from agents.cli_args import (
    OutPathError,
    check_out_dir,
    check_out_file,
    fraction_arg,
    int_arg,
    out_dir_arg,
    runs_arg,
    seed_arg,
)

UNWRITABLE = "/proc/hydroservo-out"  # /proc takes no new entries, even for root


@pytest.fixture
def a_file(tmp_path: Path) -> Path:
    f = tmp_path / "taken.json"
    f.write_text("{}")
    return f


def test_out_dir_refuses_a_file_a_file_ancestor_and_an_unwritable_place(a_file: Path):
    with pytest.raises(OutPathError, match=r"^--out '.*taken\.json' is an existing file; a directory"):
        check_out_dir(a_file)
    with pytest.raises(OutPathError, match=r"^--out '.*taken\.json/sub'.*taken\.json' is an existing file"):
        check_out_dir(a_file / "sub")
    with pytest.raises(OutPathError, match=r"^--out '/proc/hydroservo-out': cannot create the directory"):
        check_out_dir(UNWRITABLE)
    with pytest.raises(OutPathError, match=r"cannot write in '/proc'"):
        check_out_dir(UNWRITABLE, create=False)


def test_out_dir_is_created_and_an_existing_one_accepted(tmp_path: Path):
    d = tmp_path / "a" / "b"
    assert check_out_dir(d) == d and d.is_dir()
    assert check_out_dir(d) == d
    assert list(d.iterdir()) == []  # the write probe leaves nothing behind
    e = tmp_path / "c"
    check_out_dir(e, create=False)
    assert not e.exists()


def test_out_file_refuses_a_directory_a_separator_a_file_ancestor_and_an_unwritable_place(tmp_path, a_file):
    with pytest.raises(OutPathError, match=r"^--out '.*' is an existing directory; a file name is wanted"):
        check_out_file(tmp_path)
    with pytest.raises(OutPathError, match=r"ends with a separator"):
        check_out_file(f"{tmp_path}/new/")
    with pytest.raises(OutPathError, match=r"taken\.json' is an existing file, not a directory"):
        check_out_file(a_file / "x.json")
    with pytest.raises(OutPathError, match=r"cannot write in '/proc'"):
        check_out_file(UNWRITABLE + ".json")
    with pytest.raises(OutPathError, match=r"exists already"):
        check_out_file(a_file, overwrite=False)
    assert check_out_file(a_file) == a_file  # overwriting a result file is the default


def test_out_file_may_sit_in_missing_directories_and_creates_nothing(tmp_path: Path):
    f = tmp_path / "new" / "deeper" / "r.json"
    assert check_out_file(f) == f
    assert not (tmp_path / "new").exists() and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("bad", [None, 3, b"/tmp/x", ""])
def test_out_paths_of_the_wrong_type(bad):
    with pytest.raises(OutPathError, match=r"must be a"):
        check_out_file(bad)
    with pytest.raises(OutPathError, match=r"must be a"):
        check_out_dir(bad)


def test_argparse_types_name_the_path_and_the_range(a_file):
    with pytest.raises(argparse.ArgumentTypeError, match=r"^'.*taken\.json' is an existing file"):
        out_dir_arg(str(a_file))
    with pytest.raises(argparse.ArgumentTypeError, match=r"^-1 is outside the allowed range \[0, 4294967295"):
        seed_arg("-1")
    with pytest.raises(argparse.ArgumentTypeError, match=r"'1\.5' is not an integer seed"):
        seed_arg("1.5")
    with pytest.raises(argparse.ArgumentTypeError, match=r"^0 is outside the allowed range \[1, inf\)"):
        int_arg(1)("0")
    assert seed_arg("4294967295") == 2**32 - 1 and int_arg(1, 3)("3") == 3


def _no_work(*args, **kwargs):
    raise AssertionError("the work started before --out was checked")


@pytest.mark.parametrize("out", ["dir", "file_parent", "unwritable"])
def test_each_cli_refuses_a_bad_out_before_any_work(out, tmp_path, a_file, monkeypatch, capsys):
    monkeypatch.setattr(long_run.gym, "make", _no_work)
    monkeypatch.setattr(probe_residual, "make_residual_env", _no_work)
    monkeypatch.setattr(reproduce_paper, "example1", _no_work)
    file_out = {"dir": str(tmp_path), "file_parent": str(a_file / "r.json"), "unwritable": UNWRITABLE}[out]
    dir_out = {"dir": str(a_file), "file_parent": str(a_file / "d"), "unwritable": UNWRITABLE}[out]
    for main, argv in [(long_run.main, ["--steps", "10", "--out", file_out]),
                       (probe_residual.main, ["--out", file_out]),
                       (reproduce_paper.main, ["--out", dir_out])]:
        with pytest.raises(SystemExit) as info:
            main(argv)
        assert info.value.code == 2
        assert "argument --out: " in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken.json"]


@pytest.mark.parametrize("argv,msg", [(["--seed", "-1"], "--seed: -1 is outside"),
                                      (["--steps", "9"], "--steps: 9 is outside the allowed range [10, inf)"),
                                      (["--steps", "ten"], "--steps: 'ten' is not an integer")])
def test_long_run_checks_its_budget_and_seed(argv, msg, monkeypatch, capsys):
    monkeypatch.setattr(long_run.gym, "make", _no_work)
    with pytest.raises(SystemExit):
        long_run.main(argv)
    assert msg in capsys.readouterr().err


def test_probe_residual_checks_its_seed_and_scenarios(monkeypatch, capsys):
    monkeypatch.setattr(probe_residual, "make_residual_env", _no_work)
    for argv, msg in [(["--seed", "-3"], "--seed: -3 is outside"),
                      (["--scenarios", "ex9"], "invalid choice")]:
        with pytest.raises(SystemExit):
            probe_residual.main(argv)
        assert msg in capsys.readouterr().err


@pytest.mark.costly(4)
def test_long_run_writes_its_result(tmp_path):
    out = tmp_path / "sub" / "lr.json"
    r = long_run.main(["--steps", "20", "--scenario", "example3", "--out", str(out)])
    assert out.is_file() and r["steps"] == 20 and len(r["samples"]) == 10


def test_algo_choices_are_the_configurations_and_with_algo_sets_every_agent(monkeypatch):
    from agents.cli_args import ALGO_CHOICES, with_algo
    from agents.hyperparams import ALGOS

    assert ALGO_CHOICES == ALGOS
    sections = {"sac": {"gamma": 0.9}}
    got = with_algo(sections, "sb3", ["sac", "sac-residual"])
    assert got == {"sac": {"gamma": 0.9, "algo": "sb3"}, "sac-residual": {"algo": "sb3"}}
    assert sections == {"sac": {"gamma": 0.9}}  # the caller's sections are not changed
    assert with_algo(sections, None, ["sac"]) == sections
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda n, *a: None if n == "sbx" else real(n, *a))
    with pytest.raises(ValueError, match=r"--algo sbx needs SBX.*\.\[jax\]"):
        with_algo({}, "sbx", ["sac"])


def test_train_refuses_an_unknown_algo(capsys):
    from experiments import train

    with pytest.raises(SystemExit):
        train.main(["--agent", "sac", "--out", "x", "--algo", "tf"])
    assert "invalid choice: 'tf'" in capsys.readouterr().err


@pytest.mark.parametrize("text", ["0", "-0.5", "1.0001", "nan", "inf", "half"])
def test_fraction_arg_refuses_what_is_outside_0_1(text):
    with pytest.raises(argparse.ArgumentTypeError, match=rf"'{text}' is outside the allowed range \(0, 1\]"):
        fraction_arg(text)
    assert fraction_arg("1") == 1.0 and fraction_arg("0.25") == 0.25


def test_runs_arg_lists_run_folders_in_seed_order_and_refuses_none(tmp_path):
    for name in ("seed1", "seed0", "notes"):
        (tmp_path / name).mkdir()
    for name in ("seed1", "seed0"):
        (tmp_path / name / "config.json").write_text("{}")
    assert runs_arg(str(tmp_path)) == [tmp_path / "seed0", tmp_path / "seed1"]
    for bad in (tmp_path / "notes", tmp_path / "missing"):
        with pytest.raises(argparse.ArgumentTypeError, match="holds no run folders"):
            runs_arg(str(bad))


def test_finish_study_times_prints_and_writes_the_result(tmp_path, capsys):
    import json
    import time

    from agents.cli_args import finish_study

    out = tmp_path / "deep" / "r.json"
    res = finish_study({"x": 1}, lambda r: f"x = {r['x']}\n", out, time.perf_counter() - 2.0)
    assert res["wall_s"] >= 2.0 and json.loads(out.read_text()) == res
    assert capsys.readouterr().out == "x = 1\n"
    assert finish_study({"y": 2}, lambda r: "", None, time.perf_counter())["y"] == 2
