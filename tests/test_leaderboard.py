"""experiments.leaderboard: the committed table regenerates (from its scores bit for bit, and a subset
from the command), users' rows enter through --add, bad input is one line with nothing written, and
the README's block is the committed table."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import experiments.leaderboard as lb
from agents.controller import BASES, REGISTRY
from agents.evaluation import scripted_result
from hydro_env.suites import load, load_data

ROOT = Path(__file__).resolve().parent.parent
COMMITTED = ROOT / "results" / "leaderboard" / "leaderboard.json"
README = ROOT / "README.md"
START, END = "<!-- leaderboard:start -->", "<!-- leaderboard:end -->"


def wrong_shape(obs: np.ndarray) -> np.ndarray:
    return np.zeros(3)


@pytest.fixture(scope="module")
def committed() -> dict:
    return json.loads(COMMITTED.read_text())


def _row(board: dict, name: str) -> dict:
    return next(r for r in board["rows"] if r["name"] == name)


def test_the_committed_board_regenerates_from_its_scores_bit_for_bit(committed):
    rebuilt = lb.build_board(committed["rows"], committed["statistics"])
    want = {k: v for k, v in committed.items() if k != "meta"}
    assert json.loads(json.dumps(rebuilt)) == want


def test_overlapping_intervals_share_a_rank_in_the_committed_board(committed):
    for suite in committed["suites"]:
        rows = [r["stats"][suite] for r in committed["rows"] if suite in r["stats"]]
        assert len({s["rank"] for s in rows}) >= 2  # some ordering is shown
        for a in rows:
            for b in rows:
                (alo, ahi), (blo, bhi) = a["iqm_Az"]["ci"], b["iqm_Az"]["ci"]
                if alo <= bhi and blo <= ahi:
                    assert a["rank"] == b["rank"]
                elif a["rank"] < b["rank"]:
                    assert ahi < blo


def test_the_committed_board_has_every_standard_row(committed):
    names = [r["name"] for r in committed["rows"]]
    skipped = committed["meta"]["command"]
    for n in [*(c for c in REGISTRY if c != "zero"), lb.LOOP_NAME, "SAC-residual-ref-on-loop", "SAC"]:
        assert n in names or n in skipped, n
    ref = _row(committed, "C1-AW")["stats"]["envelope-v0"]
    assert ref["win_rate_vs_reference"] == 0.0 and ref["p_improvement_vs_reference"]["value"] == 0.5
    assert _row(committed, "SAC")["training"]["seeds"] == 5


def test_readme_block_is_the_committed_table(committed):
    text = README.read_text()
    if START not in text:
        pytest.skip("the README has no leaderboard markers yet")
    block = text.split(START, 1)[1].split(END, 1)[0]
    assert block.strip() == lb.readme_table(committed).strip()


def test_markdown_table_alone_prints_the_committed_block(committed, capsys):
    assert lb.main(["--markdown-table"]) == 0
    assert capsys.readouterr().out == lb.readme_table(committed)


def test_only_scripted_selects_the_rows_without_training():
    rows = lb.select_rows(lb.standard_rows(), "scripted", None)
    assert [r["name"] for r in rows] == [*(c for c in REGISTRY if c != "zero"), lb.LOOP_NAME]
    assert [r["name"] for r in lb.select_rows(lb.standard_rows(), "C1-AW,PID", "PID")] == ["C1-AW"]


@pytest.mark.costly(30)
def test_a_subset_regenerates_and_users_rows_enter(committed, tmp_path, capsys):
    from stable_baselines3 import SAC

    model = SAC("MlpPolicy", gym.make("HydroServo-v0"), buffer_size=10, learning_starts=1, seed=0,
                device="cpu", policy_kwargs={"net_arch": [8, 8]})
    model.save(tmp_path / "tiny.zip")
    run = "results/generalization/runs/SAC/seed0"
    out = tmp_path / "board"
    n = 1
    assert lb.main(["--only", "C1-AW,PID", "--limit", str(n), "--out", str(out), "--no-figures",
                    "--add", "mine=tests.test_evaluate_api:zero_act", "--add", f"zip={tmp_path / 'tiny.zip'}",
                    "--add", f"run={ROOT / run}", "--markdown-table"]) == 0
    board = json.loads((out / "leaderboard.json").read_text())
    assert sorted(r["name"] for r in board["rows"]) == ["C1-AW", "PID", "mine", "run", "zip"]
    for suite in lb.SUITES:
        for name in ("C1-AW", "PID"):  # bit for bit the committed per-condition figures
            got, want = _row(board, name)["scores"][suite], _row(committed, name)["scores"][suite]
            for k in ("Az", "failed", "violated"):
                assert got[k] == [w[:n] for w in want[k]], (suite, name, k)
        # the run folder is the committed SAC group's seed 0
        got, want = _row(board, "run")["scores"][suite], _row(committed, "SAC")["scores"][suite]
        assert got["Az"][0] == want["Az"][0][:n]
        scs, conds = load(suite)[:n], load_data(suite)["conditions"][:n]
        zero = [scripted_result("zero", sc, c["seed"])["Az"] for sc, c in zip(scs, conds)]
        assert _row(board, "mine")["scores"][suite]["Az"] == [zero]
        assert np.all(np.isfinite(_row(board, "zip")["scores"][suite]["Az"]))
        assert _row(board, "mine")["scores"][suite]["action_cost"]["n"] == n * 10_000
    md = (out / "leaderboard.md").read_text()
    assert "| mine | added (callable)" not in md and "| mine | added (import)" in md
    assert capsys.readouterr().out == lb.readme_table(board)


@pytest.mark.parametrize("argv, what", [
    (["--add", "nameless"], "expected NAME=SPEC"),
    (["--add", "x=no/such/model.zip"], "does not exist"),
    (["--add", "x=C9"], "'C9' is none of"),
    (["--add", "C1=PID"], "the name is taken"),
    (["--add", "x=tests.test_leaderboard:wrong_shape"], "has shape (3,)"),
    (["--only", "NOPE"], "unknown row(s) ['NOPE']"),
    (["--limit", "0"], "--limit 0"),
    (["--add", "x=C1", "--limit", "2"], "holds 64 conditions of envelope-v0, this run scores 2"),
])
def test_bad_input_is_one_line_exit_2_nothing_written(argv, what, tmp_path, capsys):
    out = tmp_path / "board"
    assert lb.main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert what in err and err.count("\n") == 1 and err.startswith("leaderboard: error: ")
    assert not out.exists()


@pytest.mark.costly(6)
def test_the_board_folder_belongs_to_one_board(tmp_path, capsys):
    """Another job's folder, or a board of other conditions (--limit), is refused before any work and
    left as it was; --overwrite replaces it; the same board's folder takes new rows (issue 29)."""
    other = tmp_path / "evaluation"
    other.mkdir()
    (other / "owner.json").write_text(json.dumps({"job": "evaluate", "identity": {"suite": "envelope-v0"}}))
    before = sorted(p.name for p in other.iterdir())
    assert lb.main(["--only", "PID", "--limit", "1", "--no-figures", "--out", str(other)]) == 2
    err = capsys.readouterr().err
    assert "another job's output" in err and err.count("\n") == 1
    assert sorted(p.name for p in other.iterdir()) == before
    board = tmp_path / "board"
    assert lb.main(["--only", "PID", "--limit", "1", "--no-figures", "--out", str(board)]) == 0
    assert json.loads((board / "owner.json").read_text())["job"] == "leaderboard"
    assert lb.main(["--only", "PID", "--limit", "2", "--no-figures", "--out", str(board)]) == 2
    assert "another leaderboard configuration" in capsys.readouterr().err
    assert lb.main(["--only", "C1-AW", "--limit", "1", "--no-figures", "--out", str(board),
                    "--from", str(board / "leaderboard.json")]) == 0
    assert sorted(r["name"] for r in json.loads((board / "leaderboard.json").read_text())["rows"]) \
        == ["C1-AW", "PID"]
    assert lb.main(["--only", "PID", "--limit", "2", "--no-figures", "--out", str(other), "--overwrite"]) == 0
    assert json.loads((other / "owner.json").read_text())["identity"] == {"limit": 2}


