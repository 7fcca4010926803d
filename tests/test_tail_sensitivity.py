"""experiments.studies.tail_sensitivity: its counts on ratios built by hand, and one draw replayed."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from experiments.studies.tail_sensitivity import tail_figures


def test_the_counts_of_failing_pairs_over_noise_seeds() -> None:
    # 2 runs x 2 draws x 4 noise seeds: one pair fails on every seed, one on the first only, one on one
    # later seed, one never (1.1 itself is not a failure: more than 10 % above)
    r = np.ones((2, 2, 4))
    r[0, 0] = 2.0
    r[0, 1, 0] = 1.2
    r[1, 0, 3] = 5.0
    r[1, 1] = 1.1
    f = tail_figures(r)
    assert (f["pairs"], f["noise_seeds"]) == (4, 4)
    assert (f["failing_first_seed"], f["failing_any_seed"], f["failing_every_seed"]) == (2, 3, 1)
    assert f["expected_failing"] == pytest.approx(1.0 + 0.25 + 0.25)
    assert f["chance_none_failing"] == 0.0  # a pair that always fails
    r[0, 0] = 1.0
    assert tail_figures(r)["chance_none_failing"] == pytest.approx(0.75 * 0.75)
    assert tail_figures(r)["worst_ratio"] == 5.0


@pytest.mark.costly(6)
def test_a_suite_condition_on_its_own_seed_is_the_benchmark_s_episode(tmp_path) -> None:
    """--suite: noise seed j = 0 of a condition is the episode its benchmark scored (job_result.json),
    for the agent and for C1-AW."""
    from experiments.studies import tail_sensitivity as study

    bench = Path(__file__).resolve().parents[1] / "results" / "generalization-loop-activity-300k"
    group = bench / "runs" / "SAC-residual-ref-on-loop-activity-300k"
    res = study.main(["--runs", str(group), "--suite", "envelope-ood-v0", "--draws", "1", "--noise", "2"])
    summary = json.loads((bench / "summary.json").read_text())["suites"]["envelope-ood-v0"]["conditions"]
    assert res["conditions"] == [summary[0]["id"]] and "family" not in res
    for i in range(5):
        scored = json.loads((group / f"seed{i}" / "job_result.json").read_text())["suites"]["envelope-ood-v0"]
        assert res["agent_Az"][i][0][0] == scored[0]["Az"]
    c1aw = json.loads((bench / "scripted" / "C1-AW.json").read_text())["suites"]["envelope-ood-v0"]
    assert res["C1-AW_Az"][0][0] == c1aw[0]["Az"]
    assert "conditions of envelope-ood-v0" in study.markdown(res)


def test_a_group_on_the_mpc_names_its_base() -> None:
    from experiments.studies import tail_sensitivity as study

    runs = Path(__file__).resolve().parents[1] / "results" / "generalization-mpc-residual-150k" / "runs"
    assert study.base_name(runs / "SAC-residual-ref-on-MPC-150k" / "seed0") == "MPC"


def test_one_draw_replayed_under_two_noise_seeds(tmp_path) -> None:
    """The first noise seed's agent episode (at half its action) is RunEvaluator(scale=0.5)'s on the
    draw's own seed; the second is another episode; the file holds what the call returns."""
    import json

    from agents.evaluation import RunEvaluator
    from experiments.studies import tail_sensitivity as study

    group = (Path(__file__).resolve().parents[1] / "results" / "generalization-loop-activity-300k" / "runs"
             / "SAC-residual-ref-on-loop-activity-300k")
    out = tmp_path / "t.json"
    res = study.main(["--runs", str(group), "--draws", "1", "--noise", "2", "--scripted", "C1-AW",
                      "--scale", "0.5", "--out", str(out)])
    assert json.loads(out.read_text())["agent_Az"] == res["agent_Az"]
    az = np.array(res["agent_Az"])
    assert az.shape == (5, 1, 2) and np.all(az[:, 0, 0] != az[:, 0, 1])
    sc = study.draw_scenario(study.OOD_FAMILY, study.SEED0)
    (m,) = RunEvaluator(group / "seed0", scale=0.5).evaluate(sc, [study.SEED0])
    assert az[0, 0, 0] == m["Az"]
    assert res["agent"]["pairs"] == 5 and res["loop"]["noise_seeds"] == 2
    assert res["base"] == "C1-AW + integral loop"
    assert "| C1-AW + integral loop (a = 0) |" in study.markdown(res)
    # a scripted row: C1-AW against itself is one row of draws that never fails, on the same episodes
    own = res["scripted"]["C1-AW"]
    assert own["Az"] == res["C1-AW_Az"] and own["pairs"] == 1 and own["expected_failing"] == 0.0
