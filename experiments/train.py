"""Train a SAC agent on HydroServo-v0.

    python -m experiments.train --agent {sac-residual,sac-residual-ref,sac} \
        (--scenario NAME | --family NAME) \
        --timesteps N --seed S --out DIR [--resume | --overwrite] [--tensorboard] \
        [--checkpoint-every N] [--hyperparams FILE] [--set NAME=VALUE ...] \
        [--scenario-set NAME=VALUE ...] [--algo sb3|sbx] [--curriculum START_WIDTH:RAMP_STEPS[:STAGES]]

Writes DIR/model.zip, DIR/config.json (the configuration, with the hyperparameters the model
holds), DIR/monitor.csv, periodic checkpoints in DIR/checkpoints/ (model, replay buffer and a
record of the run's identity) and, with --tensorboard, DIR/tb/. DIR belongs to one run: a fresh run
refuses a DIR that holds another run's files unless --overwrite (which deletes them); --resume
continues from this run's latest checkpoint (see agents/training.py and docs/training.md).
Hyperparameters: the agent's defaults (agents/hyperparams.py), then its section of --hyperparams
FILE (JSON: {"AGENT": {"NAME": VALUE, ...}}), then each --set NAME=VALUE (VALUE read as JSON,
else as a string). --scenario-set NAME=VALUE overrides a scenario field (e.g. duration=1.0).
--family NAME (hydro_env.families.FAMILY_NAMES, e.g. envelope-random) draws a new scenario at every
episode (domain randomisation); pair it with --set observation=deployable, so that the agent sees no
time or reference phase; --curriculum widens the family over training (hydro_env.curriculum).
--algo sbx trains on SBX (JAX; the extra [jax]) instead of SB3 (torch).
"""

from __future__ import annotations

import argparse
import json
import warnings
from typing import Any

from agents.cli_args import (
    OutPathError,
    add_algo_argument,
    check_in_file,
    check_out_dir,
    int_arg,
    require_modules,
    seed_arg,
    with_algo,
)
from agents.hyperparams import read_hyperparams_file
from agents.sac import AGENT_KINDS, agent_config
from agents.training import TIMESTEPS_MAX, RunFileError, RunMismatchError, train
from hydro_env.curriculum import WideningCurriculum
from hydro_env.families import FAMILY_NAMES
from hydro_env.scenarios import SCENARIOS, make_scenario


def parse_set(items: list[str], option: str = "--set") -> dict[str, Any]:
    """NAME=VALUE items as a dict; VALUE is read as JSON, else kept as a string."""
    out: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name:
            raise ValueError(f"{option} {item!r}: NAME=VALUE is wanted, e.g. {option} learning_rate=1e-3")
        try:
            out[name] = json.loads(text)
        except json.JSONDecodeError:
            out[name] = text
    return out


def parse_curriculum(text: str) -> WideningCurriculum:
    """``START_WIDTH:RAMP_STEPS[:STAGES]``, e.g. ``0.2:50000`` or ``0.1:60000:6``."""
    parts = text.split(":")
    try:
        if len(parts) not in (2, 3):
            raise ValueError
        kw: dict[str, Any] = {"start_width": float(parts[0]), "ramp_steps": int(parts[1])}
        if len(parts) == 3:
            kw["stages"] = int(parts[2])
    except ValueError:
        raise ValueError(f"--curriculum {text!r}: START_WIDTH:RAMP_STEPS[:STAGES] is wanted, e.g. "
                         "0.2:50000") from None
    return WideningCurriculum(**kw)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--agent", required=True, choices=sorted(AGENT_KINDS))
    where = ap.add_mutually_exclusive_group()
    where.add_argument("--scenario", default=None, choices=sorted(SCENARIOS), help="default: example3")
    where.add_argument("--family", default=None, choices=sorted(FAMILY_NAMES),
                       help="train on a new draw of this family every episode")
    ap.add_argument("--timesteps", type=int_arg(1, TIMESTEPS_MAX), default=20_000,
                    help=f"agent steps (10 ms each), at most {TIMESTEPS_MAX:,}")
    ap.add_argument("--seed", type=seed_arg, default=0)
    ap.add_argument("--out", required=True)
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--resume", action="store_true", help="continue the run in --out")
    mode.add_argument("--overwrite", action="store_true", help="delete the run in --out first")
    ap.add_argument("--tensorboard", action="store_true")
    ap.add_argument("--checkpoint-every", type=int_arg(0), default=5_000, help="agent steps; 0: none")
    ap.add_argument("--hyperparams", metavar="FILE", help="JSON file of hyperparameter overrides")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="one hyperparameter override (repeatable), after --hyperparams")
    ap.add_argument("--scenario-set", action="append", default=[], metavar="NAME=VALUE",
                    help="one scenario override (repeatable), e.g. duration=1.0")
    ap.add_argument("--no-progress", action="store_true")
    add_algo_argument(ap)
    ap.add_argument("--curriculum", default=None, metavar="START_WIDTH:RAMP_STEPS[:STAGES]",
                    help="with --family: widen the family from START_WIDTH (0-1) of every range to the "
                         "whole family over RAMP_STEPS agent steps, in STAGES steps (default 8)")
    a = ap.parse_args(argv)
    try:
        out = check_out_dir(a.out, option="--out", create=False)
        if a.hyperparams:
            check_in_file(a.hyperparams, option="--hyperparams")
        sections = read_hyperparams_file(a.hyperparams, list(AGENT_KINDS)) if a.hyperparams else {}
        sections = with_algo(sections, a.algo, [a.agent])
        config = agent_config(a.agent, sections, parse_set(a.set))
        if config.algo == "sbx":  # from --hyperparams or --set too, not only --algo
            require_modules({"sbx": "algo = 'sbx'", "jax": "algo = 'sbx'"})
        overrides = parse_set(a.scenario_set, "--scenario-set")
        curriculum = None if a.curriculum is None else parse_curriculum(a.curriculum)
        scenario = a.scenario or (None if a.family else "example3")
        if overrides and scenario is not None:  # refuse a bad field now, not after the folder is touched
            make_scenario(scenario, **overrides)
    except (OutPathError, FileNotFoundError, ValueError, TypeError) as e:
        ap.error(str(e))
    # train's notices (a stale temporary removed, ...) as one line each, not the warning and its
    # source line
    formatwarning = warnings.formatwarning
    warnings.formatwarning = lambda message, *args, **kwargs: f"{ap.prog}: warning: {message}\n"
    try:
        model = train(a.agent, scenario, a.timesteps, a.seed, out, resume=a.resume, overwrite=a.overwrite,
                      checkpoint_every=a.checkpoint_every, tensorboard=a.tensorboard,
                      progress_bar=not a.no_progress, config=config, scenario_overrides=overrides,
                      family=a.family, curriculum=curriculum)
    except (FileExistsError, FileNotFoundError, RunFileError, RunMismatchError, ValueError, TypeError) as e:
        ap.exit(2, f"{ap.prog}: error: {e}\n")
    finally:
        warnings.formatwarning = formatwarning
    if model.get_env() is not None:
        model.get_env().close()  # the Monitor's log file, now rather than at garbage collection
    print(f"saved {out}/model.zip")


if __name__ == "__main__":
    main()
