"""Every field of every settings dataclass, of every type: a wrong value is refused with an error that
names the field, the value and what is accepted (issue 15, item 5)."""

from __future__ import annotations

import dataclasses
import math
import re

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import hydro_env  # noqa: F401  (registers HydroServo-v0)
from agents.c1 import C1Params
from agents.c2 import C2Params
from agents.controller import CONTROLLERS, REGISTRY, make_controller
from agents.pid import PIDParams
from hydro_env.bounds import OutputBounds, SineBound
from hydro_env.disturbance import Disturbance
from hydro_env.noise import SensorNoise
from hydro_env.params import Mismatch, PlantParams
from hydro_env.reference import SineReference
from hydro_env.scenarios import example3, make_scenario
from hydro_env.validation import check_fields, check_range

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
BAD = (TypeError, ValueError)


@pytest.mark.parametrize("field,value,accepted", [
    ("plant", None, "PlantParams"), ("noise", 5, "SensorNoise"), ("reference", None, "SineReference"),
    ("bounds", "x", "OutputBounds"), ("disturbance", "d", "Disturbance"), ("mismatch", 1.0, "Mismatch"),
    ("steady_window", None, "pair"), ("steady_window", (1.0, 2.0, 3.0), "pair"),
    ("steady_window", ("a", 3.0), "real number"), ("steady_window", 2.0, "pair"),
    ("y0", "0.1", "real number"), ("y0", True, "real number"), ("p1_0", True, "real number"),
    ("p1_0", "3e6", "real number"), ("duration", None, "real number"), ("u_max", True, "real number"),
    ("description", 3, "str"), ("termination_penalty", [1.0], "real number"),
])
def test_scenario_field_of_the_wrong_type(field, value, accepted):
    with pytest.raises(BAD, match=rf"^{field}\b.*{re.escape(repr(value))}.*{accepted}"):
        make_scenario("example3", **{field: value})


def test_scenario_name_must_be_a_string():
    with pytest.raises(TypeError, match=r"^name = 5 .*str"):
        dataclasses.replace(example3(), name=5)


@pytest.mark.parametrize("field,value", [
    ("mass", "5"), ("mass", True), ("area", False), ("stroke", None), ("sigma_y", True),
    ("quant_y", "1e-6"), ("force_amp", True), ("mismatch_mass", True), ("mismatch_mass", "1.0"),
    ("supply_pressure", np.bool_(True)), ("damping", 1 + 2j),
])
def test_booleans_and_strings_are_not_numbers(field, value):
    with pytest.raises(BAD, match=rf"^{field} .*{re.escape(repr(value))}.*real number"):
        make_scenario("example3", **{field: value})


def test_a_wrong_type_is_a_type_error_that_ordinary_value_checks_also_catch():
    with pytest.raises(TypeError):
        PlantParams(mass="5")
    with pytest.raises(ValueError):  # callers that catch ValueError for bad input keep working
        PlantParams(mass="5")


def test_numpy_and_python_numbers_are_accepted_and_stored_as_float():
    p = PlantParams(mass=np.float32(40.0), damping=np.int64(80), stroke=1)
    assert (p.mass, p.damping, p.stroke) == (40.0, 80.0, 1.0)
    assert all(type(getattr(p, f.name)) is float for f in dataclasses.fields(p))
    sc = make_scenario("example3", steady_window=[2, 10.0], y0=np.float64(0.01))
    assert sc.steady_window == (2.0, 10.0) and type(sc.steady_window[0]) is float
    assert type(sc.y0) is float


@pytest.mark.parametrize("cls,field,value", [
    (C2Params, "scale_by_g3", "yes"), (C2Params, "scale_by_g3", 1.0), (C1Params, "prescribed_time", "no"),
    (C1Params, "robust", 0), (C1Params, "name", 3), (PIDParams, "name", None), (PIDParams, "kp", "6"),
    (PIDParams, "ki", True), (C2Params, "k11", None), (C1Params, "k1", True),
])
def test_controller_settings_of_the_wrong_type(cls, field, value):
    with pytest.raises(BAD, match=rf"^{field} .*{re.escape(repr(value))}"):
        cls(**{field: value})


