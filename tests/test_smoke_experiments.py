"""Smoke runs of the experiments' code paths that the other tests leave out: the bench on its tiny
budget, long_run on a few thousand steps, the paper reproduction with its figures."""

from __future__ import annotations

import json

import pytest

from experiments.bench import driver as bench
from experiments.checks import long_run


@pytest.mark.costly(4)
def test_bench_tiny_budget_writes_every_figure(tmp_path):
    out = tmp_path / "bench.json"
    res = bench.main(["--tiny", "--skip-reproduce", "--out", str(out)])
    saved = json.loads(out.read_text())
    assert saved["budget"] == "tiny" and set(saved) == set(res)
    assert all(v > 0.0 for v in saved["step_us_median"].values())
    for key in ("substeps_per_s", "vector_env_64_step_us", "vs_solve_ivp", "sac_env_fraction"):
        assert saved[key] > 0.0, key


@pytest.mark.costly(4)
def test_long_run_few_thousand_steps(tmp_path):
    out = tmp_path / "long.json"
    res = long_run.main(["--steps", "4000", "--seed", "3", "--out", str(out)])
    saved = json.loads(out.read_text())
    assert saved["steps"] == 4000 and len(saved["samples"]) == 10 and saved["episodes"] >= 1
    assert saved["samples"][-1]["step"] == 4000 and res["rss_growth_mib"] < 8.0
    assert 0.0 < saved["us_per_step"] < 1e4


def test_reproduce_paper_with_figures(reproduction):
    tmp_path = reproduction
    pngs = sorted(p.name for p in tmp_path.glob("*.png"))
    assert len(pngs) >= 13, pngs  # Figs. 2-14
    assert all((tmp_path / n).stat().st_size > 10_000 for n in pngs)
    assert json.loads((tmp_path / "summary.json").read_text())["example1"]["C1"]["violated"] is False
