"""Trained models out of the tree: slim policies for a study's runs, manifests of its full checkpoints.

    python -m experiments.slim_models slim results/generalization [--check-observations 512]
    python -m experiments.slim_models manifest results/STUDY [results/OTHER ...]
    python -m experiments.slim_models check results/STUDY [results/OTHER ...]

``slim`` writes, for every run folder under the study (a folder with a ``config.json``), the slim
policy (agents.policy_file) of each full model it holds (``model.zip`` -> ``policy.npz``,
``selected_model.zip`` -> ``selected_policy.npz``) and checks that the rebuilt policy's actions
equal the full model's, bit for bit, on ``--check-observations`` observations drawn in the
observation space (seeded; a policy that differs is deleted and the job fails). A slim policy that
already records the SHA-256 of the model beside it is left as it is: the job is idempotent.

``manifest`` writes ``MODELS.sha256`` in each study folder: one line ``<sha256>  <path>`` per full
checkpoint (every ``*.zip`` and ``*.pkl`` under it), the path relative to the study folder, in
``sha256sum``'s format (``cd results/STUDY && sha256sum -c MODELS.sha256`` checks a retrained
copy). Lines of files no longer in the folder are kept (the manifest records what the study
produced, after its models left the tree); a file whose hash differs from its line is refused
(``--update`` rewrites the line). Written atomically.

``check`` verifies each manifest: well-formed lines, and every listed file that is present has its
hash; exit status 1 when one does not.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np

from agents.policy_file import read_policy, sha256_file, slim_name, write_policy
from agents.training import FINAL_MODEL, SELECTED_MODEL, RunConfig, load_run
from hydro_env.atomic import atomic_write_text

MANIFEST = "MODELS.sha256"
MODEL_SUFFIXES = (".zip", ".pkl")
_LINE = re.compile(r"([0-9a-f]{64})  (\S(?:.*\S)?)")


def model_files(study: Path) -> list[str]:
    """The full checkpoints under ``study`` (paths relative to it, sorted); temporaries left out."""
    return sorted(p.relative_to(study).as_posix() for p in study.rglob("*")
                  if p.is_file() and p.suffix in MODEL_SUFFIXES and not p.name.startswith("."))


def read_manifest(path: Path) -> dict[str, str]:
    """{relative path: sha256} of a manifest; ValueError naming the file and line if malformed."""
    out: dict[str, str] = {}
    for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        m = _LINE.fullmatch(line)
        if m is None:
            raise ValueError(f"{path}:{i}: not a '<sha256>  <path>' line: {line!r}")
        name = m.group(2)
        if name.startswith("/") or ".." in Path(name).parts:
            raise ValueError(f"{path}:{i}: {name!r} is not a path inside the study folder")
        if name in out:
            raise ValueError(f"{path}:{i}: {name!r} is listed twice")
        out[name] = m.group(1)
    return out


def manifest_text(entries: dict[str, str]) -> str:
    return "".join(f"{h}  {name}\n" for name, h in sorted(entries.items()))


def write_manifest(study: Path, update: bool = False) -> dict[str, Any]:
    """Write ``study/MODELS.sha256`` (module doc); returns the counts of lines hashed now and kept."""
    path = study / MANIFEST
    old = read_manifest(path) if path.is_file() else {}
    new = dict(old)
    present = model_files(study)
    for name in present:
        h = sha256_file(study / name)
        if name in old and old[name] != h and not update:
            raise ValueError(f"{study / name}: its SHA-256 {h} differs from {path}'s {old[name]} "
                             "(a retrained model? --update rewrites the line)")
        new[name] = h
    if not new:
        raise ValueError(f"{study} holds no model files ({', '.join(MODEL_SUFFIXES)}) and no {MANIFEST}")
    text = manifest_text(new)
    if not path.is_file() or path.read_text(encoding="utf-8") != text:
        atomic_write_text(path, text)
    return {"study": str(study), "hashed": len(present), "kept": len(set(new) - set(present)),
            "lines": len(new)}


def check_manifest(study: Path) -> list[str]:
    """The problems of ``study``'s manifest: a listed file present with another hash, a model file
    not listed; a malformed manifest raises ValueError."""
    path = study / MANIFEST
    if not path.is_file():
        return [f"{path} is missing"]
    entries = read_manifest(path)
    problems = [f"{study / name}: SHA-256 differs from {path}'s line" for name, h in entries.items()
                if (study / name).is_file() and sha256_file(study / name) != h]
    problems += [f"{study / name}: not listed in {path}" for name in model_files(study)
                 if name not in entries]
    return problems


def run_folders(study: Path) -> list[Path]:
    return sorted(p.parent for p in study.rglob("config.json") if (p.parent / FINAL_MODEL).is_file()
                  or (p.parent / SELECTED_MODEL).is_file())


def check_observations(space: Any, n: int, seed: int = 0) -> np.ndarray:
    """``n`` observations of ``space``: normal draws of unit and of ten times unit spread (the
    observations are scaled to about unit size), clipped to the bounds."""
    rng = np.random.default_rng(seed)
    scale = np.where(np.arange(n) % 2 == 0, 1.0, 10.0)[:, None]
    x = rng.standard_normal((n, *space.shape)) * scale
    return np.clip(x, space.low, space.high).astype(space.dtype)


def slim_run(run_dir: Path, n_check: int) -> list[str]:
    """Write the slim policies of the run's full models (module doc); the files written."""
    RunConfig.read(run_dir / "config.json")  # a damaged configuration is refused here
    # the layout as config.json records it: the names its run wrote, whatever a reader renames
    recorded = json.loads((run_dir / "config.json").read_text(encoding="utf-8"))
    written = []
    for name in (FINAL_MODEL, SELECTED_MODEL):
        full, slim = run_dir / name, run_dir / slim_name(name)
        if not full.is_file():
            continue
        if slim.is_file():
            source = read_policy(slim).meta.get("source") or {}
            if source.get("sha256") == sha256_file(full):
                continue  # this model's policy already
        model, _ = load_run(run_dir, model_file=name)
        write_policy(model, slim, recorded["observation_fields"], source=full)
        obs = check_observations(model.observation_space, n_check)
        rebuilt = read_policy(slim)
        want = np.stack([model.predict(o, deterministic=True)[0] for o in obs])
        got = np.stack([rebuilt.predict(o, deterministic=True)[0] for o in obs])
        if want.tobytes() != got.tobytes():
            slim.unlink()
            raise RuntimeError(f"{slim}: the rebuilt policy's actions differ from {full}'s "
                               f"(largest difference {np.max(np.abs(want - got))!r}); not written")
        written.append(str(slim))
    return written


