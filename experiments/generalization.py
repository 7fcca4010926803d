"""The generalisation benchmark: residual agents trained on scenario families, measured on the frozen
envelope suites, against their base controller, the PID and an ILC anchor.

    python -m experiments.generalization --out results/generalization [--config FILE]
        [--overwrite | --resume] [--summarize] [--backend process|ray] [--address auto|HOST:PORT]
        [--workers W] [--max-retries R]

The configuration file (default ``experiments/configs/generalization.json``; a variant there names
it with ``"extends"`` and holds only what it changes, as a JSON merge patch: agents.config_layers;
the variants are described in docs/generalization-variants.md) holds the whole budget: the
training family (``envelope-random``: a new draw of example3-random or mismatch-random at every
episode), the base controller the residuals act on, agent steps per run, the learned groups (agent,
training seeds 0..K-1, optionally another base), hyperparameter overrides per agent, the scripted
controllers, the suites and the fixed trajectories. Every learned agent observes the "deployable"
layout (no absolute time, no reference phase: hydro_env.observation).

Jobs (dispatched through ``agents.job_backend``; each one's result is kept in a file, so an
interrupted benchmark continues where it stopped with ``--resume``, and finished runs can be
committed as they complete):

- one per training run: train into ``runs/<group>/seed<S>/`` (checkpointed: a run cut short resumes
  from its last checkpoint), then evaluate it on every suite condition (one episode each, seeded
  with the condition's seed) and on the fixed trajectories (evaluation seeds 10_000 + i);
  ``job_result.json`` in the run folder;
- one per scripted controller: the suites and the fixed trajectories (``scripted/<name>.json``);
- one per fixed trajectory: ILC on the base over repeated episodes (``ilc/<scenario>.json``); ILC
  learns from repeating one trajectory and has no meaning on the suites' one-shot conditions.

Outputs: ``summary.json`` (schema in :func:`summarize`), ``summary.md``, figures (``az_cdf_*.png``,
``scatter_*.png``, ``learning_curves.png``, ``fixed_trajectory.png``). ``--summarize`` rewrites them
from the job results present (a partial benchmark is marked ``"complete": false``).

Statistics. For a learned group every aggregate is computed per training seed over the suite's
conditions, then averaged over seeds, with the range over seeds beside it; ``win_rate`` is the share
of conditions where the agent's Az is below the base's (a group on another base: that base's, named
in ``win_rate_against``), averaged over training seeds. ``cvar10_Az``
is the mean Az of the worst 10 % of conditions.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.cli_args import add_algo_argument, check_in_file, check_out_dir, require_modules, with_algo
from agents.config_layers import load_layered
from agents.hyperparams import SPEC_LATER
from agents.job_backend import add_backend_arguments, backend_from_args, run_jobs
from agents.output_folder import (
    ClaimedFolder,
    OutputFolderError,
    Owner,
    check_folder,
    claim_folder,
    digest_of,
    read_owner,
)
from agents.residual import BASES, RESIDUAL_BASES
from agents.sac import AGENT_KINDS, agent_config
from agents.suite_evaluation import EVAL_SEED0, aggregate_one
from agents.supervisor import STAT_KEYS
from agents.training import TIMESTEPS_MAX
from hydro_env.atomic import atomic_write_json, atomic_write_text
from hydro_env.families import FAMILY_NAMES
from hydro_env.scenarios import SCENARIOS
from hydro_env.suites import SUITES, SuiteFileError
from hydro_env.validation import check_choice

DEFAULT_CONFIG = Path(__file__).parent / "configs" / "generalization.json"
SPEC_FILE = "generalization_spec.json"
JOB_RESULT = "job_result.json"
RESULT_ENTRIES = ("runs", "scripted", "ilc", "summary.json", "summary.md", SPEC_FILE)
GENERALIZATION_JOB = "generalization"
# a folder's entries before owner.json: the results and the figures (agents.output_folder's legacy)
LEGACY_ENTRIES = (*RESULT_ENTRIES, "az_cdf_*.png", "scatter_*.png", "learning_curves.png",
                  "fixed_trajectory.png")
ILC_SEED0 = 20_000
AGG_KEYS = ("median_Az", "iqm_Az", "mean_Az", "cvar10_Az", "failure_rate", "violation_rate", "win_rate")
GOAL_MEDIAN_REDUCTION = 0.5   # the goals on envelope-v0, best residual against its base
GOAL_WIN_RATE = 0.9
SUPERVISED = " (supervised)"  # the suffix of a learned group's row under the safety supervisor


# ----------------------------------------------------------------------------- configuration
@dataclass(frozen=True)
class LearnedGroup:
    """Training runs of one agent: ``seeds`` training seeds 0..seeds-1, on ``base`` (None: the
    benchmark's base; ignored by pure SAC), optionally with a widening ``curriculum`` over the
    family (``{"start_width", "ramp_steps", "stages"}``, hydro_env.curriculum) and a checkpoint
    ``select``ion on held-out family draws (``{"draws", "seed0", "from_step"}``,
    agents.selection): the suites then judge the selected model, not the last one."""

    name: str
    agent: str
    seeds: int
    base: str | None = None
    curriculum: dict[str, Any] | None = None
    select: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        check_choice(f"learned group {self.name!r} agent", self.agent, AGENT_KINDS)
        if isinstance(self.seeds, bool) or not isinstance(self.seeds, int) or not 1 <= self.seeds <= 100:
            raise ValueError(f"learned group {self.name!r}: seeds = {self.seeds!r}; allowed an integer in "
                             "[1, 100]")
        if self.base is not None:
            check_choice(f"learned group {self.name!r} base", self.base, RESIDUAL_BASES)
        if self.curriculum is not None:
            from hydro_env.curriculum import WideningCurriculum

            object.__setattr__(self, "curriculum", WideningCurriculum.from_dict(self.curriculum).to_dict())
        if self.select is not None:
            from agents.selection import CheckpointSelection

            if not isinstance(self.select, dict):
                raise TypeError(f"learned group {self.name!r}: select must be an object, got {self.select!r}")
            object.__setattr__(self, "select", CheckpointSelection.from_dict(self.select).to_dict())
        if not self.name or "/" in self.name:
            raise ValueError(f"learned group name {self.name!r} must be non-empty without '/'")

    @property
    def slug(self) -> str:
        return self.name.replace(" ", "_")


@dataclass(frozen=True)
class GeneralizationConfig:
    """The benchmark's budget and design (the configuration file's fields; see the module doc)."""

    family: str
    base: str
    timesteps: int
    learned: tuple[LearnedGroup, ...]
    scripted: tuple[str, ...]
    suites: tuple[str, ...]
    checkpoint_every: int = 10_000
    hyperparameters: dict[str, dict[str, Any]] = field(default_factory=dict)
    suite_limit: int | None = None
    fixed_scenarios: tuple[str, ...] = ("mismatch", "example3")
    fixed_eval_seeds: int = 5
    fixed_overrides: dict[str, Any] = field(default_factory=dict)
    ilc_iterations: tuple[int, ...] = (1, 3, 5, 10)
    workers: int = 2
    description: str = ""
    # each learned group's runs also evaluated under the safety supervisor (agents.supervisor, its
    # default settings): the suites' summaries add a row "GROUP (supervised)" beside each group's own
    supervised_rows: bool = False

    def __post_init__(self) -> None:
        from agents.controller import CONTROLLERS
        from agents.hyperparams import check_int

        if not isinstance(self.supervised_rows, bool):
            raise TypeError(f"supervised_rows must be true or false, got {self.supervised_rows!r}")

        check_choice("family", self.family, FAMILY_NAMES)
        check_choice("base", self.base, BASES)
        check_int("timesteps", self.timesteps, 1, TIMESTEPS_MAX)
        check_int("checkpoint_every", self.checkpoint_every, 0)
        check_int("workers", self.workers, 1, 256)
        check_int("fixed_trajectory.eval_seeds", self.fixed_eval_seeds, 1, 1000)
        if self.suite_limit is not None:
            check_int("suite_limit", self.suite_limit, 1)
        for s in self.suites:
            check_choice("suite", s, SUITES)
        for s in self.fixed_scenarios:
            check_choice("fixed_trajectory scenario", s, SCENARIOS)
        for c in self.scripted:
            check_choice("scripted controller", c, CONTROLLERS)
        if self.base not in self.scripted:
            raise ValueError(f"scripted = {list(self.scripted)} must include the base {self.base!r}: every "
                             "win rate is measured against it")
        for k in self.ilc_iterations:
            check_int("ilc_iterations[]", k, 1, 1000)
        names = [g.name for g in self.learned]
        if len(set(names)) != len(names) or not names:
            raise ValueError(f"learned group names {names} must be non-empty and distinct")
        for agent, section in self.hyperparameters.items():  # refused now, not in a worker later
            agent_config(agent, {agent: section})

    @classmethod
    def from_dict(cls, d: dict[str, Any], source: str = "configuration") -> GeneralizationConfig:
        known = {"description", "note", "family", "base", "timesteps", "checkpoint_every", "learned",
                 "hyperparameters", "scripted", "suites", "suite_limit", "fixed_trajectory", "workers",
                 "supervised_rows"}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"{source}: unknown entries {unknown}; accepted: {sorted(known)}")
        try:
            fixed = dict(d.get("fixed_trajectory") or {})
            learned = tuple(LearnedGroup(**g) for g in d["learned"])
            return cls(family=d["family"], base=d["base"], timesteps=d["timesteps"], learned=learned,
                       scripted=tuple(d["scripted"]), suites=tuple(d["suites"]),
                       checkpoint_every=d.get("checkpoint_every", 10_000),
                       hyperparameters=dict(d.get("hyperparameters") or {}),
                       suite_limit=d.get("suite_limit"),
                       fixed_scenarios=tuple(fixed.get("scenarios", ("mismatch", "example3"))),
                       fixed_eval_seeds=fixed.get("eval_seeds", 5),
                       fixed_overrides=dict(fixed.get("scenario_overrides") or {}),
                       ilc_iterations=tuple(fixed.get("ilc_iterations", (1, 3, 5, 10))),
                       workers=d.get("workers", 2), description=d.get("description", ""),
                       supervised_rows=d.get("supervised_rows", False))
        except KeyError as e:
            raise ValueError(f"{source}: the entry {e.args[0]!r} is missing") from None
        except TypeError as e:
            raise ValueError(f"{source}: {e}") from None

    @classmethod
    def from_spec(cls, spec: Any, source: str = SPEC_FILE) -> GeneralizationConfig:
        """The configuration a stored specification (:meth:`spec`) describes, enough to summarise its
        results: the hyperparameters are the spec's per group, not per agent, so they are left at
        the defaults (a summary does not read them). Raises ResultFileError naming ``source``."""
        try:
            if not isinstance(spec, dict):
                raise TypeError(f"a JSON object is wanted, got {type(spec).__name__}")
            learned = tuple(LearnedGroup(name=g["name"], agent=g["agent"], seeds=g["seeds"], base=g["base"],
                                         curriculum=g.get("curriculum"), select=g.get("select"))
                            for g in spec["learned"])
            return cls(family=spec["family"], base=spec["base"], timesteps=spec["timesteps"],
                       learned=learned, scripted=tuple(spec["scripted"]), suites=tuple(spec["suites"]),
                       checkpoint_every=spec["checkpoint_every"], suite_limit=spec["suite_limit"],
                       fixed_scenarios=tuple(spec["fixed_scenarios"]),
                       fixed_eval_seeds=spec["fixed_eval_seeds"],
                       fixed_overrides=dict(spec["fixed_overrides"]),
                       ilc_iterations=tuple(spec["ilc_iterations"]),
                       supervised_rows=spec.get("supervised_rows", False))
        except KeyError as e:
            raise ResultFileError(f"{source}: the entry {e.args[0]!r} is missing") from None
        except (TypeError, ValueError, AttributeError) as e:
            raise ResultFileError(f"{source}: {e}") from None

    def optional_modules(self, backend: str = "process") -> dict[str, str]:
        """The optional modules (agents.cli_args.OPTIONAL_MODULES) the benchmark's jobs import, each
        with what needs it: SBX and JAX for a group on algo = "sbx", Ray for the ray backend."""
        needs: dict[str, str] = {}
        if backend == "ray":
            needs["ray"] = "--backend ray"
        for g in self.learned:
            if agent_config(g.agent, {g.agent: self.hyperparameters.get(g.agent, {})}).algo == "sbx":
                needs.setdefault("sbx", f"learned group {g.name!r} (algo = 'sbx')")
                needs.setdefault("jax", f"learned group {g.name!r} (algo = 'sbx')")
        return needs

    @classmethod
    def read(cls, path: str | Path) -> GeneralizationConfig:
        """The file with its ``extends`` chain resolved (agents.config_layers)."""
        return cls.from_dict(load_layered(path), source=str(path))

    def agent_hyperparameters(self, group: LearnedGroup) -> dict[str, Any]:
        """The group's configuration as a dict: the agent's defaults, the file's section, then the
        deployable observation and the group's base (residual agents)."""
        over: dict[str, Any] = {**self.hyperparameters.get(group.agent, {}), "observation": "deployable"}
        if AGENT_KINDS[group.agent].channel != "none":
            over["base_controller"] = group.base or self.base
        return agent_config(group.agent, overrides=over).to_dict(omit=SPEC_LATER)

    def spec(self) -> dict[str, Any]:
        """What a resumed benchmark must match: everything but the description and the workers."""
        return {"family": self.family, "base": self.base, "timesteps": self.timesteps,
                "checkpoint_every": self.checkpoint_every,
                "learned": [{"name": g.name, "agent": g.agent, "seeds": g.seeds, "base": g.base,
                             **({} if g.curriculum is None else {"curriculum": g.curriculum}),
                             **({} if g.select is None else {"select": g.select})}
                            for g in self.learned],
                "hyperparameters": {g.name: self.agent_hyperparameters(g) for g in self.learned},
                "scripted": list(self.scripted), "suites": list(self.suites),
                "suite_limit": self.suite_limit, "fixed_scenarios": list(self.fixed_scenarios),
                "fixed_eval_seeds": self.fixed_eval_seeds, "fixed_overrides": self.fixed_overrides,
                "ilc_iterations": list(self.ilc_iterations),
                # only when on: a benchmark specified before the option keeps its spec
                **({"supervised_rows": True} if self.supervised_rows else {})}

    @property
    def eval_seeds(self) -> list[int]:
        return [EVAL_SEED0 + i for i in range(self.fixed_eval_seeds)]


