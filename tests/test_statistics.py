"""agents.statistics: the point estimates against hand-computed cases and rliable, the stratified
bootstrap against an exactly enumerable case and rliable's resampling, and ranks from intervals."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import rliable.metrics as rlm
import scipy.stats

from agents import statistics as st
from agents.evaluation import aggregate


def test_iqm_and_cvar_by_hand():
    x = np.array([5.0, 1.0, 100.0, 2.0, 3.0, 4.0, 0.0, 7.0])  # sorted 0 1 2 3 4 5 7 100; n/4 = 2 cut
    assert st.iqm(x) == np.mean([2.0, 3.0, 4.0, 5.0])
    assert st.cvar(x, 0.1) == 100.0  # ceil(0.8) = 1 worst
    assert st.cvar(x, 0.25) == np.mean([7.0, 100.0])
    assert st.iqm(np.arange(7.0)) == np.mean([1.0, 2.0, 3.0, 4.0, 5.0])  # floor(7/4) = 1 each end
    with pytest.raises(ValueError, match="alpha = 0"):
        st.cvar(x, 0.0)


def test_point_estimates_equal_rliable_and_scipy():
    rng = np.random.default_rng(1)
    for shape in [(1, 37), (5, 64), (3, 10)]:
        x = rng.lognormal(size=shape)
        assert st.iqm(x) == pytest.approx(rlm.aggregate_iqm(x), rel=1e-14)
        assert st.iqm(x) == pytest.approx(scipy.stats.trim_mean(x, 0.25, axis=None), rel=1e-14)
        # pooled over runs and conditions; rliable's median is the median of the per-task run means,
        # the same for one run
        assert float(st.median_of(x)) == np.median(x)
        if shape[0] == 1:
            assert float(st.median_of(x)) == rlm.aggregate_median(x)
        assert float(st.mean_of(x)) == pytest.approx(rlm.aggregate_mean(x), rel=1e-14)
        y = rng.lognormal(size=(2, shape[1]))
        # rliable's P(X > Y) on returns is P(x < y) on errors: negate
        assert st.probability_of_improvement(x, y) == pytest.approx(
            rlm.probability_of_improvement(-x, -y), abs=1e-14)


def test_suite_aggregate_uses_the_same_iqm_and_cvar():
    az = np.random.default_rng(2).lognormal(size=64)
    agg = aggregate([{"Az": a, "failed": False, "violated": False} for a in az])
    assert agg["iqm_Az"] == st.iqm(az) and agg["cvar10_Az"] == st.cvar(az, 0.1)
    assert agg["mean_Az"] == float(st.mean_of(az[None, :])) and agg["median_Az"] == float(st.median_of(az))


def test_win_rate_and_probability_of_improvement_by_hand():
    x = np.array([1.0, 2.0, 3.0, 4.0])
    y = np.array([2.0, 2.0, 1.0, 5.0])
    assert st.win_rate(x, y) == 0.5                      # 1 < 2, 4 < 5
    assert st.probability_of_improvement(x, y) == 0.625  # plus one tie at 1/2
    runs = np.array([[1.0, 9.0], [3.0, 0.0]])            # two runs, two conditions
    ref = np.array([2.0, 1.0])
    assert st.win_rate(runs, ref) == np.mean([0.5, 0.5])
    with pytest.raises(ValueError, match="same conditions"):
        st.win_rate(x, y[:3])


def test_bootstrap_interval_equals_the_exact_enumeration():
    # 4 conditions, one run: the 256 equally likely resamples' means; 2.5 % of the mass lies at
    # sums 4, 5 (5/256 = 1.95 %) plus part of sum 6, so the exact percentile interval is (1.5, 3.5)
    x = np.array([1.0, 2.0, 3.0, 4.0])
    means = sorted(np.mean(r) for r in itertools.product(x, repeat=4))
    cdf = np.arange(1, 257) / 256
    exact_lo = means[int(np.searchsorted(cdf, 0.025))]
    exact_hi = means[int(np.searchsorted(cdf, 0.975))]
    assert (exact_lo, exact_hi) == (1.5, 3.5)
    assert st.bootstrap_ci(x, st.mean_of, reps=20_000) == (exact_lo, exact_hi)
    # two runs of one condition: the stratified draw is over the runs only, the same distribution
    d = st.bootstrap_distribution(np.array([[0.0], [1.0]]), st.mean_of, reps=8000)
    freq = [np.mean(d == v) for v in (0.0, 0.5, 1.0)]
    for f, p in zip(freq, (0.25, 0.5, 0.25)):
        assert abs(f - p) < 5 * math.sqrt(p * (1 - p) / 8000)


def _rliable_stratified(x: np.ndarray, stat, reps: int, seed: int) -> np.ndarray:
    """rliable's StratifiedBootstrap(task_bootstrap=True).update_indices, transcribed (its module
    needs arch, which does not import beside pandas 3 here): run indices of the array's shape,
    task indices of shape (1, tasks), on numpy's legacy generator."""
    rs = np.random.RandomState(seed)
    r, m = x.shape
    out = []
    for _ in range(reps):
        runs = rs.choice(r, (r, m), replace=True)
        tasks = rs.choice(m, (1, m), replace=True)
        out.append(stat(x[runs, tasks]))
    return np.array(out)


