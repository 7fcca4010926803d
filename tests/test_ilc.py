"""agents/iterative_learning.py: the Q-filtered PD-type ILC on the reference of C1 / C1-AW.

Short scenarios (2-3 s) keep the file at a few seconds once the kernels are compiled.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import agents.iterative_learning as ilc
from agents.evaluation import evaluate_scripted
from agents.iterative_learning import ILCConfig, correction_band, correction_rates, ilc_update, run_ilc
from hydro_env.measurement import M_DDYD, M_DYD, M_F1, M_F2, M_T, M_YD
from hydro_env.scenarios import make_scenario

NOISELESS = {"sigma_y": 0.0, "sigma_v": 0.0, "sigma_p1": 0.0, "sigma_p2": 0.0}


def short(name: str = "mismatch", duration: float = 2.0, **kw: object):
    return make_scenario(name, duration=duration, steady_window=(duration / 2, duration), **kw)


def strip(row: dict) -> dict:
    return {k: v for k, v in row.items() if k not in ("iteration", "seed")}


class Recorder:
    """A base controller that records every measurement it is given (the shaped one)."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.seen: list[list[np.ndarray]] = []

    def reset(self) -> None:
        self.inner.reset()
        self.seen.append([])

    def __call__(self, meas: np.ndarray) -> float:
        self.seen[-1].append(meas.copy())
        return self.inner(meas)


@pytest.fixture
def recorder(monkeypatch):
    made: list[Recorder] = []
    real = ilc.make_controller

    def make(name, scenario):
        made.append(Recorder(real(name, scenario)))
        return made[-1]

    monkeypatch.setattr(ilc, "make_controller", make)
    return made


@pytest.mark.parametrize("base", ["C1", "C1-AW"])
def test_zero_gains_give_the_base_controller_bit_for_bit(base):
    sc = short("example3")
    seeds = [5, 6, 7]
    rows = run_ilc(sc, base, iterations=2, seeds=seeds, config=ILCConfig(kp=0.0, kd=0.0))
    assert [r["iteration"] for r in rows] == [0, 1, 2] and [r["seed"] for r in rows] == seeds
    ref, _ = evaluate_scripted(base, sc, seeds)
    for r, e in zip(rows, ref):
        assert strip(r) == e  # every metric, bit for bit, the policy run of the base controller
    # the noise differs per iteration, yet with no learning each iteration is its seed's base run
    same_seed = run_ilc(sc, base, iterations=2, seeds=[5, 5, 5], config=ILCConfig(kp=0.0, kd=0.0))
    assert len({r["Az"] for r in same_seed}) == 1 and same_seed[0]["Az"] == rows[0]["Az"]


def test_deterministic_and_default_seeds():
    sc = short("example3")
    a = run_ilc(sc, "C1", iterations=1)
    b = run_ilc(sc, "C1", iterations=1, seeds=[20_000, 20_001])
    assert a == b and [r["seed"] for r in a] == [20_000, 20_001]


def test_errors_shrink_and_the_flipped_sign_does_not():
    """Noiseless 3 s mismatch, C1-AW, the defaults: observed Az_5 / Az_0 = 0.035 (108 -> 3.8 um; per
    iteration 0.24, 0.35, 0.55, 0.81, 0.94, a contraction towards a floor); asserted < 0.2 and a
    decrease at every iteration. Flipped (kp -> -kp): Az_5 / Az_0 = 17.8 observed, > 2 asserted."""
    sc = short("mismatch", 3.0, **NOISELESS)
    good = [r["Az"] for r in run_ilc(sc, "C1-AW", iterations=5)]
    assert good[5] < 0.2 * good[0]
    assert all(b < a for a, b in zip(good, good[1:]))  # a decrease at every iteration
    flipped = [r["Az"] for r in run_ilc(sc, "C1-AW", iterations=5, config=ILCConfig(kp=-ILCConfig().kp))]
    assert flipped[0] == good[0]
    assert flipped[5] > 2.0 * flipped[0]


def test_shaped_reference_stays_inside_the_margin_band_with_a_huge_gain(recorder):
    sc = short("mismatch")
    margin = 0.05
    rows = run_ilc(sc, "C1-AW", iterations=2, config=ILCConfig(kp=1e4, bound_margin=margin))
    assert len(rows) == 3
    (rec,) = recorder
    at_edge = 0
    for episode in rec.seen[1:]:  # the corrected episodes
        m = np.array(episode)
        f1, f2, yd = m[:, M_F1], m[:, M_F2], m[:, M_YD]
        band = margin * (f1 + f2)
        assert np.all(yd >= -f1 + band - 1e-12) and np.all(yd <= f2 - band + 1e-12)
        at_edge += int(np.sum(np.isclose(yd, -f1 + band, rtol=0, atol=1e-9)
                              | np.isclose(yd, f2 - band, rtol=0, atol=1e-9)))
    assert at_edge > 100  # the huge gain does push the correction onto the band's edges


def test_correction_rates_match_the_correction_fed():
    """What the base controller reads as dyd/dt and d2yd/dt2 is the reference's own rate plus the
    finite-difference rate of the correction it reads in yd."""
    sc = short("example3", **NOISELESS)
    dt = sc.control_period
    d_true = 1e-4 * np.sin(2 * np.pi * 2.0 * dt * np.arange(sc.n_steps))
    dd, ddd = correction_rates(d_true, dt)
    w = 2 * np.pi * 2.0
    t = dt * np.arange(sc.n_steps)
    inner = slice(2, -2)
    assert np.allclose(dd[inner], 1e-4 * w * np.cos(w * t[inner]), rtol=0, atol=1e-4 * w * 1e-4)
    assert np.allclose(ddd[inner], -1e-4 * w * w * np.sin(w * t[inner]), rtol=0, atol=1e-4 * w * w * 1e-3)