def seeds_grow(stored: dict[str, Any], new: dict[str, Any]) -> bool:
    """Whether ``new`` is the ``stored`` specification with more seeds in some learned groups and
    nothing else changed: each run's job depends on its own seed only, so the finished ones stay."""
    if stored == new or len(stored.get("learned", ())) != len(new.get("learned", ())):
        return False
    grown = json.loads(json.dumps(stored))
    for g, n in zip(grown["learned"], new["learned"]):
        if n.get("seeds", 0) < g.get("seeds", 0):
            return False
        g["seeds"] = n.get("seeds")
    return grown == new


# ----------------------------------------------------------------------------- jobs
def make_jobs(cfg: GeneralizationConfig, out: Path) -> list[dict[str, Any]]:
    """Every job of the benchmark: the scripted ones first (a partial summary needs the base), the
    training runs, then ILC."""
    common = {"suites": list(cfg.suites), "suite_limit": cfg.suite_limit,
              "fixed": list(cfg.fixed_scenarios), "fixed_overrides": cfg.fixed_overrides,
              "eval_seeds": cfg.eval_seeds}
    jobs: list[dict[str, Any]] = [{"kind": "scripted", "name": n, "path": str(out / "scripted" / f"{n}.json"),
                                   **common} for n in cfg.scripted]
    # seed by seed across the groups: a benchmark cut short has about as many seeds of each
    order = [(s, g) for s in range(max(g.seeds for g in cfg.learned)) for g in cfg.learned if s < g.seeds]
    for seed, g in order:
        d = out / "runs" / g.slug / f"seed{seed}"
        jobs.append({"kind": "learned", "group": g.name, "agent": g.agent, "seed": seed, "dir": str(d),
                     "path": str(d / JOB_RESULT), "config": cfg.agent_hyperparameters(g),
                     "family": cfg.family, "timesteps": cfg.timesteps, "curriculum": g.curriculum,
                     "select": g.select, **({"supervised": True} if cfg.supervised_rows else {}),
                     "checkpoint_every": cfg.checkpoint_every, **common})
    jobs += [{"kind": "ilc", "scenario": s, "base": cfg.base, "iterations": max(cfg.ilc_iterations),
              "overrides": cfg.fixed_overrides, "path": str(out / "ilc" / f"{s}.json")}
             for s in cfg.fixed_scenarios]
    return jobs


