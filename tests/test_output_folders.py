"""agents.output_folder: one job per output folder (owner.json), an OS-level lock, nothing made on refusal."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import pytest

from agents.output_folder import (
    LOCK_FILE,
    OWNER_FILE,
    FolderLockedError,
    OutputFolderError,
    claim_folder,
    held_by,
    read_owner,
    remove_stale_temporaries,
)
from tests.cli_process import CliProcess, run_cli

ROOT = Path(__file__).resolve().parents[1]

# a process that claims a folder, says so, and holds it until killed
HOLDER = """
import sys, time
from agents.output_folder import claim_folder
claim = claim_folder(sys.argv[1], "holder-job", {"n": 1})
print("held", flush=True)
time.sleep(600)
"""
CLAIM = """
import sys
from agents.output_folder import OutputFolderError, claim_folder
try:
    with claim_folder(sys.argv[1], "holder-job", {"n": 1}):
        print("claimed")
except OutputFolderError as e:
    print(e)
    sys.exit(2)
"""


# the holders and claimers are processes of their own, forked from the pool's fork server
# (tests.cli_process: 1 CPU-s of imports less per process than `python -c`)
def _start_holder(folder: Path) -> CliProcess:
    p = CliProcess(None, [str(folder)], folder.parent / "logs", code=HOLDER)
    p.wait_for_output("held")
    return p


def _claim_in_subprocess(folder: Path) -> CliProcess:
    return run_cli(None, [str(folder)], folder.parent / "logs", 120, code=CLAIM)


@pytest.mark.costly(8)
def test_a_second_process_is_refused_with_the_holders_pid_and_a_killed_holder_leaves_no_stale_lock(tmp_path):
    d = tmp_path / "out"
    holder = _start_holder(d)
    try:
        second = _claim_in_subprocess(d)
        assert second.poll() == 2, second.stdout + second.stderr
        assert f"in use by process {holder.pid}" in second.stdout
        assert len(second.stdout.strip().splitlines()) == 1
        assert held_by(d) == holder.pid
        with pytest.raises(FolderLockedError, match=str(holder.pid)):  # in this process too
            claim_folder(d, "holder-job", {"n": 1})
    finally:
        holder.kill()
    assert (d / LOCK_FILE).exists()  # the killed holder's lock file stays; its lock does not
    assert held_by(d) is None
    third = _claim_in_subprocess(d)
    assert third.poll() == 0, third.stdout + third.stderr
    assert third.stdout.strip() == "claimed"


def test_the_lock_is_released_when_the_claim_ends(tmp_path):
    d = tmp_path / "out"
    with claim_folder(d, "job", {"a": 1}) as claim:
        assert held_by(d) == os.getpid()
        assert claim.held
    assert held_by(d) is None
    claim_folder(d, "job", {"a": 1}).release()  # the same owner again


def test_owner_json_records_the_job_and_identity(tmp_path):
    d = tmp_path / "out"
    with claim_folder(d, "evaluate", {"suite": "envelope-v0", "controllers": ("C1",)}):
        pass
    rec = json.loads((d / OWNER_FILE).read_text())
    assert rec["job"] == "evaluate"
    assert rec["identity"] == {"suite": "envelope-v0", "controllers": ["C1"]}
    assert len(rec["digest"]) == 64
    assert read_owner(d).identity == {"suite": "envelope-v0", "controllers": ["C1"]}


def test_another_configuration_or_job_is_refused_naming_the_folder_holder_and_difference(tmp_path):
    d = tmp_path / "out"
    with claim_folder(d, "evaluate", {"controllers": ["C1"]}):
        (d / "summary.json").write_text("{}")
    with pytest.raises(OutputFolderError) as e:
        claim_folder(d, "evaluate", {"controllers": ["PID"]})
    msg = str(e.value)
    assert str(d) in msg and "evaluate" in msg and '["C1"]' in msg and '["PID"]' in msg
    assert "\n" not in msg
    with pytest.raises(OutputFolderError, match="another job's output.*job: 'evaluate' there, 'tune' now"):
        claim_folder(d, "tune", {"controllers": ["C1"]})
    assert (d / "summary.json").read_text() == "{}"  # refused: nothing changed
    assert read_owner(d).identity == {"controllers": ["C1"]}


def test_overwrite_clears_the_previous_jobs_output_and_keeps_nothing_else(tmp_path):
    d = tmp_path / "out"
    with claim_folder(d, "evaluate", {"controllers": ["C1"]}):
        (d / "summary.json").write_text("{}")
        (d / "az_cdf.png").write_bytes(b"png")
        (d / "sub").mkdir()
        (d / "sub" / "x").write_text("x")
    outside = tmp_path / "keep"
    outside.mkdir()
    (outside / "precious").write_text("p")
    (d / "link").symlink_to(outside, target_is_directory=True)  # a link is removed, never followed
    with claim_folder(d, "evaluate", {"controllers": ["PID"]}, overwrite=True):
        assert sorted(p.name for p in d.iterdir()) == sorted([OWNER_FILE, LOCK_FILE])
    assert (outside / "precious").read_text() == "p"
    assert read_owner(d).identity == {"controllers": ["PID"]}


def test_unrelated_files_are_refused_even_with_overwrite(tmp_path):
    d = tmp_path / "home"
    d.mkdir()
    (d / "thesis.tex").write_text("years of work")
    for overwrite in (False, True):
        with pytest.raises(OutputFolderError, match="thesis.tex.*not deleted"):
            claim_folder(d, "evaluate", {}, overwrite=overwrite)
    assert sorted(p.name for p in d.iterdir()) == ["thesis.tex"]  # no owner.json, no lock file


def test_a_legacy_folder_of_the_job_is_adopted_or_overwritten(tmp_path):
    d = tmp_path / "run"
    d.mkdir()
    (d / "config.json").write_text("{}")
    with pytest.raises(OutputFolderError, match="earlier train output.*--overwrite"):
        claim_folder(d, "train", {}, legacy=["config.json"])
    with claim_folder(d, "train", {"seed": 0}, legacy=["config.json"], adopt_legacy=True):
        pass
    assert (d / "config.json").exists() and read_owner(d).job == "train"
    e = tmp_path / "run2"
    e.mkdir()
    (e / "config.json").write_text("{}")
    with claim_folder(e, "train", {}, legacy=["config.json"], overwrite=True):
        assert not (e / "config.json").exists()


def test_a_refused_claim_creates_nothing(tmp_path):
    missing = tmp_path / "a" / "b"
    with pytest.raises(OutputFolderError, match="no train output to resume"):
        claim_folder(missing, "train", {}, resume=True)
    assert not (tmp_path / "a").exists()
    with pytest.raises(OutputFolderError, match="exclude each other"):
        claim_folder(missing, "train", {}, resume=True, overwrite=True)
    assert not (tmp_path / "a").exists()
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(OutputFolderError, match="existing file"):
        claim_folder(f, "train", {})


def test_damaged_owner_json_is_one_line_naming_the_file(tmp_path):
    d = tmp_path / "out"
    d.mkdir()
    (d / OWNER_FILE).write_text('{"job": ')
    with pytest.raises(OutputFolderError, match=f"{OWNER_FILE}: damaged ownership record"):
        claim_folder(d, "evaluate", {})
    (d / OWNER_FILE).write_text("[]")
    with pytest.raises(OutputFolderError, match="'job' .* and 'identity'"):
        claim_folder(d, "evaluate", {})


def test_stale_temporaries_are_removed_only_under_the_lock(tmp_path):
    d = tmp_path / "out"
    claim = claim_folder(d, "job", {})
    (d / ".model.zip.abc.tmp").write_text("half")
    (d / "checkpoints").mkdir()
    (d / "checkpoints" / ".buffer.x.tmp.zip").write_text("half")
    assert sorted(f.name for f in remove_stale_temporaries(claim, ["checkpoints"])) == [
        ".buffer.x.tmp.zip", ".model.zip.abc.tmp"]
    claim.release()
    (d / ".late.tmp").write_text("a live writer's, for all we know")
    with pytest.raises(RuntimeError, match="under the folder's lock"):
        remove_stale_temporaries(claim)
    assert (d / ".late.tmp").exists()


def test_a_killed_writers_temporary_is_no_obstacle_in_a_legacy_folder(tmp_path):
    d = tmp_path / "out"
    d.mkdir()
    (d / ".summary.json.q1.tmp").write_text("half")
    with claim_folder(d, "evaluate", {}) as claim:
        assert [f.name for f in remove_stale_temporaries(claim)] == [".summary.json.q1.tmp"]


def test_two_fresh_starts_at_once_one_is_refused(tmp_path):
    d = tmp_path / "out"
    procs = [CliProcess(None, [str(d)], tmp_path / "logs", code=HOLDER) for _ in range(2)]
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and all(p.poll() is None for p in procs):
            time.sleep(0.05)  # the holder never ends: the first to end is the refused one
        alive = [p for p in procs if p.poll() is None]
        assert len(alive) == 1
        loser = next(p for p in procs if p.poll() is not None)
        assert loser.poll() != 0
        assert f"in use by process {alive[0].pid}" in loser.stderr
    finally:
        for p in procs:
            p.kill()


# ----------------------------------------------------------------------------- train's run folders
TRAIN = ["--agent", "sac-residual", "--scenario", "example3", "--no-progress",
         "--scenario-set", "duration=1.0", "--scenario-set", "steady_window=[0.5, 1.0]",
         "--set", "learning_starts=50", "--set", "batch_size=32"]


def _train_process(out: Path, *extra: str) -> CliProcess:
    """``python -m experiments.train`` in a process of its own (tests.cli_process: forked with the
    heavy imports done, so the lock is reached in milliseconds instead of after 2.5 CPU-s)."""
    return CliProcess("experiments.train", [*TRAIN, "--out", str(out), *extra], out.parent / "logs")


def _wait_until_held(out: Path, proc: CliProcess) -> None:
    deadline = time.monotonic() + 180
    while held_by(out) != proc.pid:
        assert proc.poll() is None, proc.stderr
        assert time.monotonic() < deadline, "the training process never took the folder's lock"
        time.sleep(0.02)


@pytest.mark.costly(20)
def test_two_resumes_of_one_run_at_once_the_second_is_refused_and_a_killed_run_resumes(tmp_path):
    """Issue 29 defect 2: both exited 0 and monitor.csv held every episode after the checkpoint twice."""
    from experiments import train as train_cli

    d = tmp_path / "run"
    train_cli.main([*TRAIN, "--out", str(d), "--timesteps", "200", "--checkpoint-every", "100"])
    first = _train_process(d, "--resume", "--timesteps", "1000000", "--checkpoint-every", "0")
    try:
        _wait_until_held(d, first)
        second = run_cli("experiments.train", [*TRAIN, "--out", str(d), "--resume", "--timesteps", "1000000"],
                         tmp_path / "logs")
        assert second.poll() == 2
        assert f"in use by process {first.pid}" in second.stderr
        assert len(second.stderr.strip().splitlines()) == 1, second.stderr
    finally:
        first.kill()
    train_cli.main([*TRAIN, "--out", str(d), "--resume", "--timesteps", "300"])  # no stale lock
    rows = (d / "monitor.csv").read_text().splitlines()[2:]
    assert len(rows) == 3 and sum(int(r.split(",")[1]) for r in rows) == 300  # 100-step episodes, once each


@pytest.mark.costly(8)
def test_two_fresh_runs_into_one_folder_at_once_one_is_refused_with_the_others_pid(tmp_path):
    d = tmp_path / "run"
    procs = [_train_process(d, "--timesteps", "1000000", "--checkpoint-every", "0") for _ in range(2)]
    try:
        deadline = time.monotonic() + 300
        while all(p.poll() is None for p in procs):
            assert time.monotonic() < deadline, "neither process was refused"
            time.sleep(0.1)
        loser = next(p for p in procs if p.poll() is not None)
        winner = next(p for p in procs if p is not loser)
        err = loser.stderr
        assert loser.poll() == 2 and winner.poll() is None, err
        assert f"in use by process {winner.pid}" in err
    finally:
        for p in procs:
            p.kill()


def _evaluation_folders(tmp_path):
    """An evaluation's folder (owner.json) and an earlier version's one (its files, no owner.json)."""
    owned, legacy = tmp_path / "eval", tmp_path / "old-eval"
    with claim_folder(owned, "evaluate", {"suite": "envelope-v0"}):
        (owned / "summary.json").write_text("{}")
    legacy.mkdir()
    for name in ("summary.json", "az_cdf.png"):
        (legacy / name).write_text("x")
    return owned, legacy


def test_train_refuses_an_evaluation_folder_instead_of_mixing_files(tmp_path, capsys):
    from experiments import train as train_cli

    owned, legacy = _evaluation_folders(tmp_path)
    for d, why in ((owned, "another job's output"), (legacy, "files no train job wrote")):
        before = sorted(p.name for p in d.iterdir())
        with pytest.raises(SystemExit) as e:
            train_cli.main([*TRAIN, "--out", str(d), "--timesteps", "100"])
        assert e.value.code == 2 and why in capsys.readouterr().err
        assert sorted(p.name for p in d.iterdir()) == before


# ----------------------------------------------------------------------------- evaluate
EV_SHORT = {"duration": 0.6, "steady_window": (0.1, 0.6)}


@pytest.fixture
def two_conditions(monkeypatch):
    import experiments.evaluate as ev
    from hydro_env import suites

    scs = [s.with_overrides(**EV_SHORT) for s in suites.load("envelope-v0")[:2]]
    data = suites.load_data("envelope-v0")
    monkeypatch.setattr(ev, "load", lambda name: scs)
    monkeypatch.setattr(ev, "load_data", lambda name: {**data, "conditions": data["conditions"][:2]})
    return ev


def test_evaluate_refuses_another_controllers_folder_and_overwrite_leaves_no_stale_figure(
        tmp_path, two_conditions, capsys):
    """Issue 29 defect 1: PID's summary.json ended beside C1's az_cdf.png and envelope_maps.png."""
    ev = two_conditions
    out = tmp_path / "ev"
    c1 = ["--suite", "envelope-v0", "--controller", "C1", "--out", str(out)]
    assert ev.main(c1) == 0
    assert ev.main(c1) == 0  # the same evaluation again: its own files, rewritten
    before = (out / "summary.json").read_bytes()
    pid = ["--suite", "envelope-v0", "--controller", "PID", "--no-figures", "--out", str(out)]
    with pytest.raises(SystemExit) as e:
        ev.main(pid)
    err = capsys.readouterr().err.strip()
    assert e.value.code == 2 and len(err.splitlines()) == 1
    assert str(out) in err and '["C1"]' in err and '["PID"]' in err
    assert (out / "summary.json").read_bytes() == before
    assert ev.main([*pid, "--overwrite"]) == 0
    assert set(json.loads((out / "summary.json").read_text())["aggregate"]) == {"PID"}
    assert not (out / "az_cdf.png").exists() and not (out / "envelope_maps.png").exists()


def test_evaluate_refuses_a_run_folder_and_a_legacy_evaluation_without_overwrite(tmp_path, capsys):
    import experiments.evaluate as ev

    run = tmp_path / "run"
    with claim_folder(run, "train", {"seed": 0}):
        (run / "config.json").write_text("{}")
    legacy = tmp_path / "old"
    legacy.mkdir()
    (legacy / "summary.json").write_text("{}")
    for d, why in ((run, "another job's output"), (legacy, "earlier evaluate output")):
        with pytest.raises(SystemExit) as e:
            ev.main(["--suite", "envelope-v0", "--controller", "C1", "--out", str(d)])
        assert e.value.code == 2 and why in capsys.readouterr().err


@pytest.mark.parametrize("argv, msg", [
    (["--controller", "C1", "--limit", "0"], "--limit: 0 is outside the allowed range [1, inf)"),
    (["--controller", "C1", "--workers", "0"], "--workers: 0 is outside the allowed range [1, 256]"),
    ([], "give at least one --controller or --agent"),
])
def test_a_refused_evaluate_creates_no_out_folder(tmp_path, capsys, argv, msg):
    """Issue 29 defect 7: each of these left an empty --out."""
    import experiments.evaluate as ev

    out = tmp_path / "new" / "ev"
    with pytest.raises(SystemExit) as e:
        ev.main(["--suite", "envelope-v0", *argv, "--out", str(out)])
    assert e.value.code == 2 and msg in capsys.readouterr().err
    assert not (tmp_path / "new").exists()


# ----------------------------------------------------------------------------- tune
TUNE = ["--scenario", "example3", "--trials", "1", "--evaluations", "1", "--eval-seeds", "1",
        "--startup-trials", "1", "--quick"]


@pytest.mark.costly(12)
def test_tune_refuses_another_agents_or_budgets_study_in_its_out_or_storage(tmp_path, capsys):
    """Issue 29 defect 4: another agent's study overwrote best_hyperparams.json; another --timesteps
    extended the study (trials of 200 and 300 steps in one)."""
    pytest.importorskip("optuna")
    from experiments.tune import main as tune

    out, db, new = tmp_path / "tune", f"sqlite:///{tmp_path / 'studies.db'}", tmp_path / "b"
    tune(["--agent", "sac", *TUNE, "--timesteps", "20", "--storage", db, "--out", str(out)])
    best = (out / "best_hyperparams.json").read_bytes()
    assert json.loads((out / OWNER_FILE).read_text())["identity"]["timesteps"] == 20
    for argv, what in [(["--agent", "sac-residual", "--timesteps", "20", "--out", str(out)],
                        'agent: "sac" there, "sac-residual" now'),
                       (["--agent", "sac", "--timesteps", "30", "--out", str(out)],
                        "timesteps: 20 there, 30 now"),
                       # a new --out, the same study in the shared storage: the study's record refuses
                       (["--agent", "sac", "--timesteps", "30", "--storage", db, "--out", str(new)],
                        "study 'sac-example3'")]:
        with pytest.raises(SystemExit) as e:
            tune([*TUNE, *argv])
        err = capsys.readouterr().err.strip().splitlines()[-1]
        assert e.value.code == 2 and what in err, err
    assert (out / "best_hyperparams.json").read_bytes() == best
    assert not new.exists()
    import optuna

    assert len(optuna.load_study(study_name="sac-example3", storage=db).trials) == 1


def test_tune_with_a_bad_storage_creates_no_out(tmp_path, capsys):
    """Issue 29 defect 7: --storage bogus://x left an empty --out."""
    pytest.importorskip("optuna")
    from experiments.tune import main as tune

    out = tmp_path / "new" / "tune"
    with pytest.raises(SystemExit) as e:
        tune(["--agent", "sac", *TUNE, "--timesteps", "20", "--storage", "bogus://x", "--out", str(out)])
    assert e.value.code == 2 and "bogus://x" in capsys.readouterr().err
    assert not (tmp_path / "new").exists()


