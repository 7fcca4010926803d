"""agents.config_layers: RFC 7386 merge patches, ``extends`` chains and the committed configurations."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest

from agents.config_layers import load_layered, merge_patch

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "experiments" / "configs"
VARIANTS = sorted(p.name for p in CONFIGS.glob("generalization-*.json"))

# RFC 7386, appendix A: (target, patch, result)
RFC_7386_EXAMPLES: list[tuple[Any, Any, Any]] = [
    ({"a": "b"}, {"a": "c"}, {"a": "c"}),
    ({"a": "b"}, {"b": "c"}, {"a": "b", "b": "c"}),
    ({"a": "b"}, {"a": None}, {}),
    ({"a": "b", "b": "c"}, {"a": None}, {"b": "c"}),
    ({"a": ["b"]}, {"a": "c"}, {"a": "c"}),
    ({"a": "c"}, {"a": ["b"]}, {"a": ["b"]}),
    ({"a": {"b": "c"}}, {"a": {"b": "d", "c": None}}, {"a": {"b": "d"}}),
    ({"a": [{"b": "c"}]}, {"a": [1]}, {"a": [1]}),
    (["a", "b"], ["c", "d"], ["c", "d"]),
    ({"a": "b"}, ["c"], ["c"]),
    ({"a": "foo"}, None, None),
    ({"a": "foo"}, "bar", "bar"),
    ({"e": None}, {"a": 1}, {"e": None, "a": 1}),
    ([1, 2], {"a": "b", "c": None}, {"a": "b"}),
    ({}, {"a": {"bb": {"ccc": None}}}, {"a": {"bb": {}}}),
]


@pytest.mark.parametrize(("target", "patch", "result"), RFC_7386_EXAMPLES)
def test_merge_patch_follows_the_rfc_examples(target: Any, patch: Any, result: Any) -> None:
    before = json.dumps([target, patch])
    assert merge_patch(target, patch) == result
    assert json.dumps([target, patch]) == before  # neither argument is modified


def test_merge_patch_results_share_nothing_with_their_inputs() -> None:
    target, patch = {"a": {"b": [1, 2]}}, {"c": {"d": [3]}}
    merged = merge_patch(target, patch)
    merged["a"]["b"].append(9)
    merged["c"]["d"].append(9)
    assert target == {"a": {"b": [1, 2]}} and patch == {"c": {"d": [3]}}


def test_type_changes_are_refused_where_asked_naming_the_field() -> None:
    target = {"h": {"net_arch": [64, 64], "gamma": 0.98}, "limit": None, "flag": True}
    with pytest.raises(ValueError, match=r"changes h\.net_arch from array to number"):
        merge_patch(target, {"h": {"net_arch": 256}}, keep_types=True)
    with pytest.raises(ValueError, match=r"changes h from object to string"):
        merge_patch(target, {"h": "none"}, keep_types=True)
    with pytest.raises(ValueError, match=r"changes flag from boolean to number"):
        merge_patch(target, {"flag": 1}, keep_types=True)
    # not type changes: int for float (one JSON number type), deleting, a new key, setting a null field
    assert merge_patch(target, {"h": {"gamma": 1, "net_arch": None, "lr": 1e-4}, "limit": 20},
                       keep_types=True) == {"h": {"gamma": 1, "lr": 1e-4}, "limit": 20, "flag": True}
    assert merge_patch(target, {"h": {"net_arch": 256}}) == {**target, "h": {"net_arch": 256, "gamma": 0.98}}


def _write(folder: Path, name: str, data: Any) -> Path:
    p = folder / name
    p.write_text(data if isinstance(data, str) else json.dumps(data))
    return p


def test_an_extends_chain_resolves_root_first(tmp_path: Path) -> None:
    _write(tmp_path, "base.json", {"a": 1, "h": {"x": [1, 2], "y": "s"}, "gone": 3})
    (tmp_path / "sub").mkdir()
    _write(tmp_path / "sub", "mid.json", {"extends": "../base.json", "h": {"x": [3]}, "gone": None})
    leaf = _write(tmp_path / "sub", "leaf.json", {"extends": "mid.json", "a": 2, "h": {"z": None, "w": 0}})
    assert load_layered(leaf) == {"a": 2, "h": {"x": [3], "y": "s", "w": 0}}
    assert load_layered(tmp_path / "base.json") == {"a": 1, "h": {"x": [1, 2], "y": "s"}, "gone": 3}


def test_cycles_are_refused(tmp_path: Path) -> None:
    _write(tmp_path, "a.json", {"extends": "b.json", "x": 1})
    _write(tmp_path, "b.json", {"extends": "a.json", "y": 2})
    _write(tmp_path, "self.json", {"extends": "./self.json"})
    with pytest.raises(ValueError, match=re.escape("a cycle (a.json -> b.json -> a.json)")):
        load_layered(tmp_path / "a.json")
    with pytest.raises(ValueError, match=re.escape("a cycle (self.json -> self.json)")):
        load_layered(tmp_path / "self.json")


def test_each_error_is_one_line_naming_the_file(tmp_path: Path) -> None:
    _write(tmp_path, "base.json", {"h": {"net_arch": [64]}})
    cases = [
        (_write(tmp_path, "orphan.json", {"extends": "nowhere.json"}), FileNotFoundError,
         r"'.*nowhere\.json' does not exist \(extended by '.*orphan\.json'\)"),
        (tmp_path / "absent.json", FileNotFoundError, r"'.*absent\.json' does not exist$"),
        (_write(tmp_path, "bad.json", '{"extends": "base.json",'), ValueError,
         r"'.*bad\.json' is not valid JSON"),
        (_write(tmp_path, "list.json", "[1]"), ValueError, r"'.*list\.json' must hold a JSON object"),
        (_write(tmp_path, "num.json", {"extends": 3}), ValueError,
         r"'.*num\.json': extends = 3; allowed a file"),
        (_write(tmp_path, "typo.json", {"extends": "base.json", "h": {"net_arch": "64"}}), ValueError,
         r"'.*typo\.json': the patch changes h\.net_arch from array to string \(over '.*base\.json'\)"),
    ]
    _write(tmp_path, "broken-parent.json", '{"a": ')
    cases.append((_write(tmp_path, "child.json", {"extends": "broken-parent.json"}), ValueError,
                  r"'.*broken-parent\.json' is not valid JSON.*\(extended by '.*child\.json'\)"))
    for path, kind, pattern in cases:
        with pytest.raises(kind, match=pattern) as e:
            load_layered(path)
        assert "\n" not in str(e.value), path


def test_the_committed_configurations_are_a_base_and_overlays() -> None:
    """30 files: the base holds the whole benchmark, each variant only its patch over the base or over
    another variant, and at most a one-line note (the research notes live in
    docs/generalization-variants.md)."""
    assert len(VARIANTS) == 30
    base = json.loads((CONFIGS / "generalization.json").read_text())
    assert "extends" not in base and "description" not in base
    docs = (ROOT / "docs" / "generalization-variants.md").read_text()
    for name in VARIANTS:
        raw = json.loads((CONFIGS / name).read_text())
        assert raw["extends"] == "generalization.json" or raw["extends"] in VARIANTS, name
        parent = load_layered(CONFIGS / raw["extends"])
        assert "description" not in raw and "\n" not in raw.get("note", ""), name
        assert set(raw) - {"extends", "note"}, f"{name} changes nothing"
        for key, value in raw.items():  # only what it changes: no entry repeats its parent's value
            assert key in ("extends", "note") or parent.get(key) != value, (name, key)
        assert f"experiments/configs/{name}" in docs, f"{name} has no section in the docs"
    assert not list((ROOT / "experiments").glob("generalization*.json")), "old full copies are back"


@pytest.mark.parametrize("name", ["generalization.json", *VARIANTS])
def test_every_committed_configuration_resolves_to_a_valid_benchmark(name: str) -> None:
    from experiments.generalization import GeneralizationConfig

    resolved = load_layered(CONFIGS / name)
    assert "extends" not in resolved
    cfg = GeneralizationConfig.read(CONFIGS / name)
    assert cfg.family == resolved["family"] and [g.name for g in cfg.learned] == [
        g["name"] for g in resolved["learned"]]