def _suite_conditions(suite: str, limit: int | None) -> tuple[list[Any], list[dict[str, Any]]]:
    from hydro_env.suites import load, load_data

    return load(suite)[:limit], load_data(suite)["conditions"][:limit]


def _scripted_job(job: dict[str, Any]) -> dict[str, Any]:
    from agents.suite_evaluation import scripted_result
    from hydro_env.scenarios import make_scenario

    suites = {}
    for suite in job["suites"]:
        scs, conds = _suite_conditions(suite, job["suite_limit"])
        suites[suite] = [scripted_result(job["name"], sc, int(c["seed"])) for sc, c in zip(scs, conds)]
    fixed = {s: [scripted_result(job["name"], make_scenario(s, **job["fixed_overrides"]), seed)
                 for seed in job["eval_seeds"]] for s in job["fixed"]}
    return {"name": job["name"], "suites": suites, "fixed": fixed}


def _ilc_job(job: dict[str, Any]) -> dict[str, Any]:
    from agents.iterative_learning import run_ilc
    from hydro_env.scenarios import make_scenario

    sc = make_scenario(job["scenario"], **job["overrides"])
    seeds = [ILC_SEED0 + k for k in range(job["iterations"] + 1)]
    iters = run_ilc(sc, base=job["base"], iterations=job["iterations"], seeds=seeds)
    keep = ("iteration", "Az", "Mz", "Sz", "violated")
    return {"scenario": job["scenario"], "base": job["base"], "seeds": seeds,
            "iterations": [{k: m[k] for k in keep} for m in iters]}


