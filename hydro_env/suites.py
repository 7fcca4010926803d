"""Frozen evaluation suites: lists of scenarios drawn once from the families and committed as data.

Each suite is a JSON file in ``hydro_env/suite_data/`` holding its specification (which families,
how many conditions from each, the first seed) and the conditions it produced: an id, the seed,
the draw (:meth:`hydro_env.family.ScenarioFamily.draw`), a digest of the reference's compiled
array (a smooth random reference is stored by its seed) and a digest of every field of the condition
(``condition_sha256``: an edited value is caught, not loaded). :func:`load` rebuilds the scenarios
from the draws, so a later change of a family cannot change a suite silently; :func:`regenerate`
draws a suite again from its specification (the test compares the two exactly). A missing, damaged
or edited file raises :class:`SuiteFileError`, one line naming the file and the condition.

Seeds: condition i of a suite is drawn with ``numpy.random.default_rng(first_seed + i)``; the first
seeds (9 000 000 and 9 100 000) are far from the small seeds that training and the benchmark use.
The same seed is the condition's episode seed (its measurement noise) in ``experiments.evaluate``.

``python -m hydro_env.suites`` rewrites the data files from the specifications below.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np

from hydro_env.families import get_family
from hydro_env.family import scenario_from_draw
from hydro_env.scenario import Scenario
from hydro_env.validation import check_choice

DATA_DIR = Path(__file__).resolve().parent / "suite_data"
SPECS: dict[str, dict[str, Any]] = {
    "envelope-v0": {"families": [["example3-random", 32], ["mismatch-random", 32]], "first_seed": 9_000_000},
    "envelope-ood-v0": {"families": [["example3-ood", 16], ["mismatch-ood", 16]], "first_seed": 9_100_000},
}
SUITES = tuple(SPECS)
CONDITION_DIGEST = "condition_sha256"
_CONDITION_FIELDS = ("id", "seed", "draw", "reference_sha1", CONDITION_DIGEST)


class SuiteFileError(ValueError):
    """A suite file that is missing, damaged or edited; the message names the file and the condition."""


def regenerate(name: str, spec: dict[str, Any] | None = None) -> list[dict[str, Any]]:
    """The conditions of suite ``name`` drawn from ``spec`` (default: its specification above)."""
    check_choice("suite", name, SUITES)
    spec = SPECS[name] if spec is None else spec
    conditions = []
    seed = int(spec["first_seed"])
    for family_name, count in spec["families"]:
        family = get_family(family_name)
        for j in range(int(count)):
            draw = family.draw(np.random.default_rng(seed))
            cond = {"id": f"{name}/{family_name}/{j:03d}", "seed": seed, "draw": draw,
                    "reference_sha1": reference_digest(scenario_from_draw(draw))}
            conditions.append({**cond, CONDITION_DIGEST: condition_digest(cond)})
            seed += 1
    return conditions


def condition_digest(condition: dict[str, Any]) -> str:
    """SHA-256 over every field of a condition but the digest itself (JSON with sorted keys: floats
    as their shortest round-trip text, so the stored values give back the same digest)."""
    body = {k: v for k, v in condition.items() if k != CONDITION_DIGEST}
    return hashlib.sha256(json.dumps(body, sort_keys=True, allow_nan=False).encode()).hexdigest()


def reference_digest(sc: Scenario) -> str:
    """A digest of the reference's compiled array: a smooth random reference is stored by its seed,
    and the digest catches a generator that no longer gives the recorded path."""
    return hashlib.sha1(np.ascontiguousarray(sc.reference.to_array()).tobytes()).hexdigest()[:16]


def _path(name: str) -> Path:
    check_choice("suite", name, SUITES)
    return DATA_DIR / f"{name}.json"


def load_data(name: str) -> dict[str, Any]:
    """The suite's file: {"name", "spec", "conditions": [{"id", "seed", "draw", "reference_sha1",
    "condition_sha256"}]}, each condition checked against its digest. Raises SuiteFileError."""
    path = _path(name)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SuiteFileError(f"{path} is missing: the suite {name!r} cannot be loaded (restore it from "
                             "the repository)") from None
    except (OSError, UnicodeDecodeError) as e:
        raise SuiteFileError(f"{path}: cannot be read ({e})") from None
    except json.JSONDecodeError as e:
        raise SuiteFileError(f"{path}: not valid JSON ({e}): the file is empty, truncated or damaged "
                             "(restore it from the repository)") from None
    if not isinstance(data, dict) or not isinstance(data.get("conditions"), list) or not data["conditions"]:
        raise SuiteFileError(f"{path}: a JSON object with a non-empty list 'conditions' is wanted: the "
                             "file is damaged")
    if data.get("name") != name:
        raise SuiteFileError(f"{path}: its name is {data.get('name')!r}, not {name!r}")
    for i, c in enumerate(data["conditions"]):
        cid = c.get("id", f"#{i}") if isinstance(c, dict) else f"#{i}"
        if not isinstance(c, dict) or sorted(c) != sorted(_CONDITION_FIELDS):
            got = sorted(c) if isinstance(c, dict) else type(c).__name__
            raise SuiteFileError(f"{path} condition {cid}: the fields {list(_CONDITION_FIELDS)} are wanted, "
                                 f"got {got}: the file is damaged")
        try:
            digest = condition_digest(c)
        except (TypeError, ValueError) as e:  # a NaN or a value JSON cannot hold
            raise SuiteFileError(f"{path} condition {cid}: {e}") from None
        if digest != c[CONDITION_DIGEST]:
            raise SuiteFileError(f"{path} condition {cid}: its fields do not match its digest "
                                 f"{CONDITION_DIGEST}: the file was edited or is damaged (restore it "
                                 "from the repository)")
    return data


def load(name: str) -> list[Scenario]:
    """The suite's scenarios, each named by its condition id; unknown names list the accepted ones.

    Raises SuiteFileError for a missing, damaged or edited file (:func:`load_data`), RuntimeError
    when a rebuilt reference differs from the recorded one (its digest) in an intact file."""
    out = []
    path = _path(name)
    for c in load_data(name)["conditions"]:
        try:
            sc = dataclasses.replace(scenario_from_draw(c["draw"]), name=c["id"])
        except (KeyError, TypeError, ValueError) as e:
            raise SuiteFileError(f"{path} condition {c['id']}: its draw does not build a scenario "
                                 f"({type(e).__name__}: {e})") from None
        if reference_digest(sc) != c["reference_sha1"]:
            raise RuntimeError(f"suite {name!r} condition {c['id']}: the rebuilt reference differs from the "
                               f"recorded one (digest {reference_digest(sc)} != {c['reference_sha1']}); "
                               "the random generator's stream changed (numpy version?)")
        out.append(sc)
    return out


def write(name: str) -> Path:
    path = _path(name)
    data = {"name": name, "spec": SPECS[name], "conditions": regenerate(name)}
    path.write_text(json.dumps(data, indent=1) + "\n")
    return path


if __name__ == "__main__":
    for suite in SUITES:
        print(write(suite))
