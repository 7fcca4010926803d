"""Issue 33's studies: experiments.studies.beyond_the_loop (the board's learned rows against the
integral loop; the validation draws split by family) and experiments.studies.error_activity, each
regenerating its committed figures and checked by hand on one case."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from experiments.studies import beyond_the_loop as btl
from experiments.studies import error_activity

ROOT = Path(__file__).resolve().parent.parent
BOARD = ROOT / "results" / "leaderboard" / "leaderboard.json"
OUT = ROOT / "results" / "beyond-the-loop"
VARIANT = "SAC-residual-ref-on-loop-activity"


def test_the_committed_suite_figures_regenerate_from_the_board(monkeypatch):
    """From the board, and the rows that are not on it from their benchmark's runs (--benchmark)."""
    board = json.loads(BOARD.read_text())
    committed = json.loads((OUT / "suites.json").read_text())
    monkeypatch.chdir(ROOT)  # a row's source is the path the study was given, from the repository root
    for bench in sorted({r["source"] for r in committed} - {"board"}):
        board["rows"] += btl.benchmark_rows(Path(bench), board)
    again = [btl.against_the_loop(board, r["row"], r["suite"]) for r in committed]
    assert again == committed
    assert {r["row"] for r in committed} >= {VARIANT, "SAC-residual-ref-on-loop"}


def test_a_benchmarks_run_results_give_the_boards_scores_of_its_groups():
    """The scores --benchmark reads from the runs' job results are those the board holds for the same
    group, to the bit: the board plays the same episodes (each condition's seed, the run's chosen
    model)."""
    board = json.loads(BOARD.read_text())
    on_board = {r["name"]: r for r in board["rows"]}
    (row,) = btl.benchmark_rows(ROOT / "results" / "generalization-loop-activity", board)
    assert row["name"] == VARIANT and row["scores"] == {
        s: {k: on_board[VARIANT]["scores"][s][k] for k in ("ids", "Az", "violated")} for s in board["suites"]}
    both = {**board, "rows": [*on_board.values(), {**row, "name": VARIANT + "@runs"}]}
    for suite in board["suites"]:
        a = btl.against_the_loop(both, VARIANT, suite)
        b = btl.against_the_loop(both, VARIANT + "@runs", suite)
        assert {**a, "row": None, "source": None} == {**b, "row": None, "source": None}