@pytest.mark.costly(10)
def test_a_supervised_row_is_its_runs_under_the_supervisor(tmp_path, monkeypatch):
    """Every learned group has its supervised row (issue 32); it scores the same runs through
    RunEvaluator(supervisor=True) and reports the supervisor's intervention rate."""
    from agents.evaluation import RunEvaluator

    names = [r["name"] for r in lb.standard_rows()]
    full = lb.learned_rows()
    learned = [r["name"] for r in full if not r.get("supervised") and not r.get("guarded")
               and lb.supervisable(r["runs"][0])]
    assert learned and all(f"{n}{lb.SUPERVISED}" in names for n in learned)
    # each row's first seed: scoring a run under the supervisor is the same code for every seed
    # (jobs_for makes one job per run), and five seeds cost five times the episodes
    monkeypatch.setattr(lb, "learned_rows", lambda: [{**r, "runs": r["runs"][:1]} for r in full])
    name = f"SAC{lb.SUPERVISED}"
    out = tmp_path / "board"
    assert lb.main(["--only", f"SAC,{name}", "--limit", "1", "--no-figures", "--out", str(out)]) == 0
    board = json.loads((out / "leaderboard.json").read_text())
    row, plain = _row(board, name), _row(board, "SAC")
    for suite in lb.SUITES:
        rate = row["stats"][suite]["intervention_rate"]
        assert 0.0 <= rate <= 1.0 and plain["stats"][suite]["intervention_rate"] is None
        if suite != lb.SUITES[0]:
            continue  # the replay by hand on one suite: the other suite's job is the same code
        sc, c = load(suite)[0], load_data(suite)["conditions"][0]
        (m,) = RunEvaluator(ROOT / row["runs"][0], supervisor=True).evaluate(sc, [int(c["seed"])])
        assert row["scores"][suite]["Az"][0] == [m["Az"]]
        assert row["scores"][suite]["intervention_rate"][0] == [m["intervention_rate"]]


