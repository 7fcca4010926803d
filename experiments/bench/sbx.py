"""``sac_sbx_speedup``: the training steps/s of SAC-residual-ref on example3 with SBX (JAX) over
Stable-Baselines3 (torch), at the benchmark's hyperparameters (the agent's defaults: [64, 64],
batch 256, one gradient step per 10 ms agent step), one thread each, after the warm-up.

- Each backend first fills the buffer for ``learning_starts`` steps and takes ``sbx_warm_steps``
  training steps (JAX compiles its jitted update and action functions there). Each of
  ``sbx_repeats`` repeats then times ``sbx_timesteps`` training steps on both backends back to back
  (which one goes first alternates), and the figure is the median of the repeats' ratios: a ratio
  of two runs seconds apart cancels the machine's slower and faster minutes, which moved a ratio of
  the two backends' medians over 3 repeats between 2.48 and 3.40 for the same code. The ratios'
  range and the per-backend medians are reported beside it.
- ``sbx_jit_compile_s``: the wall time of SBX's first training step (compiling the update and the
  action sampling) minus the median time of one step after it.
- ``sbx_multi_step``: the same with ``train_freq = gradient_steps = 10`` (ten updates every ten
  steps, the same update-to-data ratio; SBX runs the ten updates as one jitted loop), for both
  backends, and what each figure means for the learning benchmark (30 runs of 20,000 steps on
  2 workers).

All None, with a note, when SBX is not installed (``pip install -e ".[jax]"``) or the budget has
``sbx_timesteps = 0`` (the tiny one).
"""

from __future__ import annotations

import importlib.util
import time
from typing import Any

from experiments.bench.common import FULL, Budget, median

BENCHMARK_RUNS = 30          # the learning benchmark: 2 scenarios x 3 agents x 5 seeds
BENCHMARK_STEPS = 20_000     # agent steps per run
BENCHMARK_WORKERS = 2


def _model(algo: str, multi: bool) -> Any:
    from agents.sac import agent_config, make_agent
    from agents.training import make_training_env

    over: dict[str, Any] = {"algo": algo}
    if multi:
        over.update(train_freq=10, gradient_steps=10)
    cfg = agent_config("sac-residual-ref", overrides=over)
    env = make_training_env("sac-residual-ref", "example3", cfg)
    return make_agent("sac-residual-ref", env, seed=0, config=cfg)


def _learn_s(model: Any, steps: int) -> float:
    t0 = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return time.perf_counter() - t0


def _throughputs(budget: Budget, multi: bool) -> dict[str, Any]:
    """Steps/s of each backend (alternating repeats) and SBX's first-step (compile) time."""
    models = {algo: _model(algo, multi) for algo in ("sb3", "sbx")}
    first: dict[str, float] = {}
    for algo, m in models.items():
        m.learn(m.learning_starts)  # the buffer, no update yet
        first[algo] = _learn_s(m, m.train_freq.frequency)  # the first update: JAX compiles here
        _learn_s(m, budget.sbx_warm_steps)
    walls: dict[str, list[float]] = {"sb3": [], "sbx": []}
    for k in range(budget.sbx_repeats):
        for algo in ("sbx", "sb3") if k % 2 == 0 else ("sb3", "sbx"):
            walls[algo].append(_learn_s(models[algo], budget.sbx_timesteps))
    ratios = [b / x for b, x in zip(walls["sb3"], walls["sbx"], strict=True)]
    rate = {a: budget.sbx_timesteps / median(w) for a, w in walls.items()}
    step_s = {a: median(w) / budget.sbx_timesteps for a, w in walls.items()}
    freq = models["sbx"].train_freq.frequency
    return {"steps_per_s": rate, "speedup": median(ratios), "pair_ratios": ratios,
            "pair_ratio_range": [min(ratios), max(ratios)],
            "ratio_of_medians": rate["sbx"] / rate["sb3"],
            "first_update_s": first, "compile_s": first["sbx"] - freq * step_s["sbx"],
            "walls_s": walls, "train_freq": freq, "gradient_steps": models["sbx"].gradient_steps}


def bench_sbx(budget: Budget = FULL) -> dict[str, Any]:
    none = {"sac_sbx_speedup": None, "sbx_jit_compile_s": None}
    if budget.sbx_timesteps == 0:
        return {**none, "sbx_note": "not measured on this budget (sbx_timesteps = 0)"}
    if importlib.util.find_spec("sbx") is None:
        return {**none, "sbx_note": "SBX is not installed: pip install -e \".[jax]\""}
    import agents.sbx_sac  # noqa: F401  (first: it asks XLA for one thread before JAX loads)

    one = _throughputs(budget, multi=False)
    out: dict[str, Any] = {
        "sac_sbx_speedup": one["speedup"], "sbx_jit_compile_s": one["compile_s"],
        "sbx": {"agent": "sac-residual-ref", "scenario": "example3", "timesteps": budget.sbx_timesteps,
                "repeats": budget.sbx_repeats, "warm_steps": budget.sbx_warm_steps, **one}}
    if budget.sbx_multi_step:
        multi = _throughputs(budget, multi=True)
        run_steps = BENCHMARK_RUNS * BENCHMARK_STEPS / BENCHMARK_WORKERS  # steps per worker
        hours = {f"{a}_{mode}": run_steps / r["steps_per_s"][a] / 3600.0
                 for mode, r in (("1x1", one), ("10x10", multi)) for a in ("sb3", "sbx")}
        out["sbx_multi_step"] = {
            **multi, "sbx_10x10_over_sbx_1x1": multi["steps_per_s"]["sbx"] / one["steps_per_s"]["sbx"],
            "sbx_10x10_over_sb3_1x1": multi["steps_per_s"]["sbx"] / one["steps_per_s"]["sb3"],
            "benchmark_training_hours": hours,
            "benchmark_note": f"{BENCHMARK_RUNS} runs x {BENCHMARK_STEPS} steps on {BENCHMARK_WORKERS} "
                              "workers, training only (evaluation and scripted controllers not counted)"}
    return out
