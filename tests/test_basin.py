"""Cheap basin facts (docs/c1-envelope.md): from far starts C1-AW converges to its nominal error,
the paper's C1 does not; and the helpers of experiments.studies.basin."""

from __future__ import annotations

import numpy as np
import pytest

from agents.controller import make_controller
from agents.rollout import L_E, L_T, rollout
from experiments.studies.basin import MARGIN, holds, starts, window_means
from hydro_env.metrics import tracking_indices
from hydro_env.scenarios import make_scenario

# 4 s episodes, Az over 2-4 s: enough for the transient from a far start to settle or wind up
SHORT = {"duration": 4.0, "steady_window": (2.0, 4.0)}
FAR_STARTS = [("example3", -0.2), ("example3", 0.3), ("mismatch", -0.2), ("mismatch", 0.3)]


def _az(name, scenario, y0):
    sc = make_scenario(scenario, **SHORT)
    tr = rollout(make_controller(name, sc), sc, seed=0, y0=y0)
    assert tr.n_steps == sc.n_steps and not tr.violated
    return tracking_indices(tr[L_T], tr[L_E], sc.steady_window)["Az"]


@pytest.fixture(scope="module")
def nominal():
    return {(n, s): _az(n, s, 0.0) for n in ("C1", "C1-AW") for s in ("example3", "mismatch")}


@pytest.mark.parametrize("scenario,y0", FAR_STARTS)
def test_c1_aw_converges_from_far_starts(nominal, scenario, y0):
    assert _az("C1-AW", scenario, y0) <= 2.0 * nominal["C1-AW", scenario]


@pytest.mark.parametrize("scenario,y0", FAR_STARTS)
def test_paper_c1_winds_up_from_the_same_starts(nominal, scenario, y0):
    """Documented: from 0.2-0.3 m the paper's C1 ends with Az 1e-2 to 1e-1 m (its states wind up)."""
    assert _az("C1", scenario, y0) > 30.0 * nominal["C1", scenario]


def test_c1_aw_nominal_error_within_ten_percent_of_c1(nominal):
    for s in ("example3", "mismatch"):
        assert nominal["C1-AW", s] <= 1.1 * nominal["C1", s]


def test_starts_span_the_bound_interval_with_margins():
    sc = make_scenario("example3")
    f1, _, f2, _ = sc.bounds(0.0)
    ys = starts(sc, 15)
    m = MARGIN * (f1 + f2)
    assert len(ys) == 15 and ys[0] == pytest.approx(-f1 + m) and ys[-1] == pytest.approx(f2 - m)
    assert np.all(np.diff(ys) > 0)


def test_holds_needs_a_complete_episode_within_the_factor():
    ok = {"complete": True, "violated": False, "Az": 1.9e-5}
    assert holds(ok, 1e-5, 2.0)
    assert not holds(ok | {"Az": 2.1e-5}, 1e-5, 2.0)
    assert not holds(ok | {"violated": True}, 1e-5, 2.0)
    assert not holds(ok | {"complete": False, "Az": None}, 1e-5, 2.0)


class _Tr:
    def __init__(self, t, e):
        self.t, self.e, self.n_steps = t, e, len(t) - 1

    def __getitem__(self, col):
        return self.t if col == L_T else self.e


def test_window_means():
    t = np.arange(0, 30.001, 0.5)
    e = np.where(t < 10, 1.0, np.where(t < 20, -3.0, 2.0))
    assert window_means(_Tr(t, e)) == [1.0, 3.0, 2.0]
