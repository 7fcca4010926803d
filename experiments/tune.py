"""Hyperparameter search for the learned agents with Optuna, on one machine or a Ray cluster.

    python -m experiments.tune --agent sac-residual-ref (--scenario mismatch | --family NAME) --trials 20 \\
        --timesteps 6000 --storage sqlite:///out/tune/study.db --out out/tune [--seeds 2] \\
        [--backend process|ray] [--workers 2] [--study-name NAME] [--eval-seeds 2] [--overwrite]

- **Family**: with ``--family NAME`` (hydro_env.families.FAMILY_NAMES) every training episode draws
  a new scenario, the agents observe the "deployable" layout (no time, no reference phase), and the
  evaluation episodes are held-out draws of the family (draw and noise from the evaluation seed).
- **Objective**: the mean evaluation Az (m, steady window, held-out evaluation seeds 20000...) over
  ``--seeds`` K >= 2 training seeds (rl-zoo3 tunes on one seed per trial, rl-zoo3 issue #40, which
  rewards lucky seeds). Lower is better.
- **Pruning**: the K runs train side by side in ``--evaluations`` chunks; after each chunk the mean Az
  so far is reported to the trial and Optuna's median pruner may stop it.
- **Search space** (:func:`suggest`): learning rate, batch size, gamma, tau, network size, target
  entropy and, for the residual agents, the reference correction's size and filter and the voltage
  channel's authority.
- **Storage**: an Optuna RDB URL (``sqlite:///path.db`` for one machine, ``postgresql://...`` for
  many) or ``journal:PATH`` for Optuna's journal file (safe for several processes on one file
  system, e.g. an NFS home of a cluster). Several processes or machines that name the same
  ``--storage`` and ``--study-name`` share one study. ``--trials`` is the study's total of finished
  trials: a restarted or second process adds trials until it is reached. Default: a journal file in
  ``--out``.
- **Output**: ``DIR/best_hyperparams.json`` in the format of ``experiments.train --hyperparams`` (and of
  the benchmarks' ``--hyperparams``), and ``DIR/trials.json`` with every trial.
- **Identity**: a study records what its trials measure (:func:`study_identity`: agent, scenario or
  family, budget, SAC backend, seeds, base hyperparameters) in the storage and in ``DIR/owner.json``
  (agents.output_folder); a study or ``--out`` of another agent or budget is refused (``--overwrite``
  deletes another study's ``--out`` and its default journal), so that trials of two budgets never
  share a study. The processes of one study share ``--out`` and take turns writing its files.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path
from typing import Any

from agents.cli_args import (
    TIMESTEPS_MAX,
    OutPathError,
    add_algo_argument,
    check_in_file,
    check_out_dir,
    int_arg,
    require_modules,
    seed_arg,
    with_algo,
)
from agents.job_backend import add_backend_arguments, backend_from_args, run_jobs
from agents.output_folder import OutputFolderError, Owner, check_folder, claim_folder
from hydro_env.atomic import atomic_write_json

TUNE_EVAL_SEED0 = 20_000      # evaluation seeds of tuning: apart from the benchmark's 10000...
DEFAULT_TRAIN_SEED0 = 100     # training seeds of tuning: apart from the benchmark's 0-4
STORAGE_TIMEOUT_S = 5         # an RDB server that does not answer is refused after this
TUNE_JOB = "tune"
TUNE_ENTRIES = ("study.log", "best_hyperparams.json", "trials.json")  # a folder's before owner.json
IDENTITY_ATTR = "identity"    # the study's user attribute that records what its trials measure
WRITE_WAIT_S = 60.0           # processes of one study take turns writing its --out


def suggest(trial: Any, agent: str) -> dict[str, Any]:
    """One point of the search space, as overrides of the agent's configuration."""
    p: dict[str, Any] = {
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 3e-3, log=True),
        "batch_size": trial.suggest_categorical("batch_size", [64, 128, 256, 512]),
        "gamma": trial.suggest_categorical("gamma", [0.95, 0.98, 0.99]),
        "tau": trial.suggest_float("tau", 1e-3, 5e-2, log=True),
        "net_arch": [trial.suggest_categorical("net_width", [32, 64, 128, 256])] * 2,
        "target_entropy": trial.suggest_float("target_entropy", -6.0, -0.5),
    }
    if agent != "sac":
        p["reference_amplitude_error_scales"] = trial.suggest_float(
            "reference_amplitude_error_scales", 1.0, 10.0, log=True)
        p["reference_filter_hz"] = trial.suggest_float("reference_filter_hz", 0.5, 5.0, log=True)
    if agent == "sac-residual":
        p["voltage_authority_factor"] = trial.suggest_float("voltage_authority_factor", 0.3, 3.0, log=True)
    return p


