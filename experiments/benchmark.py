"""Scripted against learned: C1, PID, both C1-residual channels and pure SAC.

    python -m experiments.benchmark --out DIR [--quick] [--timesteps N] [--seeds K] [--workers W]
        [--eval-seeds E] [--scenarios NAME ...] [--hyperparams FILE] [--supervised-rows]
        [--overwrite | --resume] [--replot]
        [--backend process|ray] [--address auto|HOST:PORT] [--max-retries R]

For each scenario (example3 and the friction/parameter mismatch scenario by default), every learned
agent is trained with K seeds (0..K-1) under one budget, then every controller is evaluated on the
same held-out evaluation seeds (10_000 + i), which training never uses (training resets with its own
seed once and then continues that generator). Writes DIR/summary.json, DIR/benchmark.md, plots
(learning curves, error traces on the first evaluation seed, Az with 95 % confidence intervals) and
DIR/runs/<scenario>/<agent>/seed<S>/ (config, monitor, model). Statistics: for a learned agent the
mean over evaluation seeds per training seed, then mean and 95 % CI (Student t) over training
seeds; for a scripted controller the CI is over evaluation seeds.

The budget is one frozen ``Budget``; every agent's hyperparameters are one frozen configuration
(``agents.hyperparams``), built once here from the defaults, the quick overrides (``--quick``) and
``--hyperparams FILE`` (JSON, ``{"AGENT": {"NAME": VALUE}}``), and passed to each training run. A DIR
that holds a benchmark's results is refused unless ``--overwrite`` (which deletes DIR/runs,
summary.json and benchmark.md first) or ``--resume``: each finished training run keeps its result in
``runs/.../job_result.json``, and a resumed benchmark (the same budget and configurations, checked
against ``DIR/benchmark_spec.json``) runs only the jobs without one. The training runs are dispatched
through ``agents.job_backend`` (``--backend process``, the default, or ``ray``); the figures do not
depend on the backend.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.cli_args import (
    TIMESTEPS_MAX,
    add_algo_argument,
    check_in_file,
    check_out_dir,
    int_arg,
    require_modules,
    with_algo,
)
from agents.figures import save_figure
from agents.hyperparams import SACConfig, check_int, read_hyperparams_file
from agents.job_backend import Backend, add_backend_arguments, run_jobs
from agents.learning_curves import learning_curves
from agents.output_folder import ClaimedFolder, OutputFolderError, check_job, claim_folder, digest_of
from agents.sac import AGENT_KINDS, agent_config
from agents.suite_evaluation import EVAL_SEED0
from agents.supervisor import STAT_KEYS, SupervisedEnv, SupervisorConfig
from hydro_env.atomic import atomic_write_json, atomic_write_text
from hydro_env.metrics import INDEX_KEYS
from hydro_env.scenarios import SCENARIOS as ALL_SCENARIOS
from hydro_env.validation import check_choice

SCENARIOS = ("example3", "mismatch")
LEARNED = tuple(AGENT_KINDS)
SCRIPTED = ("C1", "PID")
QUICK_OVERRIDES = {"duration": 3.0, "steady_window": (1.5, 3.0)}
# --quick: a warm-up and critic-only phase short enough for a 300-step run to move the actor
QUICK_HYPERPARAMS = {"learning_starts": 100, "actor_delay": 100}
RESULT_ENTRIES = ("runs", "summary.json", "benchmark.md", "benchmark_spec.json")
SPEC_FILE = "benchmark_spec.json"   # the budget and configurations a resumed benchmark must match
BENCHMARK_JOB = "benchmark"
# a folder's entries before owner.json: the results and the figures (agents.output_folder's legacy)
LEGACY_ENTRIES = (*RESULT_ENTRIES, "learning_curves_*.png", "errors_*.png", "az_*.png")
JOB_RESULT = "job_result.json"      # a finished training run's result, in its run directory
SUPERVISED = " (supervised)"        # the suffix of a learned row under the safety supervisor


@dataclass(frozen=True)
class Budget:
    """The benchmark's budget: agent steps per run, training seeds 0..seeds-1, evaluation seeds
    EVAL_SEED0..EVAL_SEED0+eval_seeds-1, parallel training processes, scenarios and the scenario
    overrides of every episode (``--quick``: 3 s episodes)."""

    timesteps: int = 20_000
    seeds: int = 5
    eval_seeds: int = 5
    workers: int = 2
    scenarios: tuple[str, ...] = SCENARIOS
    quick: bool = False
    scenario_overrides: dict[str, Any] = field(default_factory=dict)
    # each learned run evaluated again under the safety supervisor (agents.supervisor, its defaults):
    # the summary adds "AGENT (supervised)" beside each learned row
    supervised_rows: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.supervised_rows, bool):
            raise TypeError(f"supervised_rows must be true or false, got {self.supervised_rows!r}")
        check_int("timesteps", self.timesteps, 1, TIMESTEPS_MAX)
        check_int("seeds", self.seeds, 1, 1000)
        check_int("eval_seeds", self.eval_seeds, 1, 1000)
        check_int("workers", self.workers, 1, 256)
        if not self.scenarios:
            raise ValueError("scenarios must name at least one scenario")
        for s in self.scenarios:
            check_choice("scenario", s, ALL_SCENARIOS)

    @classmethod
    def of(cls, quick: bool = False, **given: Any) -> Budget:
        """Defaults (``quick``: 300 steps, one training and one evaluation seed, 3 s episodes), then
        the ``given`` values that are not None."""
        base: dict[str, Any] = {"quick": quick}
        if quick:
            base.update(timesteps=300, seeds=1, eval_seeds=1, scenario_overrides=dict(QUICK_OVERRIDES))
        base.update({k: v for k, v in given.items() if v is not None})
        if "scenarios" in base:
            base["scenarios"] = tuple(base["scenarios"])
        return cls(**base)

    @property
    def evaluation_seeds(self) -> list[int]:
        return [EVAL_SEED0 + i for i in range(self.eval_seeds)]


def agent_configs(quick: bool, sections: dict[str, dict[str, Any]] | None = None
                  ) -> dict[str, SACConfig]:
    """Each learned agent's configuration: defaults, the quick overrides, then the file's section."""
    out = {}
    for ag in LEARNED:
        names = AGENT_KINDS[ag].config_class.field_names()
        quick_part = {k: v for k, v in QUICK_HYPERPARAMS.items() if k in names} if quick else {}
        out[ag] = agent_config(ag, overrides={**quick_part, **(sections or {}).get(ag, {})})
    return out


def _train_and_eval(job: dict[str, Any]) -> dict[str, Any]:
    """One training run and its evaluation, in a worker process; ``job["config"]`` is the agent's
    configuration as a dict (what crosses the process boundary)."""
    from agents.evaluation import evaluate_policy, evaluate_residual, sb3_actor
    from agents.training import RunConfig, make_training_env, train

    config = AGENT_KINDS[job["agent"]].config_class.from_dict(job["config"])
    make_env = lambda: make_training_env(job["agent"], job["scenario"], config,  # noqa: E731
                                         scenario_overrides=job["overrides"])
    t0 = time.perf_counter()
    model = train(job["agent"], job["scenario"], job["timesteps"], job["seed"], job["dir"],
                  checkpoint_every=0, progress_bar=False, scenario_overrides=job["overrides"],
                  config=config, overwrite=True)
    train_s = time.perf_counter() - t0
    env = make_env()
    if config.supervisor:  # trained under the supervisor: evaluated under it, as RunEvaluator does
        env = SupervisedEnv(env, SupervisorConfig())
    metrics, first = evaluate_residual(env, sb3_actor(model), job["eval_seeds"])
    shutil.rmtree(Path(job["dir"]) / "checkpoints", ignore_errors=True)
    hp = RunConfig.read(Path(job["dir"]) / "config.json").hyperparameters
    held = hp.to_dict(omit={"supervisor": False})  # as before the option, where it is off
    out = {**{k: job[k] for k in ("agent", "scenario", "seed")}, "train_s": train_s,
           "metrics": metrics, "trace": {k: v.tolist() for k, v in first.items()},
           "hyperparameters": held}
    if job.get("supervised"):  # the same model and seeds under the supervisor, with its statistics
        out["metrics_supervised"] = evaluate_policy(SupervisedEnv(make_env(), SupervisorConfig()),
                                                    sb3_actor(model), job["eval_seeds"])
    return out


def _scripted(name: str, scenario: str, seeds: list[int], overrides: dict[str, Any]
              ) -> dict[str, Any]:
    from agents.evaluation import evaluate_scripted

    metrics, first = evaluate_scripted(name, scenario, seeds, **overrides)
    return {"metrics": metrics, "trace": {k: v.tolist() for k, v in first.items()}}


def mean_ci(values: list[float]) -> dict[str, float | None]:
    from scipy import stats

    x = np.asarray(values, dtype=float)
    if x.size == 0:
        return {"mean": None, "ci95": None}
    if x.size == 1:
        return {"mean": float(x[0]), "ci95": None}
    half = stats.t.ppf(0.975, x.size - 1) * x.std(ddof=1) / np.sqrt(x.size)
    return {"mean": float(x.mean()), "ci95": float(half)}


KEYS = INDEX_KEYS  # hydro_env.metrics defines the metric keys


def aggregate(per_seed: list[list[dict[str, Any]]]) -> dict[str, Any]:
    """per_seed: for each training seed (or one list per evaluation seed for scripted ones), the
    metrics of its evaluation episodes."""
    out: dict[str, Any] = {}
    for key in KEYS:
        out[key] = mean_ci([float(np.mean([m[key] for m in eps])) for eps in per_seed])
    out["violations"] = int(sum(m["violated"] for eps in per_seed for m in eps))
    out["seeds"] = len(per_seed)
    return out


def plots(out: Path, results: dict[str, Any], traces: dict[str, dict[str, Any]],
          run_dirs: dict[str, dict[str, list[Path]]]) -> list[str]:
    files = []
    for scen, ctrls in results.items():
        def curves(ax: Any, scen: str = scen) -> None:
            for agent, dirs in run_dirs[scen].items():
                cs = learning_curves(dirs)
                if not cs:
                    continue
                grid = np.linspace(0, min(c[0][-1] for c in cs), 50)
                ys = np.array([np.interp(grid, c[0], c[1]) for c in cs])
                m, s = ys.mean(0), ys.std(0)
                ax.plot(grid, m, label=AGENT_KINDS[agent].display_name)
                ax.fill_between(grid, m - s, m + s, alpha=0.2)

        def errors(ax: Any, scen: str = scen) -> None:
            for ctrl, tr in traces[scen].items():
                ax.plot(tr["t"], np.abs(np.array(tr["e"])) + 1e-12, lw=0.7, label=ctrl)

        def az(ax: Any, ctrls: dict[str, Any] = ctrls) -> None:
            labels = list(ctrls)
            ax.bar(labels, [ctrls[c]["Az"]["mean"] for c in labels],
                   yerr=[ctrls[c]["Az"]["ci95"] or 0.0 for c in labels], capsize=4)

        files += [
            save_figure(out / f"learning_curves_{scen}.png",
                        f"{scen}: learning curves (mean and +-1 sd over seeds)", "agent steps",
                        "mean reward per step", curves),
            save_figure(out / f"errors_{scen}.png",
                        f"{scen}: |e| on evaluation seed {EVAL_SEED0} (learned: training seed 0)",
                        "t (s)", "|y - yd| (m)", errors, logy=True),
            save_figure(out / f"az_{scen}.png", f"{scen}: Az, mean and 95 % CI", "controller",
                        "Az (m)", az, logy=True, legend=False),
        ]
    return files


def replot(out: Path) -> dict[str, Any]:
    """Redraw DIR's plots: the summary as saved, the traces re-evaluated from the saved seed-0 models
    on the first evaluation seed (deterministic, so they are the traces the run drew)."""
    from agents.evaluation import evaluate_residual, sb3_actor
    from agents.training import RunConfig, load_run, make_training_env

    path = out / "summary.json"
    if not path.is_file():
        raise FileNotFoundError(f"--replot: {path} is missing; run the benchmark into {out} first")
    try:
        summary = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"--replot: {path} is not valid JSON ({e})") from None
    overrides = summary["meta"].get("scenario_overrides") or {}
    first = [summary["meta"]["evaluation_seeds"][0]]
    traces: dict[str, dict[str, Any]] = {}
    run_dirs: dict[str, dict[str, list[Path]]] = {}
    for sc in summary["scenarios"]:
        traces[sc] = {c: _scripted(c, sc, first, overrides)["trace"] for c in SCRIPTED}
        run_dirs[sc] = {}
        for ag in LEARNED:
            dirs = sorted((out / "runs" / sc / ag).glob("seed*"), key=lambda d: int(d.name[4:]))
            run_dirs[sc][ag] = dirs
            if not dirs:
                raise FileNotFoundError(f"--replot: no run of {ag} in {out / 'runs' / sc}")
            cfg = RunConfig.read(dirs[0] / "config.json")
            env = make_training_env(ag, sc, cfg.hyperparameters, cfg.scenario_overrides)
            model, _ = load_run(dirs[0], env, scenario=sc)
            _, tr = evaluate_residual(env, sb3_actor(model), first)
            traces[sc][AGENT_KINDS[ag].display_name] = {k: v.tolist() for k, v in tr.items()}
    files = plots(out, summary["scenarios"], traces, run_dirs)
    print(f"redrew {', '.join(files)} in {out}")
    return summary


def markdown(summary: dict[str, Any]) -> str:
    b = summary["budget"]
    lines = [f"# Benchmark: scripted against learned ({b['timesteps']} agent steps of "
             f"{b['agent_period_s'] * 1e3:g} ms per run, {b['seeds']} training seeds, "
             f"{b['eval_seeds']} evaluation seeds)", "",
             f"Wall time {summary['meta']['wall_time_s']:.0f} s on {summary['meta']['machine']}.", ""]
    fmt = lambda d: "-" if d["mean"] is None else (  # noqa: E731
        f"{d['mean']:.3g}" + ("" if d["ci95"] is None else f" ± {d['ci95']:.2g}"))
    for scen, ctrls in summary["scenarios"].items():
        lines += [f"## {scen}", "",
                  "| controller | Mz (m) | Az (m) | Sz (m) | RMSE (m) | violations | mean abs u (V) | "
                  "TV of u (V) | at saturation | seeds |", "|---|---|---|---|---|---|---|---|---|---|"]
        for c, r in ctrls.items():
            lines.append(f"| {c} | {fmt(r['Mz'])} | {fmt(r['Az'])} | {fmt(r['Sz'])} | {fmt(r['RMSE'])} | "
                         f"{r['violations']} | {fmt(r['mean_abs_u'])} | {fmt(r['tv_u'])} | "
                         f"{fmt(r['saturation_fraction'])} | {r['seeds']} |")
        c1 = ctrls["C1"]["Az"]["mean"]
        for c in (k.display_name for k in AGENT_KINDS.values()):
            if c in ctrls and c1:
                lines.append(f"\n{c}: Az {100 * (ctrls[c]['Az']['mean'] / c1 - 1):+.1f} % against C1.")
        lines.append("")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> dict[str, Any]:
    held: list[ClaimedFolder] = []
    try:
        return _main(argv, held)
    finally:  # the folder's lock, held from its claim to the last write
        for claim in held:
            claim.release()


def _stored_identity(out: Path) -> dict[str, Any]:
    """The identity of the benchmark in ``out``, from its stored specification (--replot); a folder of
    an older version without one is judged by its files alone."""
    if not (out / "summary.json").is_file():
        raise FileNotFoundError(f"--replot: {out / 'summary.json'} is missing; run the benchmark into {out} "
                                "first")
    try:
        return {"spec": digest_of(json.loads((out / SPEC_FILE).read_text()))}
    except FileNotFoundError:
        return {"spec": None}
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"--replot: {out / SPEC_FILE} is not valid JSON ({e})") from None


def _main(argv: list[str] | None, held: list[ClaimedFolder]) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--quick", action="store_true", help="smoke run: tiny budget, short episodes")
    ap.add_argument("--timesteps", type=int_arg(1, TIMESTEPS_MAX), default=None)
    ap.add_argument("--seeds", type=int_arg(1, 1000), default=None)
    ap.add_argument("--eval-seeds", type=int_arg(1, 1000), default=None)
    ap.add_argument("--workers", type=int_arg(1, 256), default=None)
    ap.add_argument("--scenarios", nargs="+", default=None, choices=sorted(ALL_SCENARIOS))
    ap.add_argument("--hyperparams", metavar="FILE", help="JSON file of hyperparameter overrides")
    ap.add_argument("--supervised-rows", action="store_true",
                    help="evaluate every learned run under the safety supervisor too: rows "
                         "'AGENT (supervised)'")
    ap.add_argument("--overwrite", action="store_true",
                    help="delete DIR's earlier benchmark results (runs/, summary.json, benchmark.md)")
    ap.add_argument("--resume", action="store_true",
                    help="continue the benchmark in DIR: only the training runs without a result run")
    ap.add_argument("--replot", action="store_true",
                    help="redraw the plots of an existing DIR from its summary and saved models")
    add_backend_arguments(ap, workers=None)
    add_algo_argument(ap)
    a = ap.parse_args(argv)
    try:
        if a.replot:  # rewrites the figures only: the folder is locked, no owner.json added
            held.append(claim_folder(a.out, BENCHMARK_JOB, _stored_identity(a.out), resume=True,
                                     legacy=LEGACY_ENTRIES, adopt_legacy=True, record=False))
            return replot(a.out)
        if a.resume and a.overwrite:
            raise ValueError("--resume and --overwrite exclude each other")
        out = check_out_dir(a.out, option="--out", create=False)
        # another job's folder, or unrelated files, first: they are no results to resume or replace
        check_job(out, BENCHMARK_JOB, overwrite=a.overwrite, legacy=LEGACY_ENTRIES, adopt_legacy=True)
        present = [n for n in RESULT_ENTRIES if (out / n).exists()]
        if present and not (a.overwrite or a.resume):
            raise FileExistsError(f"--out {str(out)!r} holds a benchmark's results {present}: pass "
                                  "--resume to continue it, --overwrite to replace it, or choose "
                                  "another directory")
        budget = Budget.of(a.quick, timesteps=a.timesteps, seeds=a.seeds, eval_seeds=a.eval_seeds,
                           workers=a.workers, scenarios=a.scenarios,
                           supervised_rows=True if a.supervised_rows else None)
        if a.hyperparams:
            check_in_file(a.hyperparams, option="--hyperparams")
        sections = read_hyperparams_file(a.hyperparams, list(AGENT_KINDS)) if a.hyperparams else {}
        if a.backend == "ray":
            require_modules({"ray": "--backend ray"})
        configs = agent_configs(budget.quick, with_algo(sections, a.algo, list(LEARNED)))
        for agent, c in configs.items():  # every optional dependency before any work
            if c.algo == "sbx":
                require_modules({"sbx": f"{agent} (algo = 'sbx')", "jax": f"{agent} (algo = 'sbx')"})
        backend = Backend(a.backend, budget.workers, a.address, a.max_retries)
        if a.resume:
            check_resumable(out, spec_of(budget, configs))
    except (OSError, ValueError, TypeError) as e:
        ap.error(str(e))
    try:  # the folder is this benchmark's (owner.json: its specification's digest) and locked to the end;
        # --overwrite deletes the earlier results here, under the lock
        held.append(claim_folder(out, BENCHMARK_JOB, {"spec": digest_of(spec_of(budget, configs))},
                                 overwrite=a.overwrite, resume=a.resume, legacy=LEGACY_ENTRIES,
                                 adopt_legacy=True))
    except OutputFolderError as e:
        ap.error(str(e))
    return run(out, budget, configs, backend)


def spec_of(budget: Budget, configs: dict[str, SACConfig]) -> dict[str, Any]:
    """What a benchmark's results depend on: its budget (less the workers) and configurations."""
    # options added later are left out at their off value: a benchmark started before them resumes
    b = {k: (list(v) if isinstance(v, tuple) else v) for k, v in budget.__dict__.items()
         if k != "workers" and not (k == "supervised_rows" and not v)}
    return json.loads(json.dumps({"budget": b, "configs": {k: c.to_dict(omit={"supervisor": False})
                                                           for k, c in configs.items()}}))


