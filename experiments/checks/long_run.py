"""A million steps of HydroServo-v0 under random actions, with the process memory sampled.

    python -m experiments.checks.long_run [--steps 1000000] [--scenario example3] [--seed 0] [--out FILE.json]

Prints the resident set size every tenth of the run: it must stay flat (no growth with steps).
Episodes that end are reset with the next seed; actions are uniform in [-1.2, 1.2] (out-of-range
values exercise the saturation).
"""

from __future__ import annotations

import argparse
import gc
import os
import time

import gymnasium as gym
import numpy as np

import hydro_env  # noqa: F401
from agents.cli_args import int_arg, out_file_arg, seed_arg
from hydro_env.atomic import atomic_write_json


def rss_mib() -> float:
    with open(f"/proc/{os.getpid()}/statm") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int_arg(10), default=1_000_000, help="steps to run (>= 10)")
    ap.add_argument("--scenario", default="example3")
    ap.add_argument("--seed", type=seed_arg, default=0)
    ap.add_argument("--out", type=out_file_arg, default=None, help="result JSON (checked before the run)")
    a = ap.parse_args(argv)
    env = gym.make("HydroServo-v0", scenario=a.scenario)
    rng = np.random.default_rng(a.seed)
    env.reset(seed=a.seed)
    episodes, samples, every = 1, [], max(a.steps // 10, 1)
    actions = rng.uniform(-1.2, 1.2, size=(every, 1)).astype(np.float32)
    t0 = time.perf_counter()
    for k in range(a.steps):
        _, r, terminated, truncated, _ = env.step(actions[k % every])
        if not np.isfinite(r):
            raise RuntimeError(f"non-finite reward at step {k}")
        if terminated or truncated:
            env.reset(seed=a.seed + episodes)
            episodes += 1
        if (k + 1) % every == 0:
            gc.collect()
            samples.append({"step": k + 1, "rss_mib": round(rss_mib(), 2),
                            "elapsed_s": round(time.perf_counter() - t0, 2)})
            print(f"step {k + 1:>9d}  rss {samples[-1]['rss_mib']:8.2f} MiB  "
                  f"{samples[-1]['elapsed_s']:7.1f} s  episodes {episodes}", flush=True)
    first, last = samples[0]["rss_mib"], samples[-1]["rss_mib"]
    result = {"steps": a.steps, "scenario": a.scenario, "episodes": episodes, "samples": samples,
              "rss_growth_mib": round(last - first, 2),
              "us_per_step": 1e6 * samples[-1]["elapsed_s"] / a.steps}
    print(f"memory from {first} to {last} MiB over {a.steps} steps ({episodes} episodes), "
          f"{result['us_per_step']:.1f} us/step")
    if a.out:
        atomic_write_json(a.out, result)
    return result


if __name__ == "__main__":
    main()
