"""The widening curriculum: narrowed families stay inside the family and shrink about the base
scenario's values, the schedule, the env's set_family seam, and a curriculum run's record."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

from hydro_env.curriculum import WideningCurriculum
from hydro_env.families import get_family
from hydro_env.family import LogUniform, Uniform


def test_ranges_shrink_about_their_center_and_stay_inside():
    u = Uniform(-0.1, 0.3)
    point = u.narrowed(0.0)
    assert u.narrowed(1.0) == u and point.low == point.high == pytest.approx(0.1)
    half = u.narrowed(0.5, center=0.0)
    assert (half.low, half.high) == pytest.approx((-0.05, 0.15))
    clipped = u.narrowed(0.5, center=9.0)  # the center clipped to the range: its top end
    assert (clipped.low, clipped.high) == pytest.approx((0.1, 0.3))
    g = LogUniform(1.0, 100.0).narrowed(0.5)  # about the geometric midpoint 10
    assert g.low == pytest.approx(10 ** 0.5) and g.high == pytest.approx(10 ** 1.5)
    for bad in (1.5, -0.1, True, "1"):
        with pytest.raises(ValueError, match=r"is outside the allowed range \[0, 1\]"):
            u.narrowed(bad)
    with pytest.raises(ValueError, match=r"width = 1.5"):
        get_family("mismatch-random").narrowed(1.5)


def test_override_value_reads_back_every_override_field():
    from hydro_env.scenario import Scenario
    from hydro_env.scenarios import make_scenario

    sc = make_scenario("mismatch")
    for name in Scenario.accepted_overrides():
        assert sc.with_overrides(**{name: sc.override_value(name)}) == sc, name
    assert make_scenario("mismatch", mismatch_mass=1.17).override_value("mismatch_mass") == 1.17
    with pytest.raises(TypeError, match="accepted"):
        sc.override_value("mass_kg")


def test_a_narrowed_family_is_centered_on_the_base_scenario_and_draws_inside_the_family():
    full = get_family("mismatch-random")
    narrow = full.narrowed(0.2)
    base = full.base_scenario
    ranges = dict(full.overrides)
    for name, dist in narrow.overrides:
        lo, hi = ranges[name].extremes()
        nlo, nhi = dist.extremes()
        assert lo <= nlo <= nhi <= hi, name
        if isinstance(dist, Uniform) and lo <= base.override_value(name) <= hi:
            assert nlo <= base.override_value(name) <= nhi, name
            assert nhi - nlo == pytest.approx(0.2 * (hi - lo)), name
    rng = np.random.default_rng(3)
    y0 = [narrow.draw(rng)["overrides"]["y0"] for _ in range(200)]
    assert max(abs(v) for v in y0) <= 0.2 * 0.1 + 1e-12  # y0 in U(-0.1, 0.1) about base y0 = 0
    assert max(abs(v) for v in y0) > 0.015


def test_schedule_widens_in_stages_and_is_validated():
    c = WideningCurriculum(start_width=0.2, ramp_steps=1000, stages=4)
    assert [c.width_at(t) for t in (0, 249, 250, 999, 1000, 10**6)] == pytest.approx(
        [0.2, 0.2, 0.4, 0.8, 1.0, 1.0])
    assert c.family_at(get_family("envelope-random"), 2000) is get_family("envelope-random")
    assert WideningCurriculum.from_dict(c.to_dict()) == c
    with pytest.raises(ValueError, match="ramp_steps = 0"):
        WideningCurriculum(ramp_steps=0)
    with pytest.raises(TypeError, match="accepted"):
        WideningCurriculum.from_dict({"start": 0.1})


def test_env_draws_from_the_family_it_is_given_and_refuses_another_base():
    env = gym.make("HydroServo-v0", family="example3-random").unwrapped
    env.set_family(get_family("example3-random").narrowed(0.0))
    for seed in range(3):
        _, info = env.reset(seed=seed)
        assert info["scenario"]["overrides"]["y0"] == 0.0  # width 0: every range at its center
    with pytest.raises(ValueError, match="base scenario 'mismatch'"):
        env.set_family(get_family("mismatch-random"))
    with pytest.raises(ValueError, match="built on one scenario"):
        gym.make("HydroServo-v0").unwrapped.set_family(get_family("example3-random"))


@pytest.mark.costly(3)
def test_a_curriculum_run_widens_its_training_draws_and_records_the_curriculum(tmp_path):
    from agents.sac import agent_config
    from agents.training import RunConfig, train

    cfg = agent_config("sac-residual-ref", overrides={"learning_starts": 50, "batch_size": 16,
                                                      "buffer_size": 1000, "observation": "deployable"})
    cur = WideningCurriculum(start_width=0.0, ramp_steps=300, stages=1)
    model = train("sac-residual-ref", None, 400, 0, tmp_path / "run", checkpoint_every=0,
                  progress_bar=False, config=cfg, family="envelope-random", curriculum=cur,
                  scenario_overrides={"duration": 1.0, "steady_window": (0.5, 1.0)})
    rec = json.loads((tmp_path / "run" / "config.json").read_text())
    assert rec["curriculum"] == {"start_width": 0.0, "ramp_steps": 300, "stages": 1}
    assert RunConfig.read(tmp_path / "run" / "config.json").curriculum == rec["curriculum"]
    assert model.get_env().envs[0].unwrapped.family is get_family("envelope-random")  # widened at 300
    model.get_env().close()  # train() hands back the model with its Monitor log open
    with pytest.raises(ValueError, match="needs family"):
        train("sac", "example3", 10, 0, tmp_path / "x", curriculum=cur)


def test_the_callback_sets_the_width_of_the_step_before_the_next_reset():
    from agents.sac import agent_config
    from agents.training import CurriculumCallback, make_training_env

    cfg = agent_config("sac-residual-ref", overrides={"observation": "deployable"})
    env = make_training_env("sac-residual-ref", None, cfg, family="envelope-random")
    cb = CurriculumCallback(env, "envelope-random", WideningCurriculum(0.0, 300, 1))
    cb.apply(0)
    for seed in range(4):
        env.reset(seed=seed)
        assert env.base_env.scenario.override_value("y0") == 0.0  # width 0: the base's start
    cb.apply(299)
    assert cb.width == 0.0
    cb.apply(300)
    assert cb.width == 1.0 and env.base_env.family is get_family("envelope-random")
    y0 = []
    for seed in range(4):
        env.reset(seed=seed)
        y0.append(env.base_env.scenario.override_value("y0"))
    assert min(abs(v) for v in y0) > 0.0


def test_generalisation_groups_carry_their_curriculum_to_the_training_job(tmp_path):
    from pathlib import Path

    from experiments.generalization import DEFAULT_CONFIG, GeneralizationConfig, LearnedGroup, make_jobs

    cfg = GeneralizationConfig.read(Path(DEFAULT_CONFIG).with_name("generalization-curriculum.json"))
    (group,) = cfg.learned
    assert group.curriculum == {"start_width": 0.2, "ramp_steps": 60000, "stages": 6}
    jobs = [j for j in make_jobs(cfg, tmp_path) if j["kind"] == "learned"]
    assert len(jobs) == 5 and all(j["curriculum"] == group.curriculum for j in jobs)
    assert cfg.spec()["learned"][0]["curriculum"] == group.curriculum
    # a group without one keeps the spec of the committed benchmarks (no "curriculum" entry)
    plain = GeneralizationConfig.read(Path(DEFAULT_CONFIG).with_name("generalization-30k.json"))
    assert all("curriculum" not in g for g in plain.spec()["learned"])
    with pytest.raises(ValueError, match=r"start_width = 2 is outside the allowed range \[0, 1\]"):
        LearnedGroup("x", "sac-residual-ref", 1, curriculum={"start_width": 2, "ramp_steps": 10})
