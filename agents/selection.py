"""Choosing a run's checkpoint on held-out draws of its training family (validation, not the suites).

SAC's policy moves from checkpoint to checkpoint, and the last one is not always the best. A run
trained with ``train(..., snapshots=True)`` keeps its model at every checkpoint
(``snapshots/model_<step>.zip``). :func:`select_checkpoint` plays every candidate (the snapshots from
``from_step`` on, and the final model) for one deterministic episode on each of ``draws`` draws of
the run's training family, seeded ``seed0 + i``, away from the suites' seeds (9,000,000 on) and
the training runs' (0-99). It keeps the candidate with the fewest episodes that leave the bounds,
then the lowest geometric mean of Az [m] over the draws (the steady window's mean |e|, as the
suites take it). The geometric mean weighs a 10 % gain on an easy draw as much as one on a hard
draw, as the suites' median ratios do.

The choice is written to ``selection.json`` (the rule, every candidate's figures, the zero
action's for reference) and the chosen model is copied to ``selected_model.zip``; both are
written atomically, the record last, so a selection counts once its record exists. The run folder
is locked while it is chosen (``agents.output_folder.hold_folder``): a training or another selection
of the same run in another process is refused, or refuses this one, with the holder's pid.
"""

from __future__ import annotations

import dataclasses
import math
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.hyperparams import check_int
from agents.output_folder import hold_folder
from agents.training import (
    FINAL_MODEL,
    SELECTED_MODEL,
    SELECTED_POLICY,
    SELECTION_FILE,
    SNAPSHOT_DIR,
    RunConfig,
    snapshot_files,
)
from agents.training import read_selection as read_selection  # re-exported
from agents.training import run_model_file as run_model_file  # re-exported
from hydro_env.atomic import atomic_write, atomic_write_json

# the suites' seeds start at 9,000,000 and training seeds are below 100: validation stays between
SEED0_RANGE = (1_000, 8_000_000)


@dataclass(frozen=True)
class CheckpointSelection:
    """The rule: ``draws`` validation draws seeded from ``seed0``; candidates from ``from_step`` [agent
    steps] on (the final model always is one)."""

    draws: int = 32
    seed0: int = 40_000
    from_step: int = 0

    def __post_init__(self) -> None:
        check_int("draws", self.draws, 1, 10_000)
        check_int("seed0", self.seed0, *SEED0_RANGE)
        if self.seed0 + self.draws > SEED0_RANGE[1]:
            raise ValueError(f"seed0 + draws = {self.seed0 + self.draws} reaches the suites' seeds; "
                             f"allowed at most {SEED0_RANGE[1]}")
        check_int("from_step", self.from_step, 0)

    def to_dict(self) -> dict[str, int]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> CheckpointSelection:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"selection: unknown entries {unknown}; accepted: {sorted(known)}")
        return cls(**d)

    @property
    def seeds(self) -> list[int]:
        return [self.seed0 + i for i in range(self.draws)]


def validation_scenarios(family: str, selection: CheckpointSelection) -> list[Any]:
    """The draws of ``family`` the candidates are judged on, one per seed of ``selection``."""
    from hydro_env.families import draw_scenario

    return [draw_scenario(family, s) for s in selection.seeds]


def candidates(run_dir: str | os.PathLike, selection: CheckpointSelection, timesteps: int
               ) -> list[tuple[int, str]]:
    """(step, model file inside the run folder) of every candidate, by step; the final model last."""
    kept = [(n, f"{SNAPSHOT_DIR}/{f.name}") for n, f in snapshot_files(run_dir)
            if selection.from_step <= n < timesteps]
    return kept + [(timesteps, FINAL_MODEL)]


def geometric_mean(values: list[float]) -> float:
    return float(math.exp(np.mean(np.log(np.maximum(values, 1e-300)))))


def play_draws(run: Any, scenarios: list[Any], seeds: list[int], zero: bool = False) -> dict[str, Any]:
    """One deterministic episode of ``run`` (an agents.evaluation.RunEvaluator) on each scenario,
    seeded by ``seeds``; ``zero``: the zero action instead (the run's prior alone). Returns the
    geometric mean and the median of Az [m], the number of episodes that left the bounds, and
    every Az."""
    from agents.evaluation import evaluate_policy

    az, violated = [], 0
    for sc, seed in zip(scenarios, seeds):
        env = run.env(sc)
        try:
            (m,) = evaluate_policy(env, None if zero else run.act, [seed])
        finally:
            env.close()
        az.append(float(m["Az"]))
        violated += int(m["violated"])
    return {"geo_mean_Az": geometric_mean(az), "median_Az": float(np.median(az)), "violations": violated,
            "Az": az}


def select_checkpoint(run_dir: str | os.PathLike, selection: CheckpointSelection) -> dict[str, Any]:
    """Choose the run's model by ``selection``'s rule (module doc); write ``selected_model.zip``
    and ``selection.json``; return the record. A run that already holds a record of this rule
    (and its model) returns it without playing again."""
    run_dir = Path(run_dir)
    with hold_folder(run_dir, "selection"):  # FolderLockedError while another process writes the run
        return _select_held(run_dir, selection)


def _select_held(run_dir: Path, selection: CheckpointSelection) -> dict[str, Any]:
    from agents.evaluation import RunEvaluator

    config = RunConfig.read(run_dir / "config.json")
    done = read_selection(run_dir)
    # train() deletes the record when the run trains further; a record without its budget is older
    if (done is not None and done.get("rule") == selection.to_dict()
            and done.get("timesteps", config.timesteps) == config.timesteps
            and ((run_dir / SELECTED_MODEL).is_file() or (run_dir / SELECTED_POLICY).is_file())):
        return done
    if config.family is None:
        raise ValueError(f"run {str(run_dir)!r} was not trained on a family: there are no held-out draws "
                         "of its training distribution to choose on")
    if not (run_dir / FINAL_MODEL).is_file():
        raise FileNotFoundError(f"{run_dir / FINAL_MODEL} does not exist: the run has not finished")
    scenarios = validation_scenarios(config.family, selection)
    cands = candidates(run_dir, selection, config.timesteps)
    figures: dict[str, dict[str, Any]] = {}
    reference = None
    for step, file in cands:
        run = RunEvaluator(run_dir, file)
        if reference is None:  # the prior alone (a = 0): C1-AW, or the loop on a run with it
            reference = play_draws(run, scenarios, selection.seeds, zero=True)
        figures[str(step)] = {"file": file, **play_draws(run, scenarios, selection.seeds)}
    best = min(figures, key=lambda k: (figures[k]["violations"], figures[k]["geo_mean_Az"]))
    record = {"rule": selection.to_dict(), "family": config.family, "timesteps": config.timesteps,
              "seeds": selection.seeds,
              "criterion": "fewest violations, then the lowest geometric mean of Az over the draws",
              "chosen_step": int(best), "chosen_file": figures[best]["file"], "candidates": figures,
              "zero_action": reference}
    src = run_dir / figures[best]["file"]
    atomic_write(run_dir / SELECTED_MODEL, lambda tmp: shutil.copyfile(src, tmp))
    atomic_write_json(run_dir / SELECTION_FILE, record)  # last: the selection counts from here
    return record