def open_storage(url: str) -> Any:
    """An Optuna storage for ``url``; a URL that cannot be opened raises ValueError within seconds."""
    import optuna
    from optuna.storages.journal import JournalFileBackend, JournalStorage

    if not isinstance(url, str) or not url:
        raise ValueError(f"storage = {url!r} must be an RDB URL (sqlite:///PATH, postgresql://...) or "
                         "journal:PATH")
    if url.startswith("journal:"):
        path = Path(url[len("journal:"):])
        try:
            check_out_dir(path.parent, option="--storage", create=False)
            return JournalStorage(JournalFileBackend(str(path)))
        except (OutPathError, OSError) as e:
            raise ValueError(f"--storage {url!r} cannot be opened: {e}") from None
    if "://" not in url:
        raise ValueError(f"--storage {url!r} is not a URL: use sqlite:///PATH, postgresql://..., "
                         "mysql://... or journal:PATH")
    engine_kwargs: dict[str, Any] = {}
    if not url.startswith("sqlite"):  # network databases: fail fast instead of waiting on TCP
        engine_kwargs = {"connect_args": {"connect_timeout": STORAGE_TIMEOUT_S}}
    elif url.startswith("sqlite:///"):
        db = Path(url[len("sqlite:///"):])
        try:
            check_out_dir(db.parent if str(db.parent) else Path("."), option="--storage", create=False)
        except OutPathError as e:
            raise ValueError(f"--storage {url!r} cannot be opened: {e}") from None
    try:
        return optuna.storages.RDBStorage(url, engine_kwargs=engine_kwargs)
    except Exception as e:  # sqlalchemy raises many kinds (ArgumentError, OperationalError, ImportError)
        raise ValueError(f"--storage {url!r} cannot be opened: {type(e).__name__}: {e}") from None