# ----------------------------------------------------------------------------- generalization
@pytest.mark.parametrize("mode", ["--summarize", "--resume"])
def test_generalization_summarize_or_resume_of_a_missing_folder_creates_nothing(tmp_path, capsys, mode):
    """Issue 29 defect 7: each left an empty --out."""
    from experiments.generalization import main

    out = tmp_path / "new" / "gen"
    with pytest.raises(SystemExit) as e:
        main(["--out", str(out), mode])
    err = capsys.readouterr().err.strip()
    assert e.value.code == 2 and "holds no generalisation benchmark" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "new").exists()


def test_generalization_refuses_an_evaluation_folder_instead_of_mixing_files(tmp_path, capsys):
    from experiments.generalization import main

    owned, legacy = _evaluation_folders(tmp_path)
    for d, why in ((owned, "another job's output (evaluate"), (legacy, "files no generalization job wrote")):
        before = sorted(p.name for p in d.iterdir())
        for extra in ([], ["--resume"]):
            with pytest.raises(SystemExit) as e:
                main(["--out", str(d), *extra])
            err = capsys.readouterr().err
            assert e.value.code == 2 and why in err, err
        assert sorted(p.name for p in d.iterdir()) == before
    with pytest.raises(SystemExit):  # not even --overwrite deletes files that no job wrote
        main(["--out", str(legacy), "--overwrite"])
    assert "not deleted" in capsys.readouterr().err
    assert sorted(p.name for p in legacy.iterdir()) == ["az_cdf.png", "summary.json"]


