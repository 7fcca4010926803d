"""experiments.studies.compare_backends: the seed spread recovered from the benchmark's t-interval, Welch's
test against SciPy's, and the refusal of unequal budgets."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from experiments.benchmark import mean_ci
from experiments.studies.compare_backends import _std, compare, welch


def _summary(values: dict[str, list[float]], budget: dict | None = None) -> dict:
    agents = {}
    for name, xs in values.items():
        e = mean_ci(xs)
        agents[name] = {k: e for k in ("Mz", "Az", "Sz")} | {"seeds": len(xs), "violations": 0}
    return {"budget": budget or {"timesteps": 10, "seeds": 5}, "scenarios": {"example3": agents},
            "meta": {"wall_time_s": 10.0, "train_s": {"a": 4.0}, "hyperparameters": {}}}


def test_std_is_recovered_from_the_interval_and_welch_matches_scipy():
    rng = np.random.default_rng(0)
    x, y = rng.normal(1.0, 0.2, 5), rng.normal(1.3, 0.5, 5)
    assert _std(mean_ci(list(x)), 5) == pytest.approx(x.std(ddof=1), rel=1e-12)
    ref = stats.ttest_ind(x, y, equal_var=False).pvalue
    assert welch(x.mean(), x.std(ddof=1), 5, y.mean(), y.std(ddof=1), 5) == pytest.approx(ref, rel=1e-10)


def test_compare_flags_disjoint_intervals_and_refuses_other_budgets():
    a = _summary({"SAC": [1.0, 1.1, 0.9, 1.05, 0.95], "C1": [2.0]})
    b = _summary({"SAC": [2.0, 2.1, 1.9, 2.05, 1.95], "C1": [2.0]})
    rows = {r["agent"]: r for r in compare(a, b)["rows"]}
    assert rows["SAC"]["Az"]["intervals_overlap"] is False and rows["SAC"]["Az"]["welch_p"] < 1e-4
    assert rows["SAC"]["Az"]["ratio_b_over_a"] == pytest.approx(2.0)
    assert "welch_p" not in rows["C1"]["Az"]  # one value: no interval
    assert compare(a, a)["rows"][0]["Az"]["intervals_overlap"] is True
    with pytest.raises(ValueError, match="timesteps"):
        compare(a, _summary({"SAC": [1.0, 1.0]}, budget={"timesteps": 20, "seeds": 5}))
