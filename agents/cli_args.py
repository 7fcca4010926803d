"""Checks of a command line's output paths, made before any work starts.

A CLI that measures for a minute and then fails on its ``--out`` wastes the minute and writes
nothing. Call these helpers right after argument parsing (or pass ``out_dir_arg`` /
``out_file_arg`` as argparse ``type=``), so that a bad path is refused at once with a message that
names the option, the path and what is wrong:

    ap.add_argument("--out", type=out_file_arg, help="result JSON")
    ...
    out = check_out_dir(a.out, option="--out")     # or, by hand, after parse_args

Both checks probe writability by creating (and removing) a temporary file, which also catches a
read-only file system and works for root, for whom ``os.access`` always says yes.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any


class OutPathError(ValueError):
    """An output path that cannot be used; the message names the option and the path."""


def _label(option: str, path: str | os.PathLike) -> str:
    return f"{option} {str(path)!r}" if option else repr(str(path))


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _probe_writable(directory: Path, option: str, target: Path) -> None:
    try:
        fd, tmp = tempfile.mkstemp(prefix=".write-probe.", dir=directory)
    except OSError as e:
        raise OutPathError(f"{_label(option, target)}: cannot write in {str(directory)!r} "
                           f"({e.strerror})") from None
    os.close(fd)
    os.unlink(tmp)


def _check_parent_chain(path: Path, option: str) -> Path:
    """The nearest existing ancestor of ``path`` must be a writable directory."""
    anc = _nearest_existing(path.parent if not path.exists() else path)
    if not anc.is_dir():
        raise OutPathError(f"{_label(option, path)}: {str(anc)!r} is an existing file, not a directory")
    return anc


def _as_path(path: str | os.PathLike, option: str) -> Path:
    if not isinstance(path, (str, os.PathLike)):
        raise OutPathError(f"{option or 'the output'} must be a path (str or os.PathLike), got {path!r}")
    if str(path) == "":
        raise OutPathError(f"{option or 'the output'} must be a non-empty path, got {str(path)!r}")
    return Path(path).expanduser()


def check_out_dir(path: str | os.PathLike, *, option: str = "--out", create: bool = True) -> Path:
    """Return ``path`` as a Path if it can be an output directory, else raise OutPathError.

    Refused: an existing file (or a file among its ancestors), a location where no file can be
    created. With ``create`` (the default) the directory is made now, so that the probe tests the
    directory itself."""
    p = _as_path(path, option)
    if p.exists() and not p.is_dir():
        raise OutPathError(f"{_label(option, p)} is an existing file; a directory is wanted")
    anc = _check_parent_chain(p, option)
    if create:
        try:
            p.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise OutPathError(f"{_label(option, p)}: cannot create the directory ({e.strerror})") from None
        anc = p
    _probe_writable(anc, option, p)
    return p


def check_out_file(path: str | os.PathLike, *, option: str = "--out", overwrite: bool = True) -> Path:
    """Return ``path`` as a Path if it can be an output file, else raise OutPathError.

    Refused: an existing directory, a path ending in a separator, a file among its ancestors, a
    location where no file can be created, and (unless ``overwrite``) an existing file. Missing
    parent directories are fine: the atomic writers create them."""
    p = _as_path(path, option)
    if str(path).endswith((os.sep, "/")):
        raise OutPathError(f"{_label(option, path)} ends with a separator; a file name is wanted")
    if p.is_dir():
        raise OutPathError(f"{_label(option, p)} is an existing directory; a file name is wanted")
    if p.exists() and not overwrite:
        raise OutPathError(f"{_label(option, p)} exists already; choose another name or remove it")
    anc = _nearest_existing(p.parent)
    if not anc.is_dir():
        raise OutPathError(f"{_label(option, p)}: {str(anc)!r} is an existing file, not a directory")
    _probe_writable(anc, option, p)
    return p


def check_in_file(path: str | os.PathLike, *, option: str) -> Path:
    """Return ``path`` as a Path if it is a readable file, else raise OutPathError naming the option
    (a missing path, a directory, an unreadable file): an input checked before any work."""
    p = _as_path(path, option)
    if not p.exists():
        raise OutPathError(f"{_label(option, p)} does not exist")
    if not p.is_file():
        raise OutPathError(f"{_label(option, p)} is a directory, not a file" if p.is_dir()
                           else f"{_label(option, p)} is not a regular file")
    if not os.access(p, os.R_OK):
        raise OutPathError(f"{_label(option, p)} cannot be read (permission denied)")
    return p


def out_dir_arg(path: str) -> Path:
    """argparse ``type=`` for an output directory: the check of ``check_out_dir`` at parse time
    (argparse's message starts with the option, e.g. ``argument --out: 'x' is an existing file``)."""
    try:
        return check_out_dir(path, option="")
    except OutPathError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def out_file_arg(path: str) -> Path:
    """argparse ``type=`` for an output file: the check of ``check_out_file`` at parse time."""
    try:
        return check_out_file(path, option="")
    except OutPathError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def int_arg(low: int, high: int | None = None, *, what: str = "an integer") -> Callable[[str], int]:
    """argparse ``type=`` for an integer in [low, high] (high None: no upper limit), e.g. a seed
    (``int_arg(0, 2**32 - 1)``) or a step budget (``int_arg(1)``); argparse prefixes the option."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
        if value < low or (high is not None and value > high):
            top = "inf)" if high is None else f"{high}]"
            raise argparse.ArgumentTypeError(f"{value} is outside the allowed range [{low}, {top}")
        return value

    parse.__name__ = "int"  # argparse names the type in its 'invalid int value' fallback
    return parse


SEED_MAX = 2**32 - 1  # numpy's and gymnasium's seeds are unsigned 32-bit integers here
seed_arg = int_arg(0, SEED_MAX, what="an integer seed")
# the largest step budget, agents.training.TIMESTEPS_MAX (repeated so that parsing loads no agent code;
# tests/test_damaged_inputs.py checks that the two agree)
TIMESTEPS_MAX = 10**9


# the SAC backends of agents.hyperparams.ALGOS (repeated here so that parsing loads no agent code;
# tests/test_cli.py checks that the two agree)
ALGO_CHOICES = ("sb3", "sbx")


def add_algo_argument(ap: argparse.ArgumentParser) -> None:
    """``--algo sb3|sbx``: the SAC backend of every learned agent, over the hyperparameter files."""
    ap.add_argument("--algo", choices=ALGO_CHOICES, default=None,
                    help="SAC backend of every learned agent: sb3 (Stable-Baselines3, torch; the "
                         "default) or sbx (Stable-Baselines-Jax, the extra [jax]); overrides 'algo' "
                         "in --hyperparams")


def with_algo(sections: dict[str, dict] | None, algo: str | None, agents: list[str]
              ) -> dict[str, dict]:
    """Hyperparameter-file sections with ``algo`` set for each of ``agents`` (``algo`` None: as
    given). Raises ValueError at once when "sbx" is asked for and SBX is not installed."""
    out = {k: dict(v) for k, v in (sections or {}).items()}
    if algo is None:
        return out
    if algo == "sbx":
        require_modules({"sbx": "--algo sbx"})
    for agent in agents:
        out.setdefault(agent, {})["algo"] = algo
    return out


# an optional module, the extra of pyproject.toml that installs it, and its name in a message
OPTIONAL_MODULES = {"sbx": ("jax", "SBX (Stable-Baselines-Jax)"), "jax": ("jax", "JAX"),
                    "ray": ("distributed", "Ray"), "optuna": ("distributed", "Optuna")}


def module_installed(name: str) -> bool:
    """Whether ``name`` can be imported (found, not imported: the check costs no import time)."""
    return importlib.util.find_spec(name) is not None


def require_modules(needs: dict[str, str]) -> None:
    """``needs`` maps an optional module (OPTIONAL_MODULES) to what needs it; the first one that is
    not installed raises ValueError, one line naming the extra to install. Call it before any work."""
    for module, needed_by in needs.items():
        extra, label = OPTIONAL_MODULES[module]
        if not module_installed(module):
            raise ValueError(f"{needed_by} needs {label}, which is not installed: "
                             f"pip install -e \".[{extra}]\"")


def fraction_arg(text: str) -> float:
    """argparse ``type=`` for a number in (0, 1], e.g. a share of a residual's authority."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not 0.0 < value <= 1.0:
        raise argparse.ArgumentTypeError(f"{text!r} is outside the allowed range (0, 1]")
    return value


def runs_arg(path: str) -> list[Path]:
    """argparse ``type=`` for a group's folder of runs: its run folders (those with a ``config.json``)
    in name order, that is seed order (seed0, seed1, ...); a folder without any is refused."""
    folder = Path(path)
    runs = sorted(p for p in folder.iterdir() if p.is_dir() and (p / "config.json").is_file()
                  ) if folder.is_dir() else []
    if not runs:
        raise argparse.ArgumentTypeError(f"{path!r} holds no run folders (seed0, ... with a config.json)")
    return runs


def finish_study(res: dict[str, Any], summary: Callable[[dict[str, Any]], str], out: Path | None,
                 t0: float) -> dict[str, Any]:
    """A study's last step: ``res["wall_s"]`` since ``t0`` (a ``time.perf_counter()``), its
    ``summary(res)`` printed, ``res`` written to ``out`` (JSON, complete or absent) when given."""
    from hydro_env.atomic import atomic_write_json

    res["wall_s"] = time.perf_counter() - t0
    print(summary(res), end="")
    if out is not None:
        atomic_write_json(out, res)
    return res