@pytest.mark.parametrize("shape", [(5, 40), (1, 64)])
def test_bootstrap_matches_rliables_resampling(shape):
    x = np.random.default_rng(3).lognormal(size=shape)
    reps = 4000  # the two estimates' own sampling error is a few % of the width at this size
    ours = st.bootstrap_ci(x, st.iqm_of, reps=reps)
    theirs = np.percentile(_rliable_stratified(x, st.iqm, reps, 0), [2.5, 97.5])
    width = theirs[1] - theirs[0]
    assert abs(ours[0] - theirs[0]) < 0.1 * width and abs(ours[1] - theirs[1]) < 0.1 * width


def test_bootstrap_against_rliable_library_when_it_imports():
    try:
        import rliable.library as rly
    except Exception as e:  # noqa: BLE001 - arch's import fails on some pandas versions
        pytest.skip(f"rliable.library does not import here: {e}")
    x = np.random.default_rng(4).lognormal(size=(5, 40))
    _, ci = rly.get_interval_estimates({"a": x}, lambda s: np.array([rlm.aggregate_iqm(s)]), reps=20_000,
                                       task_bootstrap=True, random_state=np.random.RandomState(0))
    ours = st.bootstrap_ci(x, st.iqm_of, reps=20_000)
    width = ci["a"][1, 0] - ci["a"][0, 0]
    assert abs(ours[0] - ci["a"][0, 0]) < 0.05 * width and abs(ours[1] - ci["a"][1, 0]) < 0.05 * width


def test_bootstrap_is_reproducible_bit_for_bit_and_seeded():
    x = np.random.default_rng(5).lognormal(size=(5, 30))
    a = st.bootstrap_distribution(x, st.median_of, reps=500)
    assert np.array_equal(a, st.bootstrap_distribution(x, st.median_of, reps=500))
    assert not np.array_equal(a, st.bootstrap_distribution(x, st.median_of, reps=500, seed=1))
    y = np.random.default_rng(6).lognormal(size=(1, 30))
    lo, hi = st.probability_of_improvement_ci(x, y, reps=500)
    assert (lo, hi) == st.probability_of_improvement_ci(x, y, reps=500)
    assert 0.0 <= lo <= st.probability_of_improvement(x, y) <= hi <= 1.0


def test_point_and_ci_contains_the_estimate():
    x = np.random.default_rng(7).lognormal(size=(3, 50))
    for name in st.STATISTICS:
        r = st.point_and_ci(x, name, reps=500)
        assert r["ci"][0] <= r["value"] <= r["ci"][1], name


def test_bad_inputs_refused_naming_the_field():
    with pytest.raises(ValueError, match="NaN"):
        st.as_scores([1.0, math.nan])
    with pytest.raises(ValueError, match=r"shape \(1, 0\)"):
        st.as_scores([])
    with pytest.raises(ValueError, match="reps = 0"):
        st.bootstrap_ci([1.0, 2.0], st.mean_of, reps=0)
    with pytest.raises(ValueError, match="confidence = 1.5"):
        st.bootstrap_ci([1.0, 2.0], st.mean_of, confidence=1.5)
    with pytest.raises(ValueError, match="statistic = 'mode'"):
        st.point_and_ci([1.0, 2.0], "mode")
    with pytest.raises(ValueError, match="interval 0"):
        st.shared_ranks([(2.0, 1.0)])


def test_overlapping_intervals_share_a_rank():
    assert st.shared_ranks([(0.0, 1.0), (0.5, 2.0), (3.0, 4.0)]) == [1, 1, 2]
    assert st.shared_ranks([(3.0, 4.0), (0.0, 1.0), (1.5, 2.0)]) == [3, 1, 2]
    assert st.shared_ranks([(0.0, 1.0), (0.9, 2.0), (1.9, 3.0)]) == [1, 1, 1]  # a chain is one group
    rng = np.random.default_rng(8)
    for _ in range(200):
        lo = rng.random(6)
        iv = [(a, a + w) for a, w in zip(lo, 0.3 * rng.random(6))]
        ranks = st.shared_ranks(iv)
        for i, j in itertools.combinations(range(6), 2):
            overlap = iv[i][0] <= iv[j][1] and iv[j][0] <= iv[i][1]
            if overlap:
                assert ranks[i] == ranks[j]  # no ordering claimed between overlapping rows
            elif ranks[i] != ranks[j]:  # an ordering claimed: then the lower rank is entirely below
                low, high = (i, j) if ranks[i] < ranks[j] else (j, i)
                assert iv[low][1] < iv[high][0]