def check_resumable(out: Path, spec: dict[str, Any]) -> None:
    """A resumed benchmark must have the spec its DIR was started with; refuse with the differences."""
    path = out / SPEC_FILE
    if not path.is_file():
        raise FileNotFoundError(f"--resume: {path} does not exist, so {out} holds no benchmark to "
                                "continue; start it without --resume")
    try:
        old = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"--resume: {path} is not valid JSON ({e})") from None
    if old != spec:
        diff = [f"{sec}.{k}: {old.get(sec, {}).get(k)!r} then, {spec[sec].get(k)!r} now"
                for sec in spec for k in sorted(set(spec[sec]) | set(old.get(sec, {})))
                if old.get(sec, {}).get(k) != spec[sec].get(k)]
        raise ValueError(f"--resume: {out} was started with another budget or configuration: {diff}")


def run(out: Path, budget: Budget, configs: dict[str, SACConfig], backend: Backend | None = None
        ) -> dict[str, Any]:
    """Train and evaluate every learned agent under ``budget`` and ``configs`` (on ``backend``,
    default: a process pool of ``budget.workers``), evaluate the scripted controllers, write DIR's
    summary, table and plots. Training runs that hold a result already are not run again."""
    t_start = time.perf_counter()
    backend = backend or Backend("process", budget.workers)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / SPEC_FILE, spec_of(budget, configs))
    eval_seeds = budget.evaluation_seeds
    overrides = budget.scenario_overrides
    seeds = budget.seeds
    jobs = [{"agent": ag, "scenario": sc, "seed": s, "timesteps": budget.timesteps,
             "config": configs[ag].to_dict(), "dir": str(out / "runs" / sc / ag / f"seed{s}"),
             "eval_seeds": eval_seeds, "overrides": overrides,
             **({"supervised": True} if budget.supervised_rows else {})}
            for sc in budget.scenarios for ag in LEARNED for s in range(seeds)]

    def report(job: dict[str, Any], r: dict[str, Any], reused: bool) -> None:
        how = "kept from an earlier run" if reused else f"trained in {r['train_s']:.0f} s"
        print(f"{r['agent']} on {r['scenario']} seed {r['seed']} {how}: "
              f"Az {np.mean([m['Az'] for m in r['metrics']]):.3e}", flush=True)

    learned = run_jobs(_train_and_eval, jobs, backend, on_result=report,
                       result_path=lambda j: Path(j["dir"]) / JOB_RESULT)
    scripted = {(sc, c): _scripted(c, sc, eval_seeds, overrides) for sc in budget.scenarios
                for c in SCRIPTED}
    results: dict[str, Any] = {}
    traces: dict[str, dict[str, Any]] = {}
    run_dirs: dict[str, dict[str, list[Path]]] = {}
    for sc in budget.scenarios:
        results[sc], traces[sc], run_dirs[sc] = {}, {}, {}
        for c in SCRIPTED:
            r = scripted[(sc, c)]
            results[sc][c] = aggregate([[m] for m in r["metrics"]])
            traces[sc][c] = r["trace"]
        for ag in LEARNED:
            rs = sorted((r for r in learned if r["scenario"] == sc and r["agent"] == ag),
                        key=lambda r: r["seed"])
            name = AGENT_KINDS[ag].display_name
            results[sc][name] = aggregate([r["metrics"] for r in rs])
            traces[sc][name] = rs[0]["trace"]
            run_dirs[sc][ag] = [out / "runs" / sc / ag / f"seed{r['seed']}" for r in rs]
            if budget.supervised_rows:  # the supervisor's figures: mean over episodes and seeds
                sup = results[sc][name + SUPERVISED] = aggregate([r["metrics_supervised"] for r in rs])
                sup.update({k: float(np.mean([m[k] for r in rs for m in r["metrics_supervised"]]))
                            for k in STAT_KEYS})
    held = {r["agent"]: r["hyperparameters"] for r in learned}  # the same for every seed and scenario
    wall = time.perf_counter() - t_start
    summary = {"budget": {"timesteps": budget.timesteps, "seeds": seeds,
                          "agent_period_s": configs[LEARNED[0]].agent_period_s,
                          "eval_seeds": budget.eval_seeds},
               "scenarios": results,
               "meta": {"wall_time_s": wall, "quick": budget.quick, "workers": budget.workers,
                        "backend": backend.name,
                        "machine": f"{platform.machine()}, {os.cpu_count()} cores, "
                                   f"Python {platform.python_version()}",
                        "evaluation_seeds": eval_seeds, "training_seeds": list(range(seeds)),
                        "hyperparameters": held, "scenario_overrides": overrides,
                        "train_s": {f"{r['scenario']}/{r['agent']}/{r['seed']}": r["train_s"]
                                    for r in learned}}}
    plots(out, results, traces, run_dirs)
    atomic_write_json(out / "summary.json", summary)
    atomic_write_text(out / "benchmark.md", markdown(summary))
    print(markdown(summary))
    print(f"wrote {out}/summary.json and benchmark.md in {wall:.0f} s")
    return summary


if __name__ == "__main__":
    main()