def _learned_job(job: dict[str, Any]) -> dict[str, Any]:
    from agents.evaluation import RunEvaluator
    from agents.selection import FINAL_MODEL, SELECTED_MODEL, CheckpointSelection, select_checkpoint
    from agents.suite_evaluation import condition_result
    from agents.training import SNAPSHOT_DIR, train
    from hydro_env.curriculum import WideningCurriculum
    from hydro_env.scenarios import make_scenario

    d = Path(job["dir"])
    config = AGENT_KINDS[job["agent"]].config_class.from_dict(job["config"])
    curriculum = None if job.get("curriculum") is None else WideningCurriculum.from_dict(job["curriculum"])
    select = None if job.get("select") is None else CheckpointSelection.from_dict(job["select"])
    t0 = time.perf_counter()
    train(job["agent"], None, job["timesteps"], job["seed"], d, resume=(d / "config.json").exists(),
          checkpoint_every=job["checkpoint_every"], progress_bar=False, config=config,
          family=job["family"], curriculum=curriculum, snapshots=select is not None)
    train_s = time.perf_counter() - t0
    shutil.rmtree(d / "checkpoints", ignore_errors=True)  # the replay buffer is not committed
    selection = None
    if select is not None:
        t0 = time.perf_counter()
        record = select_checkpoint(d, select)
        selection = {"chosen_step": record["chosen_step"], "select_s": time.perf_counter() - t0}
        shutil.rmtree(d / SNAPSHOT_DIR, ignore_errors=True)  # the chosen one is selected_model.zip
    t0 = time.perf_counter()
    run = RunEvaluator(d, FINAL_MODEL if select is None else SELECTED_MODEL)  # explicit: no stale record
    suites = {}
    for suite in job["suites"]:
        scs, conds = _suite_conditions(suite, job["suite_limit"])
        suites[suite] = [condition_result(run.evaluate(sc, [int(c["seed"])])[0], sc)
                         for sc, c in zip(scs, conds)]
    fixed = {}
    for s in job["fixed"]:
        sc = make_scenario(s, **job["fixed_overrides"])
        fixed[s] = [condition_result(m, sc) for m in run.evaluate(sc, job["eval_seeds"])]
    eval_s = time.perf_counter() - t0
    supervised = {}
    if job.get("supervised"):  # the same model and conditions under the supervisor, with its statistics
        run = RunEvaluator(d, run.model_file, supervisor=True)
        for suite in job["suites"]:
            scs, conds = _suite_conditions(suite, job["suite_limit"])
            supervised[suite] = []
            for sc, c in zip(scs, conds):
                (m,) = run.evaluate(sc, [int(c["seed"])])
                supervised[suite].append({**condition_result(m, sc), **{k: m[k] for k in STAT_KEYS}})
    return {"group": job["group"], "agent": job["agent"], "seed": job["seed"], "train_s": train_s,
            "eval_s": eval_s, "suites": suites, "fixed": fixed,
            **({} if selection is None else {"selection": selection}),
            **({"suites_supervised": supervised,
                "supervised_eval_s": time.perf_counter() - t0 - eval_s} if job.get("supervised") else {})}


JOB_KINDS = {"scripted": _scripted_job, "ilc": _ilc_job, "learned": _learned_job}


def run_generalization_job(job: dict[str, Any]) -> dict[str, Any]:
    """A backend job: one of JOB_KINDS."""
    return JOB_KINDS[job["kind"]](job)


class ResultFileError(ValueError):
    """A damaged input of the benchmark (a job's result, the stored specification, a training log);
    the one-line message names the file and what is wrong."""


