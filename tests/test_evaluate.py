"""experiments.evaluate: the compiled rollouts equal the policy path, the definitions, the CLI output."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import experiments.evaluate as ev
from agents.evaluation import evaluate_scripted
from hydro_env import suites

SHORT = {"duration": 0.6, "steady_window": (0.1, 0.6)}


@pytest.mark.parametrize("name", ["C1", "PID"])
def test_scripted_rollout_result_equals_the_policy_on_the_env(name):
    sc = suites.load("envelope-v0")[40].with_overrides(**SHORT)
    seed = 9_000_040
    got = ev.scripted_result(name, sc, seed)
    (want,), _ = evaluate_scripted(name, sc, [seed])
    for k in ("Mz", "Az", "Sz", "RMSE", "mean_abs_u", "saturation_fraction", "violated"):
        assert got[k] == want[k], k


def test_aggregate_definitions():
    az = [float(x) for x in range(1, 21)]  # 1..20; the worst 10 % are 19 and 20
    res = [{"Az": a, "failed": a > 18, "violated": a == 20} for a in az]
    agg = ev.aggregate(res)
    assert agg["cvar10_Az"] == 19.5
    assert agg["median_Az"] == 10.5
    assert agg["iqm_Az"] == np.mean(az[5:15])
    assert agg["mean_Az"] == 10.5
    assert agg["failure_rate"] == 0.1 and agg["violation_rate"] == 0.05
    assert ev.aggregate(res[:3])["cvar10_Az"] == 3.0  # at least one condition


def test_failed_definition():
    sc = suites.load("envelope-v0")[4]  # a sine of amplitude a on example3
    peak = ev.reference_peak(sc)
    limit = max(ev.FAIL_REFERENCE_FRACTION * peak, ev.FAIL_ERROR_SCALES * sc.error_scale)
    assert ev.is_failed({"Az": 0.99 * limit}, 0, sc) is False
    assert ev.is_failed({"Az": 1.01 * limit}, 0, sc) is True
    assert ev.is_failed({"Az": 1e-9}, 2, sc) is True  # left the bounds
    assert ev.is_failed({"Az": math.nan}, 0, sc) is True
    a = sc.reference.amplitude
    assert 0.9 * a < peak <= a  # the soft start has ended by the window's start


@pytest.mark.costly(3)
def test_cli_writes_the_issue_shape(tmp_path, monkeypatch):
    scs = [s.with_overrides(**SHORT) for s in suites.load("envelope-v0")[:2]]
    data = suites.load_data("envelope-v0")
    monkeypatch.setattr(ev, "load", lambda name: scs)
    monkeypatch.setattr(ev, "load_data", lambda name: {**data, "conditions": data["conditions"][:2]})
    out = tmp_path / "ev"
    assert ev.main(["--suite", "envelope-v0", "--controller", "C1", "--controller", "PID",
                    "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert set(s) == {"suite", "conditions", "aggregate"} and s["suite"] == "envelope-v0"
    assert [c["id"] for c in s["conditions"]] == [c["id"] for c in data["conditions"][:2]]
    for c in s["conditions"]:
        assert set(c) == {"id", "scenario", "results"}
        assert c["scenario"]["y0"] == data["conditions"][int(c["id"][-3:])]["draw"]["overrides"]["y0"]
        assert set(c["results"]) == {"C1", "PID"}
        for r in c["results"].values():
            assert set(r) == set(ev.RESULT_KEYS)
    for a in s["aggregate"].values():
        assert set(a) == set(ev.AGGREGATE_KEYS)
    assert s["aggregate"]["C1"]["median_Az"] == np.median([c["results"]["C1"]["Az"] for c in s["conditions"]])
    md = (out / "summary.md").read_text()
    assert "cvar10_Az" in md and "envelope-v0/example3-random/001" in md
    assert (out / "az_cdf.png").stat().st_size > 1000 and (out / "envelope_maps.png").stat().st_size > 1000


def test_cli_refuses_bad_suite_controller_and_agent(tmp_path, capsys):
    for argv, msg in [(["--suite", "envelope-v9", "--controller", "C1"], "invalid choice: 'envelope-v9'"),
                      (["--suite", "envelope-v0", "--controller", "C9"], "invalid choice: 'C9'"),
                      (["--suite", "envelope-v0", "--agent", str(tmp_path)], "no config.json there"),
                      (["--suite", "envelope-v0"], "give at least one --controller or --agent")]:
        with pytest.raises(SystemExit):
            ev.main([*argv, "--out", str(tmp_path / "o")])
        assert msg in capsys.readouterr().err


def test_a_committed_run_evaluates_on_suite_conditions():
    run = "results/benchmark/runs/mismatch/sac-residual-ref/seed0"
    scs = [s.with_overrides(**SHORT) for s in suites.load("envelope-v0")[32:34]]
    res = ev.agent_results(run, scs, [1, 2])
    assert len(res) == 2
    for r in res:
        assert set(r) == set(ev.RESULT_KEYS) and math.isfinite(r["Az"]) and r["Az"] > 0.0
    assert res[0]["Az"] != res[1]["Az"]


@pytest.mark.parametrize("suite, index", [("envelope-v0", 4), ("envelope-v0", 40), ("envelope-ood-v0", 20)])
def test_committed_results_reproduce_for_one_condition(suite, index):
    committed = json.loads((ev.Path(__file__).resolve().parent.parent / "results" / "envelope" / suite
                            / "summary.json").read_text())
    cond = committed["conditions"][index]
    sc = suites.load(suite)[index]
    assert sc.name == cond["id"]
    for name, want in cond["results"].items():
        assert ev.scripted_result(name, sc, cond["scenario"]["seed"]) == want