def test_the_figures_by_hand_on_the_variant():
    """Win rate, bounds left and the worst ratio to C1-AW with plain loops over the board's scores."""
    board = json.loads(BOARD.read_text())
    rows = {r["name"]: r for r in board["rows"]}
    for suite in board["suites"]:
        got = btl.against_the_loop(board, VARIANT, suite)
        az, viol = rows[VARIANT]["scores"][suite]["Az"], rows[VARIANT]["scores"][suite]["violated"]
        # the scripted rows hold one episode per condition, the learned row one per seed and condition
        (loop,) = rows[btl.LOOP]["scores"][suite]["Az"]
        (base,) = rows[btl.BASE]["scores"][suite]["Az"]
        (base_viol,) = rows[btl.BASE]["scores"][suite]["violated"]
        wins = left = worse = 0
        worst = 0.0
        for k in range(len(az)):
            for j in range(len(az[k])):
                wins += az[k][j] < loop[j]
                left += bool(viol[k][j]) and not bool(base_viol[j])
                worst = max(worst, az[k][j] / base[j])
                worse += az[k][j] / base[j] > 1.1
        n = len(az) * len(az[0])
        assert got["pairs"] == n and got["win_rate_vs_loop"] == pytest.approx(wins / n, abs=1e-15)
        assert got["bounds_left_where_base_inside"] == left and got["pairs_worse_than_base_by_10pct"] == worse
        assert got["worst_ratio_to_base"] == pytest.approx(worst, rel=1e-15)
        medians = sorted(sorted(seed)[len(seed) // 2 - 1: len(seed) // 2 + 1] for seed in az)
        assert len(medians) == len(az)  # each seed's median is the mean of its middle pair (even counts)
        seed_mean = sum(sum(m) / 2 for m in medians) / len(az)
        assert got["median_vs_loop_seed_mean"] == pytest.approx(
            seed_mean / float(np.median(loop)) - 1, rel=1e-12)


def test_the_committed_validation_split_regenerates_and_its_ideal_gate_by_hand(monkeypatch):
    committed = json.loads((OUT / "validation.json").read_text())
    monkeypatch.chdir(ROOT)  # the record names each group as the command gave it, from the root
    for rec in committed:
        assert btl.validation_split(Path(rec["group"])) == rec
    rec = next(r for r in committed if r["group"].endswith(VARIANT))
    run = ROOT / rec["group"] / "seed0"
    sel = json.loads((run / "selection.json").read_text())
    from agents.selection import CheckpointSelection, validation_scenarios
    scs = validation_scenarios(sel["family"], CheckpointSelection(draws=32, seed0=40_000))
    loop, agent = sel["zero_action"]["Az"], sel["candidates"][str(sel["chosen_step"])]["Az"]
    logs = [0.0 if "example3" in sc.name else math.log(a / z) for sc, a, z in zip(scs, agent, loop)]
    assert rec["per_seed"][0]["ideal_gate_geo_vs_loop"] == pytest.approx(
        math.exp(sum(logs) / len(logs)) - 1, rel=1e-12)
    assert rec["nominal_draws"] == sum("example3" in sc.name for sc in scs)
    # the validation curve at the chosen step is the seed's figure, by hand
    ratios = [math.log(a / z) for a, z in zip(agent, loop)]
    assert rec["per_seed"][0]["curve"][str(sel["chosen_step"])] == pytest.approx(
        math.exp(sum(ratios) / len(ratios)) - 1, rel=1e-12)
    assert rec["per_seed"][0]["geo_vs_loop"] == pytest.approx(math.exp(sum(ratios) / len(ratios)) - 1,
                                                              rel=1e-12)


def test_a_run_without_its_selection_is_pending_not_scored(tmp_path):
    """A run still training (config.json, no selection.json) is listed as pending; the figures are
    the finished runs' alone."""
    src = ROOT / "results" / "generalization-loop-activity" / "runs" / VARIANT
    group = tmp_path / VARIANT
    for seed, files in (("seed0", ("config.json", "selection.json")), ("seed1", ("config.json",))):
        (group / seed).mkdir(parents=True)
        for f in files:
            (group / seed / f).write_bytes((src / seed / f).read_bytes())
    rec = btl.validation_split(group)
    assert rec["pending"] == ["seed1"] and [r["seed"] for r in rec["per_seed"]] == [0]
    whole = btl.validation_split(src)
    assert rec["per_seed"][0] == whole["per_seed"][0] and whole["pending"] == []
    (group / "seed0" / "selection.json").unlink()
    with pytest.raises(ValueError, match="no run has chosen its checkpoint yet"):
        btl.validation_split(group)


def test_a_group_on_the_mpc_is_judged_against_the_loop_through_a_loop_run(tmp_path):
    """Per seed the agent over the loop is the agent over its base times the base over the loop (the
    same draws: the loop's Az from the loop run's zero action); without a loop run, or with one
    validated on other draws, it is refused."""
    group = ROOT / "results" / "generalization-mpc-residual-150k" / "runs" / "SAC-residual-ref-on-MPC-150k"
    loop_run = ROOT / "results" / "generalization-loop-activity" / "runs" / VARIANT / "seed0"
    rec = btl.validation_split(group, loop_run)
    loop = np.asarray(json.loads((loop_run / "selection.json").read_text())["zero_action"]["Az"])
    for r in rec["per_seed"]:
        sel = json.loads((group / f"seed{r['seed']}" / "selection.json").read_text())
        agent = np.asarray(sel["candidates"][str(sel["chosen_step"])]["Az"])
        mpc = np.asarray(sel["zero_action"]["Az"])
        assert r["geo_vs_loop"] == pytest.approx(np.exp(np.mean(np.log(agent / loop))) - 1, rel=1e-12)
        assert 1 + r["geo_vs_loop"] == pytest.approx((1 + r["geo_vs_base"]) * (1 + r["base_geo_vs_loop"]),
                                                     rel=1e-12)
        assert r["win_rate_vs_base"] == np.mean(agent < mpc)
    assert "vs its base" in btl.validation_markdown([rec])
    with pytest.raises(ValueError, match="not on the integral loop: give --loop-from"):
        btl.validation_split(group)
    other = tmp_path / "seed0"
    other.mkdir()
    (other / "config.json").write_bytes((loop_run / "config.json").read_bytes())
    sel = json.loads((loop_run / "selection.json").read_text())
    (other / "selection.json").write_text(json.dumps({**sel, "seeds": [s + 1 for s in sel["seeds"]]}))
    with pytest.raises(ValueError, match="validated on other draws"):
        btl.validation_split(group, other)


def test_the_error_activity_study_regenerates_its_first_draws():
    committed = json.loads((OUT / "error_activity.json").read_text())
    r = error_activity.study(2)
    assert r["draws"] == committed["draws"][:2]
    nominal = [d for d in committed["draws"] if d["family"] == "example3-random"]
    assert committed["families"]["example3-random"]["h_p90"][1] == max(d["h_p90"] for d in nominal)


def test_bad_input_is_one_line(tmp_path, capsys):
    for argv, match in ((["--board", str(tmp_path / "none.json")], "does not exist"),
                        (["--rows", "no-such-row"], "not on the board"),
                        (["--validation", str(tmp_path)], "holds no run folder")):
        with pytest.raises(SystemExit) as e:
            btl.main(argv)
        err = capsys.readouterr().err.strip().splitlines()
        assert e.value.code == 2 and match in err[-1]