def read_json_file(path: Path, what: str) -> Any:
    """The JSON in ``path``; ResultFileError naming the file (``what`` it is) when it cannot be read."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as e:
        raise ResultFileError(f"{path}: the {what} cannot be read ({e})") from None
    except json.JSONDecodeError as e:
        raise ResultFileError(f"{path}: the {what} is not valid JSON ({e}): it is truncated or damaged; "
                              "delete it and --resume to run its job again") from None


def _episodes(path: Path, where: str, value: Any, n: int) -> None:
    """``value`` must be a list of at least ``n`` episode results (Az, failed, violated)."""
    if not isinstance(value, list) or len(value) < n:
        got = f"{len(value)} entries" if isinstance(value, list) else type(value).__name__
        raise ResultFileError(f"{path}: {where} must list at least {n} episode results, got {got}")
    for i, m in enumerate(value):
        if not (isinstance(m, dict) and all(k in m for k in ("Az", "failed", "violated"))
                and isinstance(m["Az"], int | float) and not isinstance(m["Az"], bool)):
            raise ResultFileError(f"{path}: {where}[{i}] is not an episode result (Az, failed, violated)")


def check_result(job: dict[str, Any], r: Any, conditions: dict[str, int]) -> None:
    """A job's result file holds what the summary reads from it (``conditions``: the number of
    conditions of each suite), else ResultFileError naming the file and the entry."""
    path = Path(job["path"])
    if not isinstance(r, dict):
        raise ResultFileError(f"{path}: a JSON object is wanted, got {type(r).__name__}")
    if job["kind"] == "ilc":
        its = r.get("iterations")
        if not (isinstance(its, list) and its and all(
                isinstance(m, dict) and all(k in m for k in ("iteration", "Az", "violated")) for m in its)):
            raise ResultFileError(f"{path}: 'iterations' must list the ILC iterations (iteration, Az, "
                                  "violated)")
        for key in ("base", "seeds"):
            if key not in r:
                raise ResultFileError(f"{path}: the entry {key!r} is missing")
        return
    for key in ("suites", "fixed"):
        if not isinstance(r.get(key), dict):
            raise ResultFileError(f"{path}: the entry {key!r} is missing or not an object")
    for suite in job["suites"]:
        _episodes(path, f"suites[{suite!r}]", r["suites"].get(suite), conditions[suite])
        if job.get("supervised"):
            if not isinstance(r.get("suites_supervised"), dict):
                raise ResultFileError(f"{path}: the entry 'suites_supervised' is missing or not an object")
            _episodes(path, f"suites_supervised[{suite!r}]", r["suites_supervised"].get(suite),
                      conditions[suite])
    for s in job["fixed"]:
        _episodes(path, f"fixed[{s!r}]", r["fixed"].get(s), 1)
    sel = r.get("selection")
    if sel is not None and not (isinstance(sel, dict) and "chosen_step" in sel):
        raise ResultFileError(f"{path}: 'selection' must hold 'chosen_step'")


def load_results(jobs: list[dict[str, Any]]) -> dict[str, Any]:
    """The finished jobs' results: {"scripted": {name: r}, "ilc": {scenario: r}, "learned":
    {group: {seed: r}}}, and the jobs missing. Each file is checked (check_result): a damaged one
    raises ResultFileError naming it."""
    from hydro_env.suites import load_data

    out: dict[str, Any] = {"scripted": {}, "ilc": {}, "learned": {}, "missing": []}
    counts: dict[str, int] = {}
    for job in jobs:
        p = Path(job["path"])
        if not p.is_file():
            out["missing"].append(job["path"])
            continue
        for suite in job.get("suites", ()):
            if suite not in counts:
                counts[suite] = len(load_data(suite)["conditions"][:job["suite_limit"]])
        r = read_json_file(p, "job result")
        check_result(job, r, counts)
        if job["kind"] == "scripted":
            out["scripted"][job["name"]] = r
        elif job["kind"] == "ilc":
            out["ilc"][job["scenario"]] = r
        else:
            out["learned"].setdefault(job["group"], {})[job["seed"]] = r
    return out


# ----------------------------------------------------------------------------- statistics
def _az(results: list[dict[str, Any]]) -> np.ndarray:
    return np.array([r["Az"] for r in results], dtype=float)


def aggregate_seeds(per_seed: list[list[dict[str, Any]]], base: list[dict[str, Any]]) -> dict[str, Any]:
    """A learned group: each key averaged over training seeds, with its range over seeds."""
    aggs = [aggregate_one(r, base) for r in per_seed]
    out: dict[str, Any] = {k: float(np.mean([a[k] for a in aggs])) for k in AGG_KEYS}
    out["range_over_seeds"] = {k: [float(min(a[k] for a in aggs)), float(max(a[k] for a in aggs))]
                               for k in AGG_KEYS}
    out["seeds"] = len(aggs)
    return out


def summarize(cfg: GeneralizationConfig, res: dict[str, Any], meta: dict[str, Any]) -> dict[str, Any]:
    """summary.json: ``{"base", "best_residual", "runs": {NAME: [run dirs relative to the output]},
    "suites": {SUITE: {"aggregate": {NAME: {median_Az, iqm_Az, mean_Az, cvar10_Az, failure_rate,
    violation_rate, win_rate, ...}}, "conditions": [...], "violations_beyond_base": [...]}},
    "goals": {...}, "fixed_trajectory": {SCENARIO: {NAME: {...}, "ILC": {...}}}, "complete", "meta"}``.
    """
    from hydro_env.suites import load_data

    base = cfg.base
    scripted, learned = res["scripted"], res["learned"]
    residual_groups = [g.name for g in cfg.learned
                       if AGENT_KINDS[g.agent].channel != "none" and (g.base or base) == base]
    summary: dict[str, Any] = {"base": base, "best_residual": None, "runs": {}, "suites": {},
                               "complete": not res["missing"], "missing_jobs": res["missing"]}
    for g in cfg.learned:
        summary["runs"][g.name] = [f"runs/{g.slug}/seed{s}" for s in sorted(learned.get(g.name, {}))]
        chosen = {str(s): r["selection"]["chosen_step"] for s, r in sorted(learned.get(g.name, {}).items())
                  if "selection" in r}
        if chosen:  # the step of the model the suites judged, per training seed
            summary.setdefault("selected_steps", {})[g.name] = chosen
    for suite in cfg.suites:
        if base not in scripted:
            break
        base_res = scripted[base]["suites"][suite]
        agg: dict[str, Any] = {}
        for n, r in scripted.items():
            agg[n] = aggregate_one(r["suites"][suite], None if n == base else base_res)
            agg[n]["seeds"] = 1
        per_group: dict[str, list[list[dict[str, Any]]]] = {}
        for g in cfg.learned:
            runs = learned.get(g.name, {})
            own = g.base or base  # a group on another base is compared with that base
            if runs and own in scripted:
                per_group[g.name] = [runs[s]["suites"][suite] for s in sorted(runs)]
                agg[g.name] = aggregate_seeds(per_group[g.name], scripted[own]["suites"][suite])
                agg[g.name]["win_rate_against"] = own
                if cfg.supervised_rows:
                    n = g.name + SUPERVISED
                    per_group[n] = [runs[s]["suites_supervised"][suite] for s in sorted(runs)]
                    agg[n] = aggregate_seeds(per_group[n], scripted[own]["suites"][suite])
                    agg[n]["win_rate_against"] = own
                    # the supervisor's figures: mean over conditions, then over training seeds
                    for k in STAT_KEYS:
                        agg[n][k] = float(np.mean([np.mean([m[k] for m in r]) for r in per_group[n]]))
        conds = load_data(suite)["conditions"][:cfg.suite_limit]
        rows, beyond = [], []
        for i, c in enumerate(conds):
            row: dict[str, Any] = {"id": c["id"], "seed": c["seed"], "family": c["draw"]["family"],
                                   "Az": {}, "violated": {}}
            for n, r in scripted.items():
                row["Az"][n] = r["suites"][suite][i]["Az"]
                row["violated"][n] = int(r["suites"][suite][i]["violated"])
            for n, seeds in per_group.items():
                row["Az"][n] = [s[i]["Az"] for s in seeds]
                row["violated"][n] = int(sum(s[i]["violated"] for s in seeds))
                own = agg[n]["win_rate_against"]
                if row["violated"][n] and not row["violated"][own]:
                    beyond.append({"condition": c["id"], "name": n, "base": own,
                                   "seeds_violated": row["violated"][n], "draw": c["draw"]})
            rows.append(row)
        summary["suites"][suite] = {"aggregate": agg, "conditions": rows, "violations_beyond_base": beyond}
    first = cfg.suites[0] if cfg.suites else None
    if first in summary["suites"]:
        agg = summary["suites"][first]["aggregate"]
        cands = [n for n in residual_groups if n in agg]
        if cands:
            best = min(cands, key=lambda n: agg[n]["median_Az"])
            summary["best_residual"] = best
            b, a = agg[base], agg[best]
            reduction = 1.0 - a["median_Az"] / b["median_Az"]
            summary["goals"] = {
                "suite": first, "agent": best, "base": base,
                "median_Az_reduction": reduction,
                "median_Az_reduction_met": bool(reduction >= GOAL_MEDIAN_REDUCTION),
                "win_rate": a["win_rate"], "win_rate_met": bool(a["win_rate"] >= GOAL_WIN_RATE),
                "cvar10_Az": a["cvar10_Az"], "base_cvar10_Az": b["cvar10_Az"],
                "cvar10_met": bool(a["cvar10_Az"] <= b["cvar10_Az"]),
                "violation_rate": a["violation_rate"], "base_violation_rate": b["violation_rate"],
                "violation_met": bool(a["violation_rate"] <= b["violation_rate"]),
            }
    summary["fixed_trajectory"] = _fixed_summary(cfg, res, summary["best_residual"])
    summary["meta"] = meta
    return summary


def _fixed_summary(cfg: GeneralizationConfig, res: dict[str, Any], best: str | None) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for s in cfg.fixed_scenarios:
        row: dict[str, Any] = {}
        for n, r in res["scripted"].items():
            az = _az(r["fixed"][s])
            row[n] = {"mean_Az": float(az.mean()), "max_Az": float(az.max()),
                      "violations": int(sum(m["violated"] for m in r["fixed"][s]))}
        for n, runs in res["learned"].items():
            per_seed = [float(_az(runs[k]["fixed"][s]).mean()) for k in sorted(runs)]
            row[n] = {"mean_Az": float(np.mean(per_seed)), "range_over_seeds": [min(per_seed), max(per_seed)],
                      "per_seed_Az": per_seed,
                      "violations": int(sum(m["violated"] for k in runs for m in runs[k]["fixed"][s]))}
        ilc = res["ilc"].get(s)
        if ilc is not None:
            by_k = {m["iteration"]: m for m in ilc["iterations"]}
            row["ILC"] = {"base": ilc["base"], "Az_by_iteration": {str(k): by_k[k]["Az"] for k in
                                                                  [0, *cfg.ilc_iterations] if k in by_k},
                          "violations": int(sum(m["violated"] for m in ilc["iterations"])),
                          "seeds": ilc["seeds"]}
            if best is not None and best in row and 5 in by_k:
                row["best_residual_over_ilc5"] = row[best]["mean_Az"] / by_k[5]["Az"]
        out[s] = row
    return out


# ----------------------------------------------------------------------------- outputs
def _g(x: Any) -> str:
    return "-" if x is None else f"{x:.3g}"


def markdown(summary: dict[str, Any], cfg: GeneralizationConfig) -> str:
    m = summary["meta"]
    lines = [f"# Generalisation benchmark ({cfg.timesteps} agent steps per run on {cfg.family}, base "
             f"{cfg.base}, deployable observation)", "",
             f"`{m['command']}`; wall time {m['wall_time_s']:.0f} s on {m['machine']}."
             + (f" Summary rewritten by `{m['summarized_by']}`." if m.get("summarized_by") else "")
             + ("" if summary["complete"] else f" **Incomplete**: {len(summary['missing_jobs'])} jobs "
                "missing."), ""]
    for suite, s in summary["suites"].items():
        lines += [f"## {suite} ({len(s['conditions'])} conditions)", "",
                  "Learned: mean over training seeds, [min, max] over seeds for the median.", "",
                  "| controller | median Az (m) | IQM Az (m) | CVaR10 Az (m) | failure rate | "
                  "violation rate | win rate vs base | seeds |", "|---|---|---|---|---|---|---|---|"]
        for n, a in s["aggregate"].items():
            rng = a.get("range_over_seeds", {}).get("median_Az")
            med = _g(a["median_Az"]) + ("" if rng is None else f" [{_g(rng[0])}, {_g(rng[1])}]")
            against = a.get("win_rate_against", summary["base"])
            win = _g(a["win_rate"]) + ("" if a["win_rate"] is None or against == summary["base"]
                                       else f" (vs {against})")
            lines.append(f"| {n} | {med} | {_g(a['iqm_Az'])} | {_g(a['cvar10_Az'])} | "
                         f"{a['failure_rate']:.3f} | {a['violation_rate']:.3f} | {win} | {a['seeds']} |")
        sup = {n: a for n, a in s["aggregate"].items() if "intervention_rate" in a}
        if sup:  # supervised_rows
            lines += ["", "Under the safety supervisor (agents.supervisor), the share of agent steps it "
                      "changed and its mean correction: " + "; ".join(
                          f"{n} {a['intervention_rate']:.4f}, {_g(a['mean_correction'])}"
                          for n, a in sup.items()) + "."]
        if s["violations_beyond_base"]:
            lines += ["", "Conditions where a learned agent left the bounds and its base did not:", ""]
            lines += [f"- {v['name']} (base {v['base']}) on `{v['condition']}` ({v['seeds_violated']} "
                      f"seeds): {json.dumps(v['draw']['overrides'])}" for v in s["violations_beyond_base"]]
        else:
            lines += ["", "No learned agent left the bounds on a condition where its base did not."]
        lines.append("")
    for n, steps in summary.get("selected_steps", {}).items():
        at = ", ".join(f"{v} (seed {k})" for k, v in steps.items())
        lines += [f"{n}: the model judged is the checkpoint chosen on held-out family draws "
                  f"(agents.selection), at agent steps {at}.", ""]
    g = summary.get("goals")
    if g:
        ok = lambda b: "met" if b else "**not met**"  # noqa: E731
        lines += [f"## Goals on {g['suite']}: {g['agent']} against {g['base']}", "",
                  f"- median Az {100 * g['median_Az_reduction']:.1f} % below (goal 50 %): "
                  f"{ok(g['median_Az_reduction_met'])}",
                  f"- better on {100 * g['win_rate']:.1f} % of conditions (goal 90 %): "
                  f"{ok(g['win_rate_met'])}",
                  f"- CVaR10 Az {_g(g['cvar10_Az'])} m against {_g(g['base_cvar10_Az'])} m: "
                  f"{ok(g['cvar10_met'])}",
                  f"- violation rate {g['violation_rate']:.3f} against {g['base_violation_rate']:.3f}: "
                  f"{ok(g['violation_met'])}", ""]
    lines += ["## Fixed trajectories (evaluation seeds "
              f"{cfg.eval_seeds[0]}..{cfg.eval_seeds[-1]}; ILC seeds {ILC_SEED0}+k)", "",
              "| scenario | controller | mean Az (m) | range over training seeds | violations |",
              "|---|---|---|---|---|"]
    for s, row in summary["fixed_trajectory"].items():
        for n, r in row.items():
            if n == "ILC":
                for k, az in r["Az_by_iteration"].items():
                    lines.append(f"| {s} | ILC on {r['base']}, iteration {k} | {_g(az)} | - | - |")
            elif isinstance(r, dict):
                rng = r.get("range_over_seeds")
                span = "-" if rng is None else f"[{_g(rng[0])}, {_g(rng[1])}]"
                lines.append(f"| {s} | {n} | {_g(r['mean_Az'])} | {span} | {r['violations']} |")
        if "best_residual_over_ilc5" in row:
            lines.append(f"| {s} | {summary['best_residual']} / ILC after 5 | "
                         f"{row['best_residual_over_ilc5']:.2f} x | | |")
    return "\n".join(lines) + "\n"


def figures(summary: dict[str, Any], out: Path, cfg: GeneralizationConfig,
            logs: dict[str, Curves] | None = None) -> list[str]:
    """The figures; ``logs`` are the groups' learning curves (default: read_learning_curves)."""
    from agents.figures import save_figure

    files = []
    base, best = summary["base"], summary["best_residual"]
    for suite, s in summary["suites"].items():
        def cdf(ax: Any, s: dict[str, Any] = s) -> None:
            for n in s["aggregate"]:
                az = np.sort([np.mean(r["Az"][n]) for r in s["conditions"]])
                ax.step(az, np.arange(1, az.size + 1) / az.size, where="post", label=n)
            ax.set_xscale("log")

        files.append(save_figure(out / f"az_cdf_{suite}.png", f"{suite}: Az per condition (learned: mean "
                                 "over training seeds)", "Az (m)", "share of conditions", cdf))
        if best is not None:
            def scatter(ax: Any, s: dict[str, Any] = s) -> None:
                x = np.array([r["Az"][base] for r in s["conditions"]])
                y = np.array([np.mean(r["Az"][best]) for r in s["conditions"]])
                fam = [r["family"] for r in s["conditions"]]
                for f in sorted(set(fam)):
                    sel = np.array([q == f for q in fam])
                    ax.scatter(x[sel], y[sel], s=12, label=f)
                lo, hi = min(x.min(), y.min()), max(x.max(), y.max())
                ax.plot([lo, hi], [lo, hi], "k--", lw=0.8, label="equal")
                ax.set_xscale("log")

            files.append(save_figure(out / f"scatter_{suite}.png", f"{suite}: {best} against {base}",
                                     f"{base} Az (m)", f"{best} Az (m)", scatter, logy=True))

    if logs is None:
        logs = read_learning_curves(cfg, out)

    def curves(ax: Any) -> None:
        for name, cs in logs.items():
            if not cs:
                continue
            grid = np.linspace(0, min(c[0][-1] for c in cs), 50)
            ys = np.array([np.interp(grid, c[0], c[1]) for c in cs])
            ax.plot(grid, ys.mean(0), label=name)
            ax.fill_between(grid, ys.min(0), ys.max(0), alpha=0.2)

    files.append(save_figure(out / "learning_curves.png", f"training on {cfg.family} (mean, range over "
                             "seeds)", "agent steps", "mean reward per step", curves,
                             legend=any(logs.values())))

    def fixed(ax: Any) -> None:
        ticks: list[float] = []
        names: list[str] = []
        for j, (s, row) in enumerate(summary["fixed_trajectory"].items()):
            labels, vals = [], []
            for n, r in row.items():
                if n == "ILC":
                    for k, az in r["Az_by_iteration"].items():
                        labels.append(f"ILC {k}")
                        vals.append(az)
                elif isinstance(r, dict):
                    labels.append(n)
                    vals.append(r["mean_Az"])
            xs = np.arange(len(vals)) + j * (len(vals) + 1)
            ax.bar(xs, vals, label=s)
            ticks += list(xs)
            names += labels
        ax.set_xticks(ticks, names, rotation=90, fontsize=6)

    files.append(save_figure(out / "fixed_trajectory.png", "fixed trajectories: Az (learned: mean over "
                             "seeds; ILC by iteration)", "", "Az (m)", fixed, logy=True))
    return files


