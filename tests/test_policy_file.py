"""agents.policy_file: slim policies act as their full models bit for bit; run loading falls back to
them; experiments.slim_models' policies and MODELS.sha256 manifests (issue 28, point 4)."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from agents.evaluation import RunEvaluator, evaluate_run
from agents.policy_file import (
    PolicyFileError,
    read_policy,
    sha256_file,
    slim_name,
    write_arrays,
    write_policy,
)
from agents.sac import agent_config
from agents.selection import run_model_file
from agents.training import RunFileError, load_run, train
from experiments import slim_models
from hydro_env.suites import load

ROOT = Path(__file__).resolve().parents[1]
MAIN = ROOT / "results" / "generalization"
MAIN_RUN = MAIN / "runs" / "SAC-residual-ref-on-loop" / "seed0"
SHORT = {"duration": 1.0, "steady_window": (0.5, 1.0)}
N_OBS = 1200


def tracked(pattern: str) -> list[str]:
    """The files git tracks under results/ matching ``pattern`` (a clone's files)."""
    out = subprocess.run(["git", "ls-files", "--", f"results/{pattern}"], cwd=ROOT, capture_output=True,
                         text=True, check=True).stdout
    return out.split()


def episode_observations(run: RunEvaluator, n: int) -> np.ndarray:
    """``n`` observations the run meets in closed loop (envelope-v0's conditions, its own actions)."""
    obs_list: list[np.ndarray] = []
    for i, sc in enumerate(load("envelope-v0")):
        env = run.env(sc)
        obs, _ = env.reset(seed=i)
        done = False
        while not done and len(obs_list) < n:
            obs_list.append(obs)
            obs, _, term, trunc, _ = env.step(run.act(obs))
            done = term or trunc
        env.close()
        if len(obs_list) >= n:
            return np.stack(obs_list)
    raise AssertionError("the suite ran out of conditions")


def same_actions(full, slim, obs: np.ndarray) -> None:
    want = np.stack([full.predict(o, deterministic=True)[0] for o in obs])
    got = np.stack([slim.predict(o, deterministic=True)[0] for o in obs])
    assert want.dtype == got.dtype and want.tobytes() == got.tobytes()
    assert np.unique(want).size > 10  # the comparison sees a policy that moves
    batch_want, _ = full.predict(obs, deterministic=True)
    batch_got, _ = slim.predict(obs, deterministic=True)
    assert batch_want.tobytes() == batch_got.tobytes()


@pytest.fixture(scope="module", params=["sb3", "sbx"])
def tiny_run(request, tmp_path_factory) -> Path:
    """Pure SAC, 200 steps on its family (before learning_starts, so no gradient step): its actor is
    a random initialisation (no zeroed mean head), so its actions vary over the observations."""
    if request.param == "sbx":
        pytest.importorskip("sbx", reason="the SBX backend: pip install -e '.[jax]'")
    out = tmp_path_factory.mktemp(f"tiny_{request.param}")
    cfg = agent_config("sac", overrides={"observation": "deployable", "algo": request.param,
                                         "net_arch": [32, 32]})
    train("sac", None, 200, 3, out, checkpoint_every=0, progress_bar=False, config=cfg,
          family="envelope-random")
    return out


@pytest.mark.costly(12)
def test_a_slim_policy_acts_as_its_full_model_bit_for_bit(tiny_run: Path, tmp_path: Path) -> None:
    full, config = load_run(tiny_run)
    path = tmp_path / "policy.npz"
    write_policy(full, path, config.observation_fields, source=tiny_run / "model.zip")
    slim = read_policy(path)
    assert slim.meta["source"] == {"file": "model.zip", "sha256": sha256_file(tiny_run / "model.zip")}
    assert slim.num_timesteps == full.num_timesteps == 200 and slim.backend == config.hyperparameters.algo
    run = RunEvaluator(tiny_run)
    obs = episode_observations(run, N_OBS // 2)
    rng = np.random.default_rng(5)
    wide = np.clip(rng.standard_normal((N_OBS // 2, *obs.shape[1:])) * 5.0, -20, 20).astype(np.float32)
    same_actions(full, slim, np.concatenate([obs, wide]))
    with pytest.raises(ValueError, match="deterministically only"):
        slim.predict(obs[0])
    # the same model writes the same bytes: the job's files do not change when rerun
    again = tmp_path / "again.npz"
    write_policy(full, again, config.observation_fields, source=tiny_run / "model.zip")
    assert again.read_bytes() == path.read_bytes()


@pytest.mark.costly(6)
def test_a_run_with_only_its_slim_policy_evaluates_as_the_full_model(tiny_run: Path, tmp_path: Path) -> None:
    """load_run, RunEvaluator, evaluate_run and run_model_file take the slim policy where the zip is
    not kept; the episode's figures are the full model's, to the bit; resuming is refused."""
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    sc = load("envelope-v0")[40].with_overrides(**SHORT)
    (want,) = evaluate_run(run, sc, [7])
    slim_models.slim_run(run, 64)
    (run / "model.zip").unlink()
    assert run_model_file(run) == "policy.npz"
    model, _ = load_run(run)  # model.zip asked for, policy.npz loaded
    assert model.path == run / "policy.npz"
    (got,) = evaluate_run(run, sc, [7])
    assert got == want
    with pytest.raises(RunFileError, match=r"only the slim policy policy\.npz, not the full checkpoint"):
        train("sac", None, 300, 3, run, resume=True, checkpoint_every=0, progress_bar=False,
              family="envelope-random")
    (run / "policy.npz").unlink()
    with pytest.raises(FileNotFoundError, match=r"model\.zip does not exist \(nor its slim policy policy"):
        load_run(run)


def _damaged(tmp_path: Path, source: Path) -> list[tuple[str, bytes | None]]:
    data = source.read_bytes()
    meta, arrays = json.loads(str(np.load(source)["meta"])), dict(np.load(source))
    cases: list[tuple[str, bytes | None]] = [("truncated", data[: len(data) // 2]), ("garbage", b"\0" * 300)]
    flipped = bytearray(data)
    flipped[len(data) // 3] ^= 0xFF
    cases.append(("flipped", bytes(flipped)))
    for name, change in [("format", {**meta, "format": 9}), ("no meta", None),
                         ("layers", {**meta, "net_arch": [7]})]:
        a = dict(arrays)
        if change is None:
            del a["meta"]
        else:
            a["meta"] = np.array(json.dumps(change))
        write_arrays(tmp_path / "x.npz", a)
        cases.append((name, (tmp_path / "x.npz").read_bytes()))
    return cases


@pytest.mark.costly(4)
def test_a_damaged_policy_file_is_a_one_line_run_file_error_naming_it(tiny_run: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    slim_models.slim_run(run, 8)
    good = tmp_path / "good.npz"
    shutil.copyfile(run / "policy.npz", good)
    (run / "model.zip").unlink()
    for what, data in _damaged(tmp_path, good):
        (run / "policy.npz").write_bytes(data)
        with pytest.raises(RunFileError) as info:
            load_run(run)
        msg = str(info.value)
        assert str(run / "policy.npz") in msg and "\n" not in msg, what
        with pytest.raises(PolicyFileError):
            read_policy(run / "policy.npz")
    # a policy of another run (another seed: another identity) is refused by name
    other = json.loads((run / "config.json").read_text())
    shutil.copyfile(good, run / "policy.npz")
    a = dict(np.load(good))
    meta = json.loads(str(a["meta"]))
    foreign = {"config_hash": "0" * 64, "seed": other["seed"]}
    a["meta"] = np.array(json.dumps({**meta, "run_identity": foreign}))
    write_arrays(run / "policy.npz", a)
    with pytest.raises(RunFileError, match="belongs to another run"):
        load_run(run)


def test_slim_names() -> None:
    assert slim_name("model.zip") == "policy.npz"
    assert slim_name("selected_model.zip") == "selected_policy.npz"
    assert slim_name("snapshots/model_500.zip") == "snapshots/policy_500.npz"
    with pytest.raises(ValueError, match="ends in .zip"):
        slim_name("policy.npz")


# ----------------------------------------------------------------------------- the committed benchmark
def test_the_main_benchmark_keeps_a_slim_policy_of_every_model() -> None:
    """results/generalization: every run's final and selected model has its slim policy in the tree,
    each recording the SHA-256 of the checkpoint it was made from, which MODELS.sha256 lists."""
    manifest = slim_models.read_manifest(MAIN / slim_models.MANIFEST)
    runs = sorted({Path(f).parent for f in tracked("generalization/runs/*/config.json")})
    assert len(runs) == 15
    for run in runs:
        for name in ("model.zip", "selected_model.zip"):
            slim = ROOT / run / slim_name(name)
            assert str(slim.relative_to(ROOT)) in tracked(f"generalization/runs/{run.parent.name}/*/*.npz")
            meta = read_policy(slim).meta
            rel = str((run / name).relative_to("results/generalization"))
            assert meta["source"] == {"file": name, "sha256": manifest[rel]}


@pytest.mark.costly(25)
def test_the_main_benchmarks_slim_policy_reproduces_its_committed_az_bit_for_bit() -> None:
    """The best residual's seed 0 on one envelope-v0 condition through its selected_policy.npz: the
    committed Az to 1e-9 (what one machine gives bit for bit; the SBX models reproduce to 1e-9 on
    other CPUs). The full checkpoints are no longer in the tree: that a slim policy acts as its full
    model to the bit is tested on runs trained here (above), and experiments.slim_models checked it
    for every committed one before the checkpoints left (MODELS.sha256 lists them)."""
    pytest.importorskip("sbx", reason="an SBX run: pip install -e '.[jax]'")
    summary = json.loads((MAIN / "summary.json").read_text())
    name = summary["best_residual"]
    run = MAIN / summary["runs"][name][0]
    assert run == MAIN_RUN
    i = 40
    row = summary["suites"]["envelope-v0"]["conditions"][i]
    slim = RunEvaluator(run, "selected_policy.npz")
    (m,) = slim.evaluate(load("envelope-v0")[i], [row["seed"]])
    assert m["Az"] == pytest.approx(row["Az"][name][0], rel=1e-9)
    assert RunEvaluator(run).model.path == run / "selected_policy.npz"  # the run's agent, by default


# ----------------------------------------------------------------------------- manifests
def _git_checkout() -> bool:
    return shutil.which("git") is not None and subprocess.run(
        ["git", "rev-parse", "--is-inside-work-tree"], cwd=ROOT, capture_output=True, text=True
    ).stdout.strip() == "true"


def test_no_full_checkpoint_is_tracked_under_results() -> None:
    """Issue 28: the tree keeps slim policies and MODELS.sha256 manifests, never a full SB3/SBX
    checkpoint (``*.zip``) or replay buffer (``*.pkl``): a clone does not download them."""
    if not _git_checkout():
        pytest.skip("not a git checkout: no tracked files to check")
    found = tracked("*.zip") + tracked("*.pkl")  # a pathspec's * matches across folders
    assert not found, f"{len(found)} model files tracked under results/, e.g. {found[:3]} (git rm --cached)"


def test_every_committed_manifest_is_well_formed_and_matches_the_models_still_tracked() -> None:
    """Every results folder that holds or held model files has a MODELS.sha256 of sha256sum's format
    listing them; any model file tracked has the hash listed."""
    models = tracked("**/*.zip") + tracked("**/*.pkl")
    manifests = tracked("*/MODELS.sha256")
    studies = {Path(f).parts[1] for f in models}
    assert studies <= {Path(f).parts[1] for f in manifests}
    assert len(manifests) >= 24
    for f in manifests:
        study = ROOT / Path(f).parent
        entries = slim_models.read_manifest(study / slim_models.MANIFEST)
        assert entries and all(n.endswith((".zip", ".pkl")) for n in entries)
        for model in (m for m in models if m.startswith(f"{Path(f).parent}/")):
            rel = str(Path(model).relative_to(Path(f).parent))
            assert entries[rel] == sha256_file(ROOT / model), model


def test_the_manifest_job_keeps_absent_files_and_refuses_a_changed_one(tmp_path: Path, capsys) -> None:
    study = tmp_path / "study"
    (study / "runs" / "a").mkdir(parents=True)
    (study / "runs" / "a" / "model.zip").write_bytes(b"one")
    (study / "runs" / "a" / "selected_model.zip").write_bytes(b"two")
    slim_models.main(["manifest", str(study)])
    text = (study / "MODELS.sha256").read_text()
    import hashlib

    assert text == (f"{hashlib.sha256(b'one').hexdigest()}  runs/a/model.zip\n"
                    f"{hashlib.sha256(b'two').hexdigest()}  runs/a/selected_model.zip\n")
    (study / "runs" / "a" / "model.zip").unlink()
    slim_models.main(["manifest", str(study)])
    assert (study / "MODELS.sha256").read_text() == text  # the absent file's line is kept
    slim_models.main(["check", str(study)])
    (study / "runs" / "a" / "selected_model.zip").write_bytes(b"retrained")
    with pytest.raises(SystemExit):
        slim_models.main(["manifest", str(study)])
    assert "differs from" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:
        slim_models.main(["check", str(study)])
    assert info.value.code == 1
    (study / "MODELS.sha256").write_text("abc  runs/a/model.zip\n")
    with pytest.raises(ValueError, match=r"MODELS\.sha256:1: not a '<sha256>  <path>' line"):
        slim_models.read_manifest(study / "MODELS.sha256")


@pytest.mark.costly(5)
def test_the_slim_job_is_idempotent(tiny_run: Path, tmp_path: Path) -> None:
    study = tmp_path / "study"
    shutil.copytree(tiny_run, study / "runs" / "g" / "seed0")
    first = slim_models.main(["slim", str(study), "--check-observations", "16"])
    assert first["written"] == [str(study / "runs" / "g" / "seed0" / "policy.npz")]
    data = (study / "runs" / "g" / "seed0" / "policy.npz").read_bytes()
    assert slim_models.main(["slim", str(study), "--check-observations", "16"])["written"] == []
    assert (study / "runs" / "g" / "seed0" / "policy.npz").read_bytes() == data