# ----------------------------------------------------------------------------- benchmark
def test_benchmark_refuses_an_evaluation_folder_and_unrelated_files(tmp_path, capsys):
    from experiments import benchmark as bm

    owned, other = tmp_path / "eval", tmp_path / "notes"
    with claim_folder(owned, "evaluate", {"suite": "envelope-v0"}):
        (owned / "summary.json").write_text("{}")
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    for d, why in ((owned, "another job's output (evaluate"), (other, "files no benchmark job wrote")):
        for extra in ([], ["--resume"]):
            with pytest.raises(SystemExit) as e:
                bm.main(["--out", str(d), "--quick", *extra])
            err = capsys.readouterr().err
            assert e.value.code == 2 and why in err, err
    assert sorted(p.name for p in other.iterdir()) == ["notes.txt"]
    assert json.loads((owned / "summary.json").read_text()) == {}


def test_benchmark_replot_of_a_missing_folder_creates_nothing(tmp_path, capsys):
    from experiments import benchmark as bm

    with pytest.raises(SystemExit) as e:
        bm.main(["--out", str(tmp_path / "new" / "b"), "--replot"])
    assert e.value.code == 2 and "summary.json is missing" in capsys.readouterr().err
    assert not (tmp_path / "new").exists()


# ----------------------------------------------------------------------------- the other jobs
def _jobs() -> list:
    from experiments import ilc, integral_loop, reproduce_paper
    from experiments.studies import basin, compare_backends

    return [(basin.main, ["--no-figures", "--no-suites"]),
            (ilc.main, ["--scenario", "example3", "--iterations", "0"]),
            (integral_loop.main, ["--tune-draws", "1", "--fixed-seeds", "1", "--suite-limit", "1"]),
            (reproduce_paper.main, ["--no-figures"]),
            (compare_backends.main, ["--a", str(ROOT / "results" / "benchmark"),
                                     "--b", str(ROOT / "results" / "benchmark-sbx")])]