Curves = list[tuple[np.ndarray, np.ndarray]]


def read_learning_curves(cfg: GeneralizationConfig, out: Path) -> dict[str, Curves]:
    """Each group's training logs (``monitor.csv``: reward and length per episode); a damaged log
    raises ResultFileError naming it."""
    from agents.learning_curves import learning_curves

    logs: dict[str, Curves] = {}
    for g in cfg.learned:
        logs[g.name] = []
        for d in sorted((out / "runs" / g.slug).glob("seed*")):
            try:
                logs[g.name] += learning_curves([d])
            except (UnicodeDecodeError, ValueError, IndexError, OSError) as e:
                raise ResultFileError(f"{d / 'monitor.csv'}: not a training log (Monitor rows r,l,t): "
                                      f"{type(e).__name__}: {e}") from None
    return logs


def write_outputs(cfg: GeneralizationConfig, jobs: list[dict[str, Any]], out: Path, meta: dict[str, Any],
                  draw: bool = True) -> dict[str, Any]:
    """summary.json, summary.md and (``draw``) the figures. Every input (results, training logs) is
    read and checked before the first file is written: a damaged one leaves the folder as it was."""
    summary = summarize(cfg, load_results(jobs), meta)
    text = markdown(summary, cfg)
    logs = read_learning_curves(cfg, out) if draw and summary["suites"] else None
    if logs is not None:
        summary["meta"]["figures"] = figures(summary, out, cfg, logs)
    atomic_write_json(out / "summary.json", summary)
    atomic_write_text(out / "summary.md", text)
    return summary


