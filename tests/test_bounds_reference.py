"""Reference yd(t), output bounds F1(t), F2(t) and the constraint margin: values and derivatives."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydro_env.bounds import OutputBounds, SineBound, bounds_eval
from hydro_env.constraint import bound_margin
from hydro_env.reference import SineReference, reference_eval
from hydro_env.scenario import sine_bounds
from hydro_env.scenarios import SCENARIOS

REFS = [SineReference(), SineReference(0.01, math.pi), SineReference(0.2, 0.5 * math.pi, phase=0.7,
                                                                       rise_time=0.3)]
TIMES = np.linspace(0.013, 9.7, 97)


def _ref(r: SineReference, t: float) -> np.ndarray:
    out = np.empty(3)
    reference_eval(r.to_array(), t, out)
    return out


@pytest.mark.parametrize("ref", REFS)
def test_reference_value_by_hand(ref):
    for t in TIMES:
        want = ref.amplitude * math.sin(ref.omega * t + ref.phase) * (1 - math.exp(-t / ref.rise_time))
        assert _ref(ref, t)[0] == pytest.approx(want, rel=1e-13, abs=1e-16)
        assert ref(t) == tuple(_ref(ref, t))


@pytest.mark.parametrize("ref", REFS)
def test_reference_derivatives_by_central_differences(ref):
    h = 1e-5
    for t in TIMES:
        lo, mid, hi = _ref(ref, t - h), _ref(ref, t), _ref(ref, t + h)
        scale = ref.amplitude * (1 + ref.omega) ** 2
        assert (hi[0] - lo[0]) / (2 * h) == pytest.approx(mid[1], abs=1e-7 * scale)
        assert (hi[1] - lo[1]) / (2 * h) == pytest.approx(mid[2], abs=1e-7 * scale)


def test_reference_soft_start():
    for ref in REFS[:2]:  # phase 0: yd(0) = dyd(0) = 0
        assert _ref(ref, 0.0)[:2] == pytest.approx([0.0, 0.0], abs=1e-15)
    assert _ref(REFS[2], 0.0)[0] == 0.0 and _ref(REFS[2], 0.0)[1] != 0.0  # a phase gives a rate step


BOUNDS = [sine_bounds((1.0, 0.2, 0.5 * math.pi), (0.9, 0.2, math.pi)),
          OutputBounds(SineBound(0.3, 0.1, 2.0, -0.4), SineBound(0.5, 0.05, 7.0, 1.1))]


@pytest.mark.parametrize("bnd", BOUNDS)
def test_bounds_values_and_derivatives(bnd):
    lo, up = bnd.lower, bnd.upper
    out, lo_h, hi_h = np.empty(4), np.empty(4), np.empty(4)
    h = 1e-5
    for t in TIMES:
        bounds_eval(bnd.to_array(), t, out)
        f1 = lo.offset + lo.amplitude * math.sin(lo.omega * t + lo.phase)
        f2 = up.offset + up.amplitude * math.sin(up.omega * t + up.phase)
        assert out[0] == pytest.approx(f1, rel=1e-14) and out[2] == pytest.approx(f2, rel=1e-14)
        bounds_eval(bnd.to_array(), t - h, lo_h)
        bounds_eval(bnd.to_array(), t + h, hi_h)
        assert (hi_h[0] - lo_h[0]) / (2 * h) == pytest.approx(out[1], abs=1e-8)
        assert (hi_h[2] - lo_h[2]) / (2 * h) == pytest.approx(out[3], abs=1e-8)
        assert lo.minimum <= out[0] <= lo.maximum and up.minimum <= out[2] <= up.maximum
        assert bnd(t) == tuple(out)


def test_paper_bounds_use_cosine_upper():
    b = sine_bounds((0.3, 0.1, 0.5 * math.pi), (0.4, 0.1, math.pi))
    for t in TIMES:
        f1, _, f2, _ = b(t)
        assert f1 == pytest.approx(0.3 + 0.1 * math.sin(0.5 * math.pi * t), rel=1e-14)
        assert f2 == pytest.approx(0.4 + 0.1 * math.cos(math.pi * t), rel=1e-14)
    assert b.max_extent == pytest.approx(0.5)
    assert sine_bounds((0.3, 0.1, 1.0), (0.4, 0.1, 1.0), f2_cosine=False)(0.0)[2] == pytest.approx(0.4)


def test_margin():
    assert bound_margin(0.0, 0.3, 0.5) == pytest.approx(0.3)
    assert bound_margin(0.45, 0.3, 0.5) == pytest.approx(0.05)
    assert bound_margin(-0.25, 0.3, 0.5) == pytest.approx(0.05)
    assert bound_margin(0.5, 0.3, 0.5) == 0.0 and bound_margin(-0.31, 0.3, 0.5) < 0.0


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_scenario_bounds_positive(name):
    sc = SCENARIOS[name]()
    assert sc.bounds.lower.minimum > 0.0 and sc.bounds.upper.minimum > 0.0
