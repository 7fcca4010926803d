"""Aggregate statistics of a row's per-condition scores, with stratified bootstrap intervals.

A row's scores are an array ``(runs, conditions)``: one run for a scripted controller, one per
training seed for a learned group. Lower is better (Az). Point estimates pool runs and conditions:

- the median and the mean of all values (rliable's median is the median of the per-condition run
  means: the same for a one-run row);
- :func:`iqm`: the interquartile mean, the mean of the sorted values after the lowest and the highest
  ``floor(n / 4)`` are dropped (scipy's ``trim_mean(x, 0.25)``, rliable's IQM);
- :func:`cvar`: the mean of the worst (highest) ``ceil(alpha n)`` values, at least one;
- :func:`win_rate`: per condition the fraction of run pairs (x, y) with x < y, averaged over
  conditions (for a one-run reference: the fraction of a row's episodes below the reference's);
- :func:`probability_of_improvement`: the same with ties counting one half: rliable's probability of
  improvement (per task the Mann-Whitney U over run pairs, averaged over tasks), on errors.

Intervals (:func:`bootstrap_ci`) are percentile intervals of the stratified bootstrap of Agarwal et
al. (NeurIPS 2021), rliable's ``StratifiedBootstrap(task_bootstrap=True)``: each replicate draws the
conditions with replacement and, for every drawn condition, its runs with replacement (the runs of a
condition are its stratum). A scripted row (one run) is thus resampled over conditions, a learned
group over training seeds x conditions. Two rows compared on the same conditions
(:func:`paired_bootstrap_ci`, for the probability of improvement) share each replicate's draw of
conditions and resample their runs independently.

The draws come from numpy's PCG64 with a fixed seed: every interval regenerates bit for bit.
:func:`shared_ranks` turns intervals into ranks that claim no ordering between overlapping rows.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

DEFAULT_SEED = 20_211_206        # fixed: the intervals must regenerate bit for bit
DEFAULT_REPS = 2000
DEFAULT_CONFIDENCE = 0.95

# a statistic of a stack of replicates: (..., runs, conditions) -> (...)
Statistic = Callable[[np.ndarray], np.ndarray]


def _pooled_sorted(x: np.ndarray) -> np.ndarray:
    """(..., runs, conditions) -> (..., runs * conditions), sorted along the last axis."""
    a = np.asarray(x, dtype=float)
    return np.sort(a.reshape(*a.shape[:-2], -1) if a.ndim >= 2 else a, axis=-1)


def iqm_of(x: np.ndarray) -> np.ndarray:
    """The IQM over the last two axes (runs, conditions) of ``x`` (or over a 1-d ``x``)."""
    a = _pooled_sorted(x)
    cut = int(math.floor(0.25 * a.shape[-1]))
    return np.mean(a[..., cut:a.shape[-1] - cut], axis=-1)


def cvar_of(x: np.ndarray, alpha: float = 0.1) -> np.ndarray:
    """The mean of the worst ``ceil(alpha n)`` values (at least one) over the last two axes."""
    if not 0.0 < alpha <= 1.0:
        raise ValueError(f"alpha = {alpha!r} is outside the allowed range (0, 1]")
    a = _pooled_sorted(x)
    worst = max(1, int(math.ceil(alpha * a.shape[-1])))
    return np.mean(a[..., a.shape[-1] - worst:], axis=-1)


def median_of(x: np.ndarray) -> np.ndarray:
    return np.median(_pooled_sorted(x), axis=-1)


def mean_of(x: np.ndarray) -> np.ndarray:
    return np.mean(_pooled_sorted(x), axis=-1)  # sorted: the same summation order as aggregate()


def iqm(x: np.ndarray) -> float:
    """Interquartile mean of all of ``x``: the sorted values [floor(n/4), n - floor(n/4)) averaged."""
    return float(iqm_of(np.asarray(x, dtype=float).reshape(1, -1)))


def cvar(x: np.ndarray, alpha: float = 0.1) -> float:
    """Mean of the worst (highest) ``ceil(alpha n)`` values of all of ``x``, at least one."""
    return float(cvar_of(np.asarray(x, dtype=float).reshape(1, -1), alpha))


STATISTICS: dict[str, Statistic] = {"median": median_of, "iqm": iqm_of, "mean": mean_of, "cvar10": cvar_of}


def as_scores(x: np.ndarray | Sequence[float] | Sequence[Sequence[float]]) -> np.ndarray:
    """A row's scores as a finite-or-inf float array (runs, conditions); a 1-d input is one run."""
    a = np.asarray(x, dtype=float)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[0] < 1 or a.shape[1] < 1:
        raise ValueError(f"scores of shape {a.shape} must be (runs, conditions) with at least one of each")
    if np.isnan(a).any():
        raise ValueError("scores hold NaN: a failed episode's Az must be recorded as a number or inf")
    return a


def _check_bootstrap(reps: int, confidence: float) -> None:
    if isinstance(reps, bool) or not isinstance(reps, int) or not 1 <= reps <= 1_000_000:
        raise ValueError(f"reps = {reps!r} must be an integer in [1, 1000000]")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence = {confidence!r} is outside the allowed range (0, 1)")


def _percentile_interval(dist: np.ndarray, confidence: float) -> tuple[float, float]:
    tail = 100.0 * (1.0 - confidence) / 2.0
    lo, hi = np.percentile(dist, [tail, 100.0 - tail])
    return float(lo), float(hi)


