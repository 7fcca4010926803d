"""Train a SAC agent on HydroServo-v0.

    python -m experiments.train --agent {sac-residual,sac-residual-ref,sac} --scenario NAME \
        --timesteps N --seed S --out DIR [--resume] [--tensorboard] [--checkpoint-every N]

Writes DIR/model.zip, DIR/config.json (the exact configuration), DIR/monitor.csv, periodic
checkpoints in DIR/checkpoints/ (model and replay buffer) and, with --tensorboard, DIR/tb/.
--resume continues from the latest checkpoint in DIR (see the README for what is and is not
bit-identical to an uninterrupted run).
"""

from __future__ import annotations

import argparse

from agents.training import AGENTS, train
from hydro_env.scenarios import SCENARIOS


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--agent", required=True, choices=sorted(AGENTS))
    ap.add_argument("--scenario", default="example3", choices=sorted(SCENARIOS))
    ap.add_argument("--timesteps", type=int, default=20_000, help="agent steps (10 ms each)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", required=True)
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--tensorboard", action="store_true")
    ap.add_argument("--checkpoint-every", type=int, default=5_000)
    ap.add_argument("--no-progress", action="store_true")
    a = ap.parse_args(argv)
    if a.timesteps <= 0:
        ap.error(f"--timesteps = {a.timesteps} is outside the allowed range [1, inf)")
    train(a.agent, a.scenario, a.timesteps, a.seed, a.out, resume=a.resume,
          checkpoint_every=a.checkpoint_every, tensorboard=a.tensorboard,
          progress_bar=not a.no_progress)
    print(f"saved {a.out}/model.zip")


if __name__ == "__main__":
    main()
