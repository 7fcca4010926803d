"""The experiments' command lines: the paper reproduction's claims and the benchmark smoke run."""

from __future__ import annotations

import json

import pytest

from experiments import benchmark


def test_summary_has_the_agreed_shape(reproduction):
    s = json.loads((reproduction / "summary.json").read_text())
    assert set(s) == {"example1", "example2", "example3"}
    assert set(s["example1"]) == {"window_s", "C1", "C2", "C3", "C4", "C5"}
    for name in ("C1", "C2", "C3", "C4", "C5"):
        assert set(s["example1"][name]) == {"Mz", "Az", "Sz", "violated"}
    assert set(s["example2"]) == {"tP_s", "runs"}
    assert all(set(r) == {"x0_m", "e_at_tP_m", "Mz", "violated"} for r in s["example2"]["runs"])
    assert set(s["example3"]) == {"window_s", "C1", "PID"}
    assert (reproduction / "table2.md").exists() and (reproduction / "variants.json").exists()


def test_paper_claims_hold(reproduction):
    s = json.loads((reproduction / "summary.json").read_text())
    e1 = s["example1"]
    assert e1["C1"]["Mz"] <= 1e-3
    for other in ("C2", "C3", "C4", "C5"):
        assert e1["C1"]["Mz"] <= 0.1 * e1[other]["Mz"], other
    runs = s["example2"]["runs"]
    e_tp = [abs(r["e_at_tP_m"]) for r in runs]
    span = max(r["x0_m"] for r in runs) - min(r["x0_m"] for r in runs)
    assert len(runs) >= 5 and span >= 0.5 and max(e_tp) <= 3 * min(e_tp)
    e3 = s["example3"]
    assert e3["C1"]["Mz"] < e3["PID"]["Mz"] and e3["C1"]["Az"] < e3["PID"]["Az"]
    assert not any(e1[c]["violated"] for c in ("C1",)) and not e3["C1"]["violated"]
    assert not any(r["violated"] for r in runs)


@pytest.mark.costly(8)
def test_benchmark_quick_smoke(quick_benchmark):
    s, tmp_path = quick_benchmark
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert set(saved["budget"]) >= {"timesteps", "seeds", "agent_period_s"}
    assert set(saved["scenarios"]) == {"example3"}  # the fixture's --scenarios
    for scen in saved["scenarios"]:
        ctrls = saved["scenarios"][scen]
        assert set(ctrls) == {"C1", "PID", "SAC-residual", "SAC-residual-ref", "SAC"}
        for r in ctrls.values():
            assert set(r) >= {"Mz", "Az", "Sz", "RMSE", "violations", "seeds"}
            assert set(r["Az"]) == {"mean", "ci95"}
    assert (tmp_path / "benchmark.md").exists()
    assert s["scenarios"]["example3"]["C1"]["violations"] == 0
    (tmp_path / "errors_example3.png").unlink()
    benchmark.main(["--out", str(tmp_path), "--replot"])
    assert (tmp_path / "errors_example3.png").stat().st_size > 0