def test_component_objects_are_checked_inside_a_scenario():
    bad = OutputBounds(SineBound(0.3), SineBound(0.4))
    object.__setattr__(bad, "lower", "x")  # a wrong object that slipped past its own constructor
    with pytest.raises(TypeError, match=r"^bounds\.lower = 'x' .*SineBound"):
        make_scenario("example3", bounds=bad)
    with pytest.raises(TypeError, match=r"^upper = None .*SineBound"):
        OutputBounds(SineBound(0.3), None)


@pytest.mark.parametrize("name", CONTROLLERS)
def test_unknown_controller_gain_lists_the_accepted_ones(name):
    with pytest.raises(TypeError, match=r"unknown .*\['foo'\].*accepted: \[") as info:
        make_controller(name, "example3", foo=1)
    if name != "zero":
        cls = REGISTRY[name].settings
        assert all(f.name in str(info.value) for f in dataclasses.fields(cls) if f.name != "name")


@pytest.mark.parametrize("field,value,allowed", [
    ("sigma_y", 1e308, r"\[0\.0, 1\.0\]"), ("sigma_v", 1e300, r"\[0\.0, 100\.0\]"),
    ("sigma_p1", 1e200, r"\[0\.0, 100000000\.0\]"), ("quant_y", 5e-324, r"0 \(off\) or \[1e-12"),
    ("quant_p2", 1e308, r"0 \(off\) or \[1e-12, 100000000\.0\]"),
    ("error_scale", 5e-324, r"\[1e-12, 10\.0\]"), ("error_scale", 1e6, r"\[1e-12, 10\.0\]"),
])
def test_ranges_that_overflow_the_measurement_or_the_reward_are_refused(field, value, allowed):
    msg = rf"^{field} = {re.escape(repr(value))} is outside the allowed range {allowed}"
    with pytest.raises(ValueError, match=msg):
        make_scenario("example3", **{field: value})


noise_fields = st.sampled_from([f.name for f in dataclasses.fields(SensorNoise)])


@SETTINGS
@given(field=noise_fields, frac=st.sampled_from([0.0, 1e-9, 0.5, 1.0]),
       error_scale=st.sampled_from([1e-12, 10.0]), seed=st.integers(0, 3))
def test_accepted_noise_and_error_scale_keep_measurement_and_reward_finite(field, frac, error_scale, seed):
    """At the edges of the allowed ranges, the measurement and the reward stay finite."""
    top = {"y": 1.0, "v": 100.0, "p1": 1e8, "p2": 1e8}[field.split("_", 1)[1]]
    value = top * frac
    if field.startswith("quant") and 0.0 < value < 1e-12:
        value = 1e-12
    env = gym.make("HydroServo-v0", scenario="example3", duration=0.01, error_scale=error_scale,
                   **{field: value})
    env.reset(seed=seed)
    for _ in range(5):
        _, r, term, trunc, _ = env.step(np.array([1.0]))
        assert np.all(np.isfinite(env.unwrapped.measurement)) and math.isfinite(r)
        if term or trunc:
            break


def _not_a_number():
    return st.one_of(st.booleans(), st.text(max_size=3), st.none(), st.just(1 + 1j),
                     st.lists(st.floats(), max_size=2), st.just(np.bool_(False)), st.just(object()))


NUMERIC = [(cls, f.name) for cls in (PlantParams, Mismatch, SensorNoise, Disturbance, SineReference,
                                     PIDParams, C2Params, C1Params)
           for f in dataclasses.fields(cls) if f.type in ("float", float)]


@SETTINGS
@given(case=st.sampled_from(NUMERIC), value=_not_a_number())
def test_no_numeric_field_accepts_a_non_number(case, value):
    cls, field = case
    with pytest.raises(BAD) as info:
        cls(**{field: value})
    name = f"mismatch_{field}" if cls is Mismatch else field  # the name its override goes by
    assert str(info.value).startswith(name), str(info.value)


