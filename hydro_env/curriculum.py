"""A widening curriculum over a scenario family: domain randomisation that starts near the family's
nominal scenario and widens to the whole family.

At agent step ``t`` the family is narrowed (:meth:`hydro_env.family.ScenarioFamily.narrowed`) to

    width(t) = start_width + (1 - start_width) * min(1, floor(stages * t / ramp_steps) / stages)

of each range's extent about the base scenario's value: ``stages`` equal steps from ``start_width``
at t = 0 to the full family at t = ramp_steps, and the full family after it. The width is a function
of the step alone, so a run resumed from a checkpoint continues the same schedule. The environment
reads the new family at its next reset (``HydroServoEnv.set_family``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from functools import lru_cache
from typing import Any

from hydro_env.family import FamilyMixture, ScenarioFamily, check_width
from hydro_env.validation import check_keywords


@dataclass(frozen=True)
class WideningCurriculum:
    """``start_width`` in [0, 1] (the share of every range at step 0), ``ramp_steps`` agent steps
    to the whole family (>= 1), in ``stages`` equal widenings (1-1000)."""

    start_width: float = 0.2
    ramp_steps: int = 50_000
    stages: int = 8

    def __post_init__(self) -> None:
        object.__setattr__(self, "start_width", check_width(self.start_width, "start_width"))
        for name, low, high in (("ramp_steps", 1, 10**9), ("stages", 1, 1000)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not low <= v <= high:
                raise ValueError(f"{name} = {v!r} is outside the allowed range [{low}, {high}] "
                                 "(an integer)")

    def width_at(self, step: int) -> float:
        """The family's width at agent step ``step`` (>= 0)."""
        done = min(1.0, math.floor(self.stages * max(step, 0) / self.ramp_steps) / self.stages)
        return self.start_width + (1.0 - self.start_width) * done

    def family_at(self, family: ScenarioFamily | FamilyMixture, step: int
                  ) -> ScenarioFamily | FamilyMixture:
        return _narrowed(family, self.width_at(step))

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> WideningCurriculum:
        if not isinstance(d, dict):
            raise TypeError(f"a curriculum is a mapping of start_width, ramp_steps, stages; got {d!r}")
        check_keywords("curriculum", d, ["start_width", "ramp_steps", "stages"])
        return cls(**d)


@lru_cache(maxsize=64)
def _narrowed(family: ScenarioFamily | FamilyMixture, width: float) -> ScenarioFamily | FamilyMixture:
    # building a family checks every range end on its base scenario: once per stage, not per reset
    return family.narrowed(width)