@pytest.mark.costly(6)
def _score_first_seed_on_one_condition(tmp_path, monkeypatch, name: str):
    """Row ``name`` scored by the board's CLI on its first seed and each suite's first condition:
    (its board row, the first suite, that condition's scenario and record)."""
    full = lb.learned_rows()
    monkeypatch.setattr(lb, "learned_rows", lambda: [{**r, "runs": r["runs"][:1]} for r in full])
    out = tmp_path / "board"
    assert lb.main(["--only", name, "--limit", "1", "--no-figures", "--out", str(out)]) == 0
    row = _row(json.loads((out / "leaderboard.json").read_text()), name)
    suite = lb.SUITES[0]
    return row, suite, load(suite)[0], load_data(suite)["conditions"][0]


def test_a_guarded_row_is_its_runs_under_the_guard(tmp_path, monkeypatch):
    """The guarded row scores its runs through RunEvaluator(guard=True) and records the guard's mean
    weight per episode (its first seed, one condition per suite)."""
    from agents.evaluation import RunEvaluator

    name = f"{lb.GUARDED_GROUPS[0]}{lb.GUARDED}"
    row, suite, sc, c = _score_first_seed_on_one_condition(tmp_path, monkeypatch, name)
    (m,) = RunEvaluator(ROOT / row["runs"][0], guard=True).evaluate(sc, [int(c["seed"])])
    assert row["scores"][suite]["Az"][0] == [m["Az"]]
    assert row["scores"][suite]["guard_weight_mean"][0] == [m["guard_weight_mean"]]
    assert 0.0 <= m["guard_weight_mean"] <= 1.0



def test_a_scaled_row_is_its_runs_guarded_at_k_times_their_action(tmp_path, monkeypatch):
    """The scaled row scores its runs through RunEvaluator(guard=True, scale=K) (its first seed, one
    condition per suite)."""
    from agents.evaluation import RunEvaluator

    group, k = next(iter(lb.SCALED_GROUPS.items()))
    name = f"{group}{lb.scaled_suffix(k)}"
    row, suite, sc, c = _score_first_seed_on_one_condition(tmp_path, monkeypatch, name)
    (m,) = RunEvaluator(ROOT / row["runs"][0], guard=True, scale=k).evaluate(sc, [int(c["seed"])])
    (plain,) = RunEvaluator(ROOT / row["runs"][0], guard=True).evaluate(sc, [int(c["seed"])])
    assert row["scores"][suite]["Az"][0] == [m["Az"]] != [plain["Az"]]


def test_every_benchmark_of_the_table_enters_as_its_groups_and_their_supervised_twins():
    """lb.BENCHMARKS is the one table of learned sources: each group of each committed summary is a
    row with that benchmark as its spec and its runs, and has its supervised twin where its base is
    compiled (the supervisor predicts with the base's law; not on the MPC)."""
    rows = {r["name"]: r for r in lb.learned_rows()}
    expected = 0
    for bench in lb.BENCHMARKS:
        for group, runs in json.loads((bench / "summary.json").read_text())["runs"].items():
            row = rows[group]
            assert row["spec"] == str(bench.relative_to(ROOT)) and len(row["runs"]) == len(runs)
            assert all((ROOT / d / "config.json").is_file() for d in row["runs"])
            base = json.loads((ROOT / row["runs"][0] / "config.json").read_text())["hyperparameters"].get(
                "base_controller", "C1")
            if base not in BASES:  # an MPC: no supervised twin, guarded or not
                assert not lb.supervisable(row["runs"][0])
                assert f"{group}{lb.SUPERVISED}" not in rows and f"{group}{lb.GUARDED_SUPERVISED}" not in rows
                expected += 1
                if group in lb.GUARDED_GROUPS:
                    assert rows[f"{group}{lb.GUARDED}"]["runs"] == row["runs"]
                    expected += 1
                continue
            assert rows[f"{group}{lb.SUPERVISED}"].get("supervised") is True
            expected += 2
            if group in lb.GUARDED_GROUPS:  # and its guarded twins, alone and inside the supervisor
                g, gs = rows[f"{group}{lb.GUARDED}"], rows[f"{group}{lb.GUARDED_SUPERVISED}"]
                assert g.get("guarded") is True and not g.get("supervised")
                assert gs.get("guarded") is True and gs.get("supervised") is True
                assert g["runs"] == gs["runs"] == row["runs"]
                expected += 2
            if group in lb.SCALED_GROUPS:  # and guarded at a fraction of its authority
                k = lb.SCALED_GROUPS[group]
                sc = rows[f"{group}{lb.scaled_suffix(k)}"]
                assert sc.get("guarded") is True and sc["scale"] == k and sc["runs"] == row["runs"]
                assert "," not in lb.scaled_suffix(k)  # --only splits at commas
                expected += 1
    assert set(lb.GUARDED_GROUPS) <= set(rows) and set(lb.SCALED_GROUPS) <= set(rows)
    assert len(rows) == expected and len(lb.BENCHMARKS) == len(set(lb.BENCHMARKS))