def trial_objective(trial: Any, spec: dict[str, Any]) -> float:
    """Train ``spec['seeds']`` runs of one hyperparameter point in chunks; mean evaluation Az."""
    import numpy as np
    import optuna

    from agents.evaluation import evaluate_residual, sb3_actor
    from agents.sac import agent_config, make_agent
    from agents.training import make_training_env, resolve_config

    agent = spec["agent"]
    overrides = suggest(trial, agent)
    if spec.get("family") is not None:  # what a deployed policy has: no time, no reference phase
        overrides["observation"] = "deployable"
    config = agent_config(agent, spec.get("sections"), overrides)
    eval_seeds = [TUNE_EVAL_SEED0 + i for i in range(spec["eval_seeds"])]
    runs = []
    for s in spec["train_seeds"]:
        env = make_training_env(agent, spec["scenario"], config, spec["scenario_overrides"],
                                family=spec.get("family"))
        model = make_agent(agent, env, s, resolve_config(config, env))
        eval_env = make_training_env(agent, spec["scenario"], config, spec["scenario_overrides"],
                                     family=spec.get("family"))
        runs.append((model, eval_env))
    chunk = max(1, spec["timesteps"] // spec["evaluations"])
    done = 0
    az = math.inf
    for step in range(spec["evaluations"]):
        n = chunk if step < spec["evaluations"] - 1 else spec["timesteps"] - done
        for model, _ in runs:
            model.learn(n, reset_num_timesteps=False, progress_bar=False)
        done += n
        azs = []
        for model, eval_env in runs:
            metrics, _ = evaluate_residual(eval_env, sb3_actor(model), eval_seeds)
            azs.append(float(np.mean([m["Az"] for m in metrics])))
        az = float(np.mean(azs))
        if not math.isfinite(az):
            raise optuna.TrialPruned(f"non-finite Az {az} after {done} steps")
        trial.report(az, done)
        trial.set_user_attr(f"az_per_seed@{done}", azs)
        if trial.should_prune():
            raise optuna.TrialPruned(f"Az {az:.3e} after {done} steps")
    # the backend too, so that --hyperparams FILE trains on the backend the trial was measured on
    trial.set_user_attr("config", {**overrides, "algo": config.algo})
    return az


def tune_worker(job: dict[str, Any]) -> dict[str, Any]:
    """One worker of a study: trials until the study holds ``job['trials']`` finished ones."""
    import optuna
    from optuna.study import MaxTrialsCallback
    from optuna.trial import TrialState

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = open_storage(job["storage"])
    sampler = optuna.samplers.TPESampler(seed=job["sampler_seed"], n_startup_trials=job["startup"])
    pruner = optuna.pruners.MedianPruner(n_startup_trials=job["startup"], n_warmup_steps=1)
    study = optuna.load_study(study_name=job["study_name"], storage=storage, sampler=sampler,
                              pruner=pruner)
    stop = MaxTrialsCallback(job["trials"], states=(TrialState.COMPLETE, TrialState.PRUNED))
    before = _finished(study)
    if before < job["trials"]:
        study.optimize(lambda tr: trial_objective(tr, job["spec"]), callbacks=[stop],
                       catch=(ValueError, FloatingPointError), gc_after_trial=True)
    return {"worker": job["worker"], "trials_run": _finished(study) - before}


def _finished(study: Any) -> int:
    """Trials of ``study`` that count towards ``--trials``: completed or pruned."""
    from optuna.trial import TrialState

    return sum(t.state in (TrialState.COMPLETE, TrialState.PRUNED) for t in study.get_trials(deepcopy=False))


def study_identity(name: str, spec: dict[str, Any]) -> dict[str, Any]:
    """What a study's trials measure: its agent, scenario or family, budget, SAC backend and the
    rest of the objective (seeds, evaluations, base hyperparameters, scenario overrides). Not the
    number of trials, the workers or the sampler's startup: a study may grow and be shared."""
    sections = spec["sections"] or {}
    algo = (sections.get(spec["agent"]) or {}).get("algo", "sb3")
    return {"study_name": name, "algo": algo, **spec}


def check_study(storage: Any, url: str, name: str, identity: dict[str, Any]) -> None:
    """Refuse (ValueError, one line) a study ``name`` in ``storage`` that measures something else than
    ``identity`` or that records no identity but holds trials (an older one: unverifiable)."""
    import optuna

    try:
        study = optuna.load_study(study_name=name, storage=storage)
    except KeyError:
        return  # no such study yet
    recorded = study.user_attrs.get(IDENTITY_ATTR)
    if recorded is None:
        n = len(study.get_trials(deepcopy=False))
        if n:
            raise ValueError(f"study {name!r} in {url} holds {n} trials but records no identity (agent, "
                             "budget, backend): choose another --study-name or --out")
        return
    diffs = Owner(TUNE_JOB, identity).differences(Owner(TUNE_JOB, recorded))
    if diffs:
        raise ValueError(f"study {name!r} in {url} measures another configuration ({'; '.join(diffs)}): "
                         "choose another --study-name or --out")


def _inside(url: str, out: Path) -> bool:
    """Whether the storage file of ``url`` (journal:PATH, sqlite:///PATH) lies in ``out``."""
    for prefix in ("journal:", "sqlite:///"):
        if url.startswith(prefix):
            return Path(url[len(prefix):]).absolute().is_relative_to(out.absolute())
    return False


def best_hyperparams(study: Any, agent: str) -> dict[str, dict[str, Any]]:
    """The best trial's overrides in the ``--hyperparams`` file format."""
    return {agent: study.best_trial.user_attrs["config"]}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    from agents.sac import AGENT_KINDS
    from hydro_env.families import FAMILY_NAMES
    from hydro_env.scenarios import SCENARIOS

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--agent", required=True, choices=sorted(AGENT_KINDS))
    ap.add_argument("--scenario", default=None, choices=sorted(SCENARIOS))
    ap.add_argument("--family", default=None, choices=sorted(FAMILY_NAMES),
                    help="train on a new draw of this family every episode")
    ap.add_argument("--trials", type=int_arg(1), required=True, help="finished trials in the study")
    ap.add_argument("--timesteps", type=int_arg(10, TIMESTEPS_MAX), required=True,
                    help="agent steps per training run")
    ap.add_argument("--seeds", type=int_arg(2), default=2, help="training seeds per trial (>= 2)")
    ap.add_argument("--seed0", type=seed_arg, default=DEFAULT_TRAIN_SEED0, help="first training seed")
    ap.add_argument("--eval-seeds", type=int_arg(1), default=2, help="evaluation episodes per model")
    ap.add_argument("--evaluations", type=int_arg(1, 100), default=4,
                    help="intermediate evaluations per trial (pruning points)")
    ap.add_argument("--startup-trials", type=int_arg(0), default=4,
                    help="random trials before TPE and the pruner start")
    ap.add_argument("--storage", default=None, help="RDB URL or journal:PATH (default: journal in --out)")
    ap.add_argument("--study-name", default=None, help="default: AGENT-SCENARIO")
    ap.add_argument("--hyperparams", type=Path, default=None,
                    help="a hyperparameter file whose values are the base of every trial")
    ap.add_argument("--quick", action="store_true", help="short episodes (3 s), for smoke tests")
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--overwrite", action="store_true",
                    help="delete the output (and the default journal's study) of another study in --out")
    add_backend_arguments(ap, workers=1)
    add_algo_argument(ap)
    a = ap.parse_args(argv)
    if (a.scenario is None) == (a.family is None):
        ap.error("give exactly one of --scenario NAME or --family NAME")
    try:  # every input before the folder or a storage is touched: a refused call creates nothing
        backend = backend_from_args(a)
        out = check_out_dir(a.out, create=False)
        require_modules({"optuna": "experiments.tune",
                         **({"ray": "--backend ray"} if a.backend == "ray" else {})})
        sections = None
        if a.hyperparams is not None:
            from agents.hyperparams import read_hyperparams_file

            check_in_file(a.hyperparams, option="--hyperparams")
            sections = read_hyperparams_file(a.hyperparams, sorted(AGENT_KINDS))
        sections = with_algo(sections, a.algo, [a.agent]) if a.algo else sections
    except (ValueError, OSError) as e:  # OutPathError is a ValueError
        ap.error(str(e))
    name = a.study_name or f"{a.agent}-{a.scenario or a.family}"
    overrides = {"duration": 3.0, "steady_window": (1.5, 3.0)} if a.quick else {}
    spec = {"agent": a.agent, "scenario": a.scenario, "family": a.family, "timesteps": a.timesteps,
            "sections": sections,
            "train_seeds": [a.seed0 + i for i in range(a.seeds)], "eval_seeds": a.eval_seeds,
            "evaluations": a.evaluations, "scenario_overrides": overrides}
    owner = Owner(TUNE_JOB, study_identity(name, spec))
    storage_url = a.storage or f"journal:{out / 'study.log'}"  # default: a journal in --out
    later = _inside(storage_url, out)  # a storage file in --out is opened once --out exists
    try:
        check_folder(out, owner, overwrite=a.overwrite, legacy=TUNE_ENTRIES)
        storage = None if later else open_storage(storage_url)
        if storage is not None:
            check_study(storage, storage_url, name, owner.identity)
        # created, cleared (--overwrite) and recorded here; released while the trials run, so that
        # other processes of this study (same --out, shared storage) can take part
        claim_folder(out, TUNE_JOB, owner.identity, overwrite=a.overwrite, legacy=TUNE_ENTRIES,
                     wait_s=WRITE_WAIT_S).release()
        if storage is None:
            storage = open_storage(storage_url)
            check_study(storage, storage_url, name, owner.identity)
    except ValueError as e:  # OutputFolderError is a ValueError
        ap.error(str(e))
    import optuna

    study = optuna.create_study(study_name=name, storage=storage, direction="minimize", load_if_exists=True)
    if IDENTITY_ATTR not in study.user_attrs:
        study.set_user_attr(IDENTITY_ATTR, owner.identity)
    jobs = [{"worker": w, "storage": storage_url, "study_name": name, "trials": a.trials,
             "sampler_seed": w, "startup": a.startup_trials, "spec": spec}
            for w in range(backend.workers)]
    study = optuna.load_study(study_name=name, storage=storage)
    if _finished(study) < a.trials:  # one worker per CPU; each runs trials until the study is full
        run_jobs(tune_worker, jobs, backend)
    trials = [{"number": t.number, "state": t.state.name, "value": t.value, "params": t.params,
               "intermediate": {str(k): v for k, v in t.intermediate_values.items()}}
              for t in study.get_trials(deepcopy=False)]
    result = {"study_name": name, "storage": storage_url, "agent": a.agent, "scenario": a.scenario,
              "family": a.family, "objective": "mean evaluation Az (m) over training seeds", "spec": spec,
              "trials": trials}
    complete = [t for t in trials if t["state"] == "COMPLETE"]
    try:
        claim = claim_folder(out, TUNE_JOB, owner.identity, legacy=TUNE_ENTRIES, wait_s=WRITE_WAIT_S)
    except OutputFolderError as e:  # another job took the folder while the trials ran
        ap.exit(2, f"{ap.prog}: error: {e}\n")
    with claim:
        if complete:
            best = best_hyperparams(study, a.agent)
            atomic_write_json(out / "best_hyperparams.json", best)
            result["best"] = {"value": study.best_value, "hyperparams": best}
            print(f"best trial {study.best_trial.number}: mean Az {study.best_value:.3e} m; "
                  f"wrote {out / 'best_hyperparams.json'}")
        else:
            print("no trial completed (all pruned or failed): no best_hyperparams.json", file=sys.stderr)
        atomic_write_json(out / "trials.json", result)
    return result

if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    main()