def test_fed_derivatives_are_consistent_with_the_fed_correction(recorder):
    sc = short("example3", **NOISELESS)
    dt = sc.control_period
    run_ilc(sc, "C1", iterations=1)
    (rec,) = recorder
    m = np.array(rec.seen[1])
    ref = np.array([sc.reference(t) for t in m[:, M_T]])
    d, dd, ddd = m[:, M_YD] - ref[:, 0], m[:, M_DYD] - ref[:, 1], m[:, M_DDYD] - ref[:, 2]
    assert np.max(np.abs(d)) > 1e-6  # a correction was learned
    fd1 = (d[2:] - d[:-2]) / (2 * dt)
    fd2 = (dd[2:] - dd[:-2]) / (2 * dt)
    assert np.max(np.abs(fd1 - dd[1:-1])) <= 1e-6 * np.max(np.abs(dd)) + 1e-9
    assert np.max(np.abs(fd2 - ddd[1:-1])) <= 1e-6 * np.max(np.abs(ddd)) + 1e-9


def test_update_sign_shift_and_filter():
    sc = short("example3", **NOISELESS)
    dt, n = sc.control_period, sc.n_steps
    band = correction_band(sc, 0.05)
    e = np.full(n + 1, -1e-5)  # y below yd everywhere
    d = ilc_update(np.zeros(n), e, dt, ILCConfig(kp=0.5, kd=0.0), band)
    assert np.allclose(d, 5e-6, rtol=1e-9)  # the reference is raised by kp |e|
    # the shift: a step of the error at period j moves the correction's step to j - shift
    j, s = 1000, 7
    e = np.where(np.arange(n + 1) >= j, -1e-5, 0.0)
    d = ilc_update(np.zeros(n), e, dt, ILCConfig(kp=1.0, kd=0.0, shift_s=s * dt, q_cutoff_hz=50.0), band)
    # zero phase: the filtered step is symmetric about j - s - 1/2, where the step now sits
    assert abs(0.5 * (d[j - s - 1] + d[j - s]) - 5e-6) < 5e-8
    # the Q filter removes what is far above its cutoff (away from the ends, where the odd
    # extension anchors on the last sample) and passes what is far below it
    k = np.arange(n + 1)
    slow, fast = 1e-5 * np.sin(2 * np.pi * 0.5 * dt * k), 1e-5 * np.sin(2 * np.pi * 200.0 * dt * k)
    cfg = ILCConfig(kp=1.0, kd=0.0, shift_s=0.0, q_cutoff_hz=20.0)
    d = ilc_update(np.zeros(n), fast, dt, cfg, band)
    assert np.max(np.abs(d[500:-500])) < 1e-2 * 1e-5
    d = ilc_update(np.zeros(n), slow, dt, cfg, band)
    assert np.max(np.abs(d + slow[:n])) < 1e-3 * 1e-5
    with pytest.raises(ValueError, match="e_grid"):
        ilc_update(np.zeros(n), np.zeros(n), dt, ILCConfig(), band)


@pytest.mark.parametrize(("field", "value", "text"), [
    ("kp", 1e5, r"kp = 100000.0 is outside the allowed range \[-10000.0, 10000.0\]"),
    ("kp", math.nan, r"kp = nan is outside the allowed range"),
    ("kd", -20.0, r"kd = -20.0 is outside the allowed range \[-10.0, 10.0\]"),
    ("q_cutoff_hz", 0.0, r"q_cutoff_hz = 0.0 is outside the allowed range \(0.0, 10000.0\]"),
    ("shift_s", -0.001, r"shift_s = -0.001 is outside the allowed range \[0.0, 1.0\]"),
    ("bound_margin", 0.5, r"bound_margin = 0.5 is outside the allowed range \[0.0, 0.45\]"),
    ("kp", "1", r"kp = '1'"),
])
def test_bad_config_values_are_refused(field, value, text):
    with pytest.raises(ValueError, match=text):
        ILCConfig(**{field: value})


def test_bad_run_arguments_are_refused():
    sc = short("example3")
    with pytest.raises(ValueError, match=r"q_cutoff_hz = 600.0 is outside the allowed range \(0.0, 500.0\)"):
        run_ilc(sc, "C1", iterations=1, config=ILCConfig(q_cutoff_hz=600.0))
    with pytest.raises(ValueError, match="base = 'PID'"):
        run_ilc(sc, "PID", iterations=1)
    with pytest.raises(ValueError, match="seeds has 1 entries"):
        run_ilc(sc, "C1", iterations=1, seeds=[1])
    with pytest.raises(ValueError, match="iterations = -1"):
        run_ilc(sc, "C1", iterations=-1)


def test_script_writes_the_json(tmp_path, capsys):
    from experiments import ilc as script

    result = script.main(["--scenario", "example3", "--base", "C1", "--iterations", "0",
                          "--out", str(tmp_path)])
    path = tmp_path / "ilc_example3_C1.json"
    assert path.is_file() and len(result["metrics"]) == 1
    assert "iteration   0" in capsys.readouterr().out
