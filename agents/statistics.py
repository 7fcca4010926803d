"""Aggregate statistics over a suite's conditions, with stratified bootstrap intervals.

Point estimates (over one row's per-condition scores, lower is better for Az):

- :func:`iqm`: the interquartile mean, the mean of the middle 50 % after sorting (the lowest and the
  highest ``floor(n / 4)`` dropped: scipy's ``trim_mean(x, 0.25)``, rliable's IQM);
- :func:`cvar`: the mean of the worst ``alpha`` fraction (the highest scores), at least one;
- :func:`win_rate`: the fraction of conditions where a row is strictly below another;
- :func:`probability_of_improvement`: P(X < Y) over all pairs of conditions, ties counting one half
  (rliable's probability of improvement, on errors instead of returns).

Intervals (:func:`bootstrap_ci`): percentile intervals of the stratified bootstrap of Agarwal et al.
(NeurIPS 2021, rliable): the data of one row is an array ``(runs, conditions)`` (one run for a
scripted controller, the training seeds for a learned group); each resample draws, independently
for every condition (the strata), ``runs`` runs with replacement, and the statistic is computed on
the resampled array. With one run this is the bootstrap over conditions within each condition's
stratum... which would be degenerate, so a single-run row resamples the conditions themselves
(rliable does the same: its strata are the tasks only when there are several runs per task).

The resampling uses numpy's PCG64 with a fixed seed, so every interval is reproducible bit for bit.
"""

from __future__ import annotations

import math

import numpy as np

DEFAULT_SEED = 20_211_206        # fixed: the intervals must regenerate bit for bit
DEFAULT_REPS = 2000
DEFAULT_CONFIDENCE = 0.95


def iqm(x: np.ndarray) -> float:
    """Interquartile mean of the flattened ``x``: mean of the sorted values [floor(n/4), n - floor(n/4))."""
    a = np.sort(np.asarray(x, dtype=float).ravel())
    n = a.size
    cut = int(math.floor(0.25 * n))
    return float(np.mean(a[cut:n - cut]))


def cvar(x: np.ndarray, alpha: float = 0.1) -> float:
    """Mean of the worst (highest) ``ceil(alpha n)`` values of the flattened ``x``, at least one."""
    if not 0.0 < alpha <= 1.0:
        raise ValueError(f"alpha = {alpha!r} is outside the allowed range (0, 1]")
    a = np.sort(np.asarray(x, dtype=float).ravel())
    worst = max(1, int(math.ceil(alpha * a.size)))
    return float(np.mean(a[a.size - worst:]))