@pytest.mark.parametrize("index", range(5), ids=["basin", "ilc", "integral_loop", "reproduce_paper",
                                                 "compare_backends"])
def test_every_job_refuses_another_jobs_folder_and_unrelated_files(tmp_path, capsys, index):
    """Issue 29 defect 1 for the jobs beside evaluate: each wrote its files into any folder."""
    main, argv = _jobs()[index]
    owned, other = tmp_path / "eval", tmp_path / "notes"
    with claim_folder(owned, "evaluate", {"suite": "envelope-v0"}):
        (owned / "summary.json").write_text("{}")
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    for d, why in ((owned, "another job's output (evaluate"), (other, "not deleted")):
        for extra in ([], ["--overwrite"]) if d == other else ([],):
            with pytest.raises(SystemExit) as e:
                main([*argv, "--out", str(d), *extra])
            err = capsys.readouterr().err
            assert e.value.code == 2 and why in err, err
    assert sorted(p.name for p in other.iterdir()) == ["notes.txt"]
    assert json.loads((owned / "summary.json").read_text()) == {} and read_owner(owned).job == "evaluate"


def test_a_refused_compare_backends_creates_no_out(tmp_path, capsys):
    from experiments.studies import compare_backends

    out = tmp_path / "new" / "cmp"
    with pytest.raises(SystemExit) as e:
        compare_backends.main(["--a", str(tmp_path / "x"), "--b", str(tmp_path / "y"), "--out", str(out)])
    assert e.value.code == 2 and not (tmp_path / "new").exists()


