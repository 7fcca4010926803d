"""Frozen suites: they load, vary, and regenerate exactly from their recorded specification."""

from __future__ import annotations

import numpy as np
import pytest

from hydro_env import suites


def _assert_close(new, old, where=""):
    """Equal structure and values, floats to 1e-12: numpy's vectorised exp and log round the last
    bit differently on another CPU (a multi-sine's frequencies, drawn on an Intel Xeon, regenerate
    one ulp apart on an AMD EPYC)."""
    if isinstance(old, dict):
        assert isinstance(new, dict) and sorted(new) == sorted(old), where
        for k in old:
            _assert_close(new[k], old[k], f"{where}/{k}")
    elif isinstance(old, list):
        assert isinstance(new, list) and len(new) == len(old), where
        for i, (a, b) in enumerate(zip(new, old)):
            _assert_close(a, b, f"{where}[{i}]")
    elif isinstance(old, float):
        assert new == pytest.approx(old, rel=1e-12, abs=1e-300), where
    else:
        assert new == old, where


@pytest.mark.parametrize("name", suites.SUITES)
def test_suite_regenerates_from_its_recorded_spec(name):
    """Bit for bit on the CPU that drew it; elsewhere every drawn value to 1e-12, and the reference
    path of a draw that moved by an ulp to 1e-12 of the recorded draw's path (its digest, of the
    path's bytes, cannot match then)."""
    from hydro_env.family import scenario_from_draw

    data = suites.load_data(name)
    assert data["name"] == name
    assert data["spec"] == suites.SPECS[name]
    regenerated = suites.regenerate(name, data["spec"])
    assert len(regenerated) == len(data["conditions"])
    for new, old in zip(regenerated, data["conditions"], strict=True):
        assert (new["id"], new["seed"]) == (old["id"], old["seed"])
        _assert_close(new["draw"], old["draw"], old["id"])
        if new["draw"] == old["draw"]:
            assert new["reference_sha1"] == old["reference_sha1"], old["id"]
        else:
            np.testing.assert_allclose(scenario_from_draw(new["draw"]).reference.to_array(),
                                       scenario_from_draw(old["draw"]).reference.to_array(),
                                       rtol=1e-12, atol=1e-15, err_msg=old["id"])


@pytest.mark.parametrize("name, minimum", [("envelope-v0", 64), ("envelope-ood-v0", 32)])
def test_suites_load_and_vary(name, minimum):
    scs = suites.load(name)
    conds = suites.load_data(name)["conditions"]
    assert len(scs) >= minimum
    assert [sc.name for sc in scs] == [c["id"] for c in conds]
    assert len({c["id"] for c in conds}) == len(conds)
    assert len({sc.y0 for sc in scs}) >= 8
    assert len({repr(sc.reference) for sc in scs}) >= 8
    assert len({type(sc.reference) for sc in scs}) == 4
    assert len({sc.true_plant for sc in scs}) >= 8
    # seeds that no training or benchmark uses (those are small integers)
    assert min(c["seed"] for c in conds) >= 9_000_000


def test_ood_suite_is_wider():
    ind, ood = suites.load("envelope-v0"), suites.load("envelope-ood-v0")
    assert max(abs(s.y0) for s in ood) > max(abs(s.y0) for s in ind)
    assert min(s.true_plant.valve_bandwidth_hz or 1e9 for s in ood) < min(
        s.true_plant.valve_bandwidth_hz or 1e9 for s in ind)


def test_unknown_suite_lists_the_accepted():
    with pytest.raises(ValueError, match=r"suite = 'envelope-v9' is not one of the accepted values: "
                                         r"\['envelope-v0', 'envelope-ood-v0'\]"):
        suites.load("envelope-v9")


def test_a_changed_reference_is_caught_on_loading(monkeypatch):
    data = suites.load_data("envelope-v0")
    bad = dict(data, conditions=[dict(c) for c in data["conditions"][:3]])
    bad["conditions"][2]["reference_sha1"] = "0" * 16
    monkeypatch.setattr(suites, "load_data", lambda name: bad)
    with pytest.raises(RuntimeError, match=r"envelope-v0/example3-random/002: the rebuilt reference differs"):
        suites.load("envelope-v0")