# ----------------------------------------------------------------------------- command line
def _as_recorded(path: Path) -> str:
    """``path`` as a summary records it: relative to the project where it lies inside (the default
    configuration is an absolute path of this checkout, which another user does not have)."""
    root = Path(__file__).resolve().parents[1]
    p = path.resolve()
    return str(p.relative_to(root)) if p.is_relative_to(root) else str(path)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    held: list[ClaimedFolder] = []
    try:
        return _main(argv, held)
    finally:  # the folder's lock, held from its claim to the last write
        for claim in held:
            claim.release()


def _main(argv: list[str] | None, held: list[ClaimedFolder]) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--config", type=Path, default=None,
                    help="the budget and design (JSON; default experiments/configs/generalization.json; "
                         "with --summarize, the specification stored in --out)")
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--overwrite", action="store_true", help="delete DIR's earlier results first")
    mode.add_argument("--resume", action="store_true", help="run only the jobs without a result")
    mode.add_argument("--summarize", action="store_true",
                      help="rewrite the summary and figures from the results present; run nothing")
    add_backend_arguments(ap, workers=None)
    ap.add_argument("--workers", type=int, default=None,
                    help="worker processes or local Ray CPUs (default: the configuration's)")
    add_algo_argument(ap)
    a = ap.parse_args(argv)
    config_path: Path | None = None
    try:
        if a.summarize and a.config is None and (a.out / SPEC_FILE).is_file():
            # the specification the benchmark stored beside its results (a custom configuration's too)
            stored = a.out / SPEC_FILE
            cfg = GeneralizationConfig.from_spec(read_json_file(stored, "benchmark specification"),
                                                 source=str(stored))
        else:
            config_path = check_in_file(DEFAULT_CONFIG if a.config is None else a.config, option="--config")
            cfg = GeneralizationConfig.read(config_path)
        if a.algo is not None:  # over the configuration file's sections
            agents = sorted({g.agent for g in cfg.learned})
            cfg = dataclasses.replace(cfg, hyperparameters=with_algo(cfg.hyperparameters, a.algo, agents))
        if a.workers is None:
            a.workers = cfg.workers
        if not a.summarize:  # every optional dependency of the jobs, before any work
            require_modules(cfg.optional_modules(a.backend))
        backend = backend_from_args(a)
        out = check_out_dir(a.out, option="--out", create=False)  # made by the claim, once all is checked
    except (ValueError, TypeError, FileNotFoundError) as e:
        ap.error(str(e))
    try:  # another job's folder, or unrelated files, first: they are no results to resume or replace
        holder = read_owner(out) if out.is_dir() else None
        if holder is None or holder.job != GENERALIZATION_JOB:
            check_folder(out, Owner(GENERALIZATION_JOB, {}), overwrite=a.overwrite, legacy=LEGACY_ENTRIES,
                         adopt_legacy=True)
    except OutputFolderError as e:
        ap.exit(2, f"{ap.prog}: error: {e}\n")
    spec_path = out / SPEC_FILE
    present = [e for e in RESULT_ENTRIES if (out / e).exists()]
    grows = False  # a resume whose configuration only adds seeds (seeds_grow)
    if a.resume or a.summarize:
        if not spec_path.is_file():
            ap.exit(2, f"{ap.prog}: error: {out} holds no generalisation benchmark ({SPEC_FILE} missing)\n")
        try:
            stored_spec = read_json_file(spec_path, "benchmark specification")
        except ResultFileError as e:
            ap.exit(2, f"{ap.prog}: error: {e}\n")
        new_spec = json.loads(json.dumps(cfg.spec()))
        grows = a.resume and seeds_grow(stored_spec, new_spec)
        if config_path is not None and stored_spec != new_spec and not grows:
            ap.exit(2, f"{ap.prog}: error: {spec_path} differs from {config_path}: the benchmark in {out} "
                       "has another budget or design (a resume may only add seeds to its groups); use "
                       "--overwrite or another --out\n")
    elif present and not a.overwrite:
        ap.exit(2, f"{ap.prog}: error: {out} holds a benchmark's results {present}: --resume it, or "
                   "--overwrite\n")
    # the folder is this benchmark's (owner.json: its specification's digest) and locked to the end;
    # --overwrite deletes the earlier results here, under the lock
    spec = json.loads(spec_path.read_text()) if a.resume or a.summarize else cfg.spec()
    try:
        held.append(claim_folder(out, GENERALIZATION_JOB, {"spec": digest_of(spec)}, overwrite=a.overwrite,
                                 resume=a.resume or a.summarize, legacy=LEGACY_ENTRIES, adopt_legacy=True,
                                 record=not a.summarize))
    except OutputFolderError as e:
        ap.exit(2, f"{ap.prog}: error: {e}\n")
    if grows:  # the finished runs are the same jobs; the folder now holds the grown benchmark
        held[-1].record({"spec": digest_of(cfg.spec())})
        print(f"{out}: the groups' seeds grow to {[g.seeds for g in cfg.learned]}; finished runs are kept",
              file=sys.stderr)
    jobs = make_jobs(cfg, out)
    command = "python -m experiments.generalization " + " ".join(sys.argv[1:] if argv is None else argv)
    recorded = _as_recorded(config_path) if config_path is not None else f"{SPEC_FILE} (stored in --out)"
    meta = {"command": command, "config": recorded, "machine": f"{platform.machine()}, "
            f"{os.cpu_count()} CPUs, {platform.processor() or platform.platform()}",
            "backend": backend.name, "workers": backend.workers, "jobs": len(jobs)}
    if a.summarize:
        meta["wall_time_s"] = float("nan")
        old = out / "summary.json"
        if old.is_file():  # the run's command and wall time stay; this command is recorded beside them
            try:
                before = read_json_file(old, "summary").get("meta", {})
            except (ResultFileError, AttributeError):  # a damaged output: replaced, nothing kept from it
                before = {}
            meta.update(wall_time_s=before.get("wall_time_s", meta["wall_time_s"]),
                        command=before.get("command", command), summarized_by=command)
            if config_path is None:
                meta["config"] = before.get("config", meta["config"])
        try:
            return write_outputs(cfg, jobs, out, meta)
        except (ResultFileError, SuiteFileError) as e:  # every input is read before the first write
            ap.exit(2, f"{ap.prog}: error: {e}\n")
    atomic_write_json(spec_path, cfg.spec())
    for sub in ("runs", "scripted", "ilc"):
        (out / sub).mkdir(exist_ok=True)
    from tqdm import tqdm

    t0 = time.perf_counter()
    bar = tqdm(total=len(jobs), desc="generalisation jobs", unit="job", file=sys.stderr)

    def progress(job: dict[str, Any], result: dict[str, Any], reused: bool) -> None:
        label = job.get("group", job.get("name", job.get("scenario")))
        extra = f" seed {job['seed']}" if job["kind"] == "learned" else ""
        bar.update(1)
        bar.write(f"{'kept' if reused else 'done'}: {job['kind']} {label}{extra}")
        if not reused:  # a partial summary after every finished job: committed results stay readable
            write_outputs(cfg, jobs, out, {**meta, "wall_time_s": time.perf_counter() - t0}, draw=False)

    run_jobs(run_generalization_job, jobs, backend, result_path=lambda j: Path(j["path"]),
             on_result=progress)
    bar.close()
    summary = write_outputs(cfg, jobs, out, {**meta, "wall_time_s": time.perf_counter() - t0})
    print(f"wrote {out}/summary.json, summary.md and figures")
    return summary


if __name__ == "__main__":
    main()