def test_an_ilc_folder_keeps_other_results_and_overwrite_clears_only_another_jobs(tmp_path):
    from experiments import ilc

    d = tmp_path / "ilc"
    run = ["--scenario", "example3", "--iterations", "0", "--out", str(d)]
    ilc.main([*run, "--base", "C1"])
    ilc.main([*run, "--base", "C1-AW", "--overwrite"])  # the folder is ilc's: --overwrite deletes nothing
    assert {"ilc_example3_C1.json", "ilc_example3_C1-AW.json"} <= {p.name for p in d.iterdir()}


def test_hold_folder_locks_another_jobs_folder_without_claiming_it(tmp_path):
    from agents.output_folder import hold_folder

    d = tmp_path / "bench"
    with claim_folder(d, "benchmark", {"spec": "abc"}):
        pass
    with hold_folder(d, "compare_backends"):
        with pytest.raises(FolderLockedError, match=str(os.getpid())):
            claim_folder(d, "benchmark", {"spec": "abc"})
    assert read_owner(d).job == "benchmark"
    with pytest.raises(OutputFolderError, match="not an existing folder"):
        hold_folder(tmp_path / "missing", "compare_backends")
    assert not (tmp_path / "missing").exists()


def test_a_held_claim_records_its_grown_identity_and_a_released_one_cannot(tmp_path):
    """ClaimedFolder.record: the holder rewrites owner.json (a benchmark grown on resume); the folder
    then belongs to the new identity only; after release the record is refused, owner.json unchanged."""
    d = tmp_path / "bench"
    with claim_folder(d, "generalization", {"spec": "two-seeds"}) as claim:
        claim.record({"spec": "five-seeds"})
        assert read_owner(d).identity == claim.owner.identity == {"spec": "five-seeds"}
    with pytest.raises(OutputFolderError, match="another generalization configuration"):
        claim_folder(d, "generalization", {"spec": "two-seeds"}, resume=True)
    with claim_folder(d, "generalization", {"spec": "five-seeds"}, resume=True):
        pass
    with pytest.raises(OutputFolderError, match="the lock was given back"):
        claim.record({"spec": "other"})
    assert read_owner(d).identity == {"spec": "five-seeds"}