def resample(scores: np.ndarray, rng: np.random.Generator, reps: int,
             conditions: np.ndarray | None = None) -> np.ndarray:
    """``reps`` stratified bootstrap replicates of ``scores`` (runs, conditions): shape (reps, runs,
    conditions). ``conditions`` (reps, conditions): the drawn condition indices (a paired
    comparison's shared draw); drawn here when None. A one-run row draws no run indices."""
    r, m = scores.shape
    if conditions is None:
        conditions = rng.integers(0, m, size=(reps, m))
    if r == 1:
        return scores[0][conditions][:, None, :]
    runs = rng.integers(0, r, size=(reps, r, m))
    return scores[runs, conditions[:, None, :]]


def bootstrap_distribution(scores: np.ndarray, statistic: Statistic, *, reps: int = DEFAULT_REPS,
                           seed: int = DEFAULT_SEED) -> np.ndarray:
    """The statistic on ``reps`` stratified bootstrap replicates of ``scores`` (see the module)."""
    s = as_scores(scores)
    _check_bootstrap(reps, DEFAULT_CONFIDENCE)
    rng = np.random.Generator(np.random.PCG64(seed))
    return np.asarray(statistic(resample(s, rng, reps)), dtype=float)


def bootstrap_ci(scores: np.ndarray, statistic: Statistic, *, reps: int = DEFAULT_REPS,
                 confidence: float = DEFAULT_CONFIDENCE, seed: int = DEFAULT_SEED) -> tuple[float, float]:
    """The percentile interval of the statistic over the stratified bootstrap of ``scores``."""
    _check_bootstrap(reps, confidence)
    return _percentile_interval(bootstrap_distribution(scores, statistic, reps=reps, seed=seed), confidence)


def _pair_rates(x: np.ndarray, y: np.ndarray, tie: float) -> np.ndarray:
    """Per condition, over run pairs: P(x < y) + tie P(x == y); x (..., rx, m), y (..., ry, m)."""
    xe, ye = x[..., :, None, :], y[..., None, :, :]
    return np.mean((xe < ye) + tie * (xe == ye), axis=(-3, -2))


def _check_paired(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a, b = as_scores(x), as_scores(y)
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"the rows compared have {a.shape[1]} and {b.shape[1]} conditions: they must be "
                         "scored on the same conditions")
    return a, b


def win_rate(x: np.ndarray, y: np.ndarray) -> float:
    """The fraction of conditions (and run pairs) where ``x`` is strictly below ``y``."""
    a, b = _check_paired(x, y)
    return float(np.mean(_pair_rates(a, b, 0.0)))


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> float:
    """P(x < y) per condition over run pairs, ties one half, averaged over conditions (rliable's
    probability of improvement of x over y, for scores where lower is better)."""
    a, b = _check_paired(x, y)
    return float(np.mean(_pair_rates(a, b, 0.5)))


PairedStatistic = Callable[[np.ndarray, np.ndarray], np.ndarray]


def paired_bootstrap_ci(x: np.ndarray, y: np.ndarray, statistic: PairedStatistic, *,
                        reps: int = DEFAULT_REPS, confidence: float = DEFAULT_CONFIDENCE,
                        seed: int = DEFAULT_SEED) -> tuple[float, float]:
    """The percentile interval of ``statistic(x_rep, y_rep)`` (stacks of replicates) where each
    replicate draws the conditions once for both rows and each row's runs independently."""
    a, b = _check_paired(x, y)
    _check_bootstrap(reps, confidence)
    rng = np.random.Generator(np.random.PCG64(seed))
    cond = rng.integers(0, a.shape[1], size=(reps, a.shape[1]))
    dist = np.asarray(statistic(resample(a, rng, reps, cond), resample(b, rng, reps, cond)), dtype=float)
    return _percentile_interval(dist, confidence)


def probability_of_improvement_ci(x: np.ndarray, y: np.ndarray, **kw: object) -> tuple[float, float]:
    """:func:`paired_bootstrap_ci` of :func:`probability_of_improvement`."""
    return paired_bootstrap_ci(x, y, lambda a, b: np.mean(_pair_rates(a, b, 0.5), axis=-1), **kw)


def point_and_ci(scores: np.ndarray, name: str, **kw: object) -> dict[str, float | list[float]]:
    """``{"value": statistic on scores, "ci": [lo, hi]}`` for a statistic of :data:`STATISTICS`."""
    if name not in STATISTICS:
        raise ValueError(f"statistic = {name!r} is not one of {list(STATISTICS)}")
    s = as_scores(scores)
    fn = STATISTICS[name]
    lo, hi = bootstrap_ci(s, fn, **kw)
    return {"value": float(fn(s)), "ci": [lo, hi]}


def shared_ranks(intervals: Sequence[tuple[float, float]]) -> list[int]:
    """Ranks (1 = lowest) from intervals, claiming no ordering between rows whose intervals overlap:
    rows are grouped into the connected components of the overlap relation (a chain of overlapping
    intervals is one group) and the groups numbered from the lowest. Rows in different groups are
    therefore separated: every interval of a lower group lies entirely below every interval of a
    higher one."""
    for i, (lo, hi) in enumerate(intervals):
        if not lo <= hi:
            raise ValueError(f"interval {i} = ({lo!r}, {hi!r}) must have lo <= hi")
    order = sorted(range(len(intervals)), key=lambda i: (intervals[i][0], intervals[i][1]))
    ranks = [0] * len(intervals)
    group, reach = 0, -math.inf
    for i in order:
        lo, hi = intervals[i]
        if lo > reach:  # starts above everything so far: a new group
            group += 1
        reach = max(reach, hi)
        ranks[i] = group
    return ranks