def _studies(names: list[str]) -> list[Path]:
    out = []
    for name in names:
        p = Path(name)
        if not p.is_dir():
            raise ValueError(f"{name!r} is not a folder: give a study's results folder, such as "
                             "results/generalization")
        out.append(p)
    return out


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(prog="python -m experiments.slim_models",
                                     description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    s = sub.add_parser("slim", help="write the slim policies of a study's runs")
    s.add_argument("study")
    s.add_argument("--check-observations", type=int, default=512, metavar="N",
                   help="observations on which each slim policy must act as its full model (default 512)")
    m = sub.add_parser("manifest", help="write MODELS.sha256 of studies' full checkpoints")
    m.add_argument("studies", nargs="+")
    m.add_argument("--update", action="store_true", help="rewrite the lines of files whose hash changed")
    c = sub.add_parser("check", help="check studies' MODELS.sha256 against the files present")
    c.add_argument("studies", nargs="+")
    args = parser.parse_args(argv)
    try:
        if args.command == "slim":
            if args.check_observations < 1:
                raise ValueError(f"--check-observations = {args.check_observations}: allowed at least 1")
            (study,) = _studies([args.study])
            runs = run_folders(study)
            if not runs:
                raise ValueError(f"{study} holds no run folder with a full model")
            written = [f for run in runs for f in slim_run(run, args.check_observations)]
            print(f"{study}: {len(runs)} runs, {len(written)} slim policies written")
            return {"runs": len(runs), "written": written}
        if args.command == "manifest":
            rows = [write_manifest(p, update=args.update) for p in _studies(args.studies)]
            for r in rows:
                print(f"{r['study']}/{MANIFEST}: {r['lines']} lines ({r['hashed']} hashed, {r['kept']} kept)")
            return {"manifests": rows}
        problems = [msg for p in _studies(args.studies) for msg in check_manifest(p)]
    except (ValueError, FileNotFoundError) as e:
        parser.error(str(e))
    for msg in problems:
        print(msg)
    if problems:
        sys.exit(1)
    print("every manifest matches its files")
    return {"problems": []}


if __name__ == "__main__":
    main()