@pytest.mark.parametrize("module, argv", [("mutation", ["--check"]), ("policy_slope", ["--run", "x"]),
                                          ("compare_conditions", ["--learned", "x", "--group", "g"]),
                                          ("training_return", ["--runs", "x"]),
                                          ("limit_cycle", ["--run", "x", "--draw", "1"]),
                                          ("tail_sensitivity", ["--runs", str(
                                              ROOT / "results" / "generalization-loop-activity-300k" / "runs"
                                              / "SAC-residual-ref-on-loop-activity-300k")])])
def test_the_studies_check_their_out_file_before_any_work(tmp_path, capsys, module, argv):
    """A folder or a path under a file as --out: refused at parse time (the work never starts)."""
    import importlib

    package = "checks" if module == "mutation" else "studies"
    main = importlib.import_module(f"experiments.{package}.{module}").main
    a_file = tmp_path / "taken.json"
    a_file.write_text("{}")
    for out in (tmp_path, a_file / "r.json"):
        with pytest.raises(SystemExit) as e:
            main([*argv, "--out", str(out)])
        assert e.value.code == 2 and "argument --out: " in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken.json"]


def test_a_forked_child_releasing_its_copy_leaves_the_parents_lock(tmp_path):
    d = tmp_path / "out"
    with claim_folder(d, "job", {}) as claim:
        pid = os.fork()
        if pid == 0:  # the child: what a process pool's worker inherits
            claim.release()
            os._exit(0)
        os.waitpid(pid, 0)
        assert held_by(d) == os.getpid()
    assert held_by(d) is None


def test_the_supervisor_study_refuses_another_configurations_rows(tmp_path, capsys):
    """experiments.supervisor_suites resumes from OUT/rows: a folder of another --limit (or another
    job) is refused before any work, so a resume never mixes rows of two configurations."""
    from experiments import supervisor_suites

    out = tmp_path / "study"
    out.mkdir()
    (out / "owner.json").write_text(json.dumps({"job": "supervisor_suites", "identity": {
        "limit": 2, "skip_runs": True, "runs_root": "results/generalization/runs"}}))
    with pytest.raises(SystemExit) as e:
        supervisor_suites.main(["--out", str(out), "--limit", "1", "--skip-runs"])
    assert e.value.code == 2 and "another supervisor_suites configuration" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["owner.json"]
