"""How much reference correction C1 tolerates: uniform random residual actions on the reference
channel, for a few correction sizes and filter bandwidths (the probe behind the choice of 0.3 mm at
2 Hz in agents/hyperparams.py).

    python -m experiments.studies.probe_residual [--scenarios example3 mismatch] [--seed 0] [--out FILE.json]

Prints, per setting, Az of the true error over the scenario's steady window and the episode's end.

A finished study; its story is told in ``docs/learning.md``.
"""

from __future__ import annotations

import argparse

import numpy as np

from agents.cli_args import out_file_arg, seed_arg
from agents.evaluation import evaluate_residual
from agents.residual import make_residual_env
from hydro_env.atomic import atomic_write_json
from hydro_env.scenarios import SCENARIOS

SETTINGS = ((1e-3, 5.0), (3e-4, 2.0), (1e-4, 2.0))  # (correction amplitude [m], filter [Hz])


def main(argv: list[str] | None = None) -> dict[str, dict[str, float]]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", nargs="+", default=["example3", "mismatch"], choices=sorted(SCENARIOS))
    ap.add_argument("--seed", type=seed_arg, default=0)
    ap.add_argument("--out", type=out_file_arg, default=None, help="result JSON (checked before the probe)")
    a = ap.parse_args(argv)
    out: dict[str, dict[str, float]] = {}
    for scen in a.scenarios:
        base = make_residual_env(scen, channel="reference")
        c1, _ = evaluate_residual(base, None, [a.seed])
        out[scen] = {"C1": c1[0]["Az"]}
        print(f"{scen}: C1 alone Az = {c1[0]['Az']:.2e} m")
        for amp, hz in SETTINGS:
            env = make_residual_env(scen, channel="reference",
                                    residual_kwargs={"ref_amplitude": amp, "ref_filter_hz": hz})
            rng = np.random.default_rng(a.seed)
            m, _ = evaluate_residual(env, lambda obs, rng=rng: rng.uniform(-1.0, 1.0, 1), [a.seed])
            out[scen][f"{amp * 1e3:g} mm, {hz:g} Hz"] = m[0]["Az"]
            print(f"  random corrections of {amp * 1e3:g} mm through {hz:g} Hz: Az = {m[0]['Az']:.2e} m"
                  f"{' (bounds left)' if m[0]['violated'] else ''}")
    if a.out:
        atomic_write_json(a.out, {"seed": a.seed, "Az_m": out})
    return out


if __name__ == "__main__":
    main()