@SETTINGS
@given(value=_not_a_number())
def test_sine_bound_accepts_only_numbers(value):
    with pytest.raises(BAD, match=r"^offset "):
        SineBound(value)


def test_check_range_itself_refuses_bool_and_str():
    with pytest.raises(TypeError, match=r"^x = True .*accepted: a real number"):
        check_range("x", True)
    with pytest.raises(TypeError, match=r"^x = '1' .*accepted: a real number"):
        check_range("x", "1")
    assert check_range("x", np.float32(0.5), 0.0, 1.0) == 0.5


def test_check_fields_names_the_annotation_it_wants():
    @dataclasses.dataclass(frozen=True)
    class Demo:
        a: float = 1.0
        b: int = 2
        c: tuple[float, float] = (0.0, 1.0)
        d: float | None = None
        e: str = "x"

    for kw, msg in [({"a": "1"}, r"^a = '1' .*real number"), ({"b": 2.5}, r"^b = 2\.5 .*integer"),
                    ({"b": True}, r"^b = True .*integer"), ({"c": (1.0,)}, r"^c = \(1\.0,\) .*pair"),
                    ({"d": "z"}, r"^d = 'z' .*real number or None"), ({"e": b"x"}, r"^e = b'x' .*str")]:
        with pytest.raises(TypeError, match=msg):
            check_fields(Demo(**kw))
    check_fields(Demo(b=np.int64(3), d=2.0))


def _settings_classes() -> list[type]:
    """Every dataclass of hydro_env and agents that can be built from its defaults (the settings
    classes): a settings class added later is covered without a line here."""
    import importlib
    import inspect
    import pkgutil

    import agents
    found = []
    for pkg in (hydro_env, agents):
        for m in pkgutil.iter_modules(pkg.__path__):
            mod = importlib.import_module(f"{pkg.__name__}.{m.name}")
            for cls in vars(mod).values():
                if inspect.isclass(cls) and dataclasses.is_dataclass(cls) and cls.__module__ == mod.__name__:
                    try:
                        cls()
                    except (TypeError, ValueError):  # required fields, or defaults that are no valid
                        # instance (agents.evaluation.ResidualAgent needs a policy): not settings
                        continue
                    found.append(cls)
    return sorted(found, key=lambda c: c.__qualname__)


SETTINGS_CLASSES = _settings_classes()
# and the settings classes without defaults, from an example value
EXAMPLES = [SineBound(0.3, 0.1), OutputBounds(SineBound(0.3), SineBound(0.4)), example3()]


def test_the_discovery_finds_the_settings_classes():
    names = {c.__name__ for c in SETTINGS_CLASSES}
    assert {"PlantParams", "SensorNoise", "Disturbance", "PIDParams", "C1Params", "C2Params"} <= names


@pytest.mark.parametrize("make", [*SETTINGS_CLASSES, *EXAMPLES],
                         ids=lambda c: getattr(c, "__name__", type(c).__name__))
def test_every_field_of_every_settings_class_refuses_a_foreign_object(make):
    base = make() if isinstance(make, type) else make
    prefix = "mismatch_" if isinstance(base, Mismatch) else ""
    for f in dataclasses.fields(base):
        if not f.init:
            continue
        with pytest.raises(BAD) as info:
            dataclasses.replace(base, **{f.name: object()})
        assert str(info.value).startswith(prefix + f.name), (type(base).__name__, f.name, str(info.value))


@pytest.mark.parametrize("cls", SETTINGS_CLASSES, ids=lambda c: c.__name__)
def test_no_number_field_of_a_settings_class_takes_a_bool_or_a_str(cls):
    import typing
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        for value in ((True, "1") if hints[f.name] in (float, int) else ()):
            with pytest.raises(BAD):
                cls(**{f.name: value})
