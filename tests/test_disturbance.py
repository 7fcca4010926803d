"""The disturbance profiles' two evaluators: direct sin/cos and the integrator's rotated phasors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydro_env.disturbance import (
    PHASOR_SHAPE,
    Disturbance,
    disturbance_eval,
    disturbance_from_phasors,
    phasors_advance,
    phasors_start,
)
from hydro_env.scenarios import PAPER_DISTURBANCE

# a disturbance with four distinct frequencies, so that a mixed-up index shows
DISTINCT = Disturbance(damping_rel=0.3, damping_omega=0.7, bulk_rel=0.2, bulk_omega=2.3,
                       force_amp=50.0, force_omega=5.1, flow_amp=3e-6, flow_omega=11.0)


def _by_hand(d: Disturbance, t: float) -> np.ndarray:
    return np.array([1.0 + d.damping_rel * math.sin(d.damping_omega * t),
                     1.0 + d.bulk_rel * math.sin(d.bulk_omega * t),
                     d.force_amp * math.sin(d.force_omega * t),
                     d.flow_amp * math.sin(d.flow_omega * t),
                     d.flow_amp * math.cos(d.flow_omega * t)])


@pytest.mark.parametrize("dist", [PAPER_DISTURBANCE, DISTINCT])
@pytest.mark.parametrize("t", [0.0, 0.37, 9.999])
def test_direct_evaluation_by_hand(dist, t):
    out = np.zeros(5)
    disturbance_eval(dist.to_array(), t, out)
    np.testing.assert_allclose(out, _by_hand(dist, t), rtol=1e-15, atol=0.0)


@pytest.mark.parametrize("dist", [PAPER_DISTURBANCE, DISTINCT])
@pytest.mark.parametrize("t0,step,n_nodes", [(0.0, 5e-5, 21), (7.123, 5e-5, 21), (3.0, 5e-6, 201)])
def test_rotated_phasors_match_direct_evaluation(dist, t0, step, n_nodes):
    """Node j of a period (j rotations from the exactly evaluated start) against sin/cos at
    t0 + j step: within about j ulp of each value's scale, plus the rounding of the direct
    evaluation's own argument w t (eps |w t|, 1e-14 at w t = 80 rad)."""
    d = dist.to_array()
    cache = np.zeros(PHASOR_SHAPE)
    ph, rot = phasors_start(d, t0, step, cache)
    scale = np.array([1.0, 1.0, max(dist.force_amp, 1e-300), dist.flow_amp, dist.flow_amp])
    worst = 0.0
    for j in range(n_nodes):
        got = np.array(disturbance_from_phasors(d, ph))
        want = _by_hand(dist, t0 + j * step)
        worst = max(worst, float(np.max(np.abs(got - want) / scale)))
        ph = phasors_advance(ph, rot)
    w_max = max(dist.damping_omega, dist.bulk_omega, dist.force_omega, dist.flow_omega)
    argument = 4.0 * np.finfo(float).eps * w_max * (t0 + n_nodes * step)
    assert worst <= 4e-16 * n_nodes + argument + 1e-15


def test_rotation_cache_follows_its_key():
    """A cached rotation is reused for the same (w, step) and recomputed when either changes."""
    cache = np.zeros(PHASOR_SHAPE)
    d = DISTINCT.to_array()
    _, rot = phasors_start(d, 1.0, 1e-4, cache)
    assert rot[6] == math.cos(11.0 * 1e-4) and rot[7] == math.sin(11.0 * 1e-4)
    _, rot = phasors_start(d, 2.0, 3e-4, cache)  # another step
    assert rot[6] == math.cos(11.0 * 3e-4) and rot[1] == math.sin(0.7 * 3e-4)
    d2 = Disturbance(flow_omega=4.0).to_array()  # another frequency, same step
    _, rot = phasors_start(d2, 2.0, 3e-4, cache)
    assert rot[6] == math.cos(4.0 * 3e-4)
