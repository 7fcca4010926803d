"""Every job's output folder belongs to one job: an ownership record and an OS-level lock.

A job that writes a folder claims it once its inputs are checked, and holds the claim while it
writes:

    with claim_folder(out, job="evaluate", identity={"suite": ..., "controllers": [...]},
                      overwrite=a.overwrite) as folder:
        ... write into folder.path ...

The claim

- refuses, with one line naming the folder, the holder and what differs (``OutputFolderError``), a
  folder whose ``owner.json`` names another job or another identity; ``overwrite`` first deletes
  everything such a folder holds (all of it is that job's output), except the lock file;
- refuses a folder without ``owner.json`` that holds files: unrelated files are never deleted, not
  even with ``overwrite``; the job's own entries of a folder written before this record existed
  (``legacy``: names or fnmatch patterns, as ``az_cdf_*.png``) are deleted by ``overwrite``, and
  otherwise accepted as the job's only when ``adopt_legacy`` (a job that checks their identity
  itself, as train does with config.json);
- with ``resume``, wants the job's output there already (an owned folder of this identity, or an
  adopted legacy folder);
- takes ``fcntl.flock`` on ``LOCK_FILE`` in the folder (the holder's pid written into it): the OS
  releases it when the process dies, so a killed job leaves no stale lock, and a second process is
  refused with the holder's pid (``FolderLockedError``). The lock file is never deleted: deleting
  it would let a third process lock a new file while the second still holds the old one;
- creates nothing when it refuses: the folder (and its missing parents) is made only after the
  checks pass, and removed again if the check under the lock then refuses.

Ownership is checked twice, before the folder is made and again under the lock (another process
may have claimed it in between). Stale temporary files (``remove_stale_temporaries``) are removed
only under the lock, so a live writer's temporary file is never among them.

``identity`` is the job's choice of what its outputs depend on (JSON values); a large
configuration may be given as its digest (``digest_of``). Identities compare after a JSON round
trip, so tuples and lists are the same.
"""

from __future__ import annotations

import errno
import fcntl
import fnmatch
import hashlib
import json
import os
import shutil
import time
from collections.abc import Collection, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hydro_env.atomic import atomic_write_json

OWNER_FILE = "owner.json"
LOCK_FILE = ".owner.lock"
OWNER_FORMAT = 1
_BOOKKEEPING = (OWNER_FILE, LOCK_FILE)
_SHOWN = 3          # entries named in a refusal
_VALUE_CHARS = 60   # characters of a value shown in a refusal


class OutputFolderError(ValueError):
    """A folder that this job may not write; the message (one line) names the folder and why."""


class FolderLockedError(OutputFolderError):
    """A folder another live process holds."""


def _canonical(value: Any) -> Any:
    try:
        return json.loads(json.dumps(value, sort_keys=True, allow_nan=False))
    except (TypeError, ValueError) as e:
        raise TypeError(f"identity must hold JSON values only (finite numbers): {e}") from None


def digest_of(value: Any) -> str:
    """sha256 of ``value``'s canonical JSON (sorted keys): a configuration's stand-in in an identity."""
    text = json.dumps(_canonical(value), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


@dataclass(frozen=True)
class Owner:
    """What ``owner.json`` records: the job's name and its identity fields."""

    job: str
    identity: dict[str, Any]

    def __post_init__(self) -> None:
        if not isinstance(self.job, str) or not self.job:
            raise ValueError(f"job must be a non-empty string, got {self.job!r}")
        if not isinstance(self.identity, dict):
            raise TypeError(f"identity must be a dict, got {type(self.identity).__name__}")
        object.__setattr__(self, "identity", _canonical(self.identity))

    def to_dict(self) -> dict[str, Any]:
        return {"format": OWNER_FORMAT, "job": self.job, "identity": self.identity,
                "digest": digest_of(self.identity)}

    def differences(self, other: Owner) -> list[str]:
        """``other``'s (the holder's) fields that differ from this one's, as 'NAME: THEN then, NOW now'."""
        if other.job != self.job:
            return [f"job: {other.job!r} there, {self.job!r} now"]
        keys = sorted(set(self.identity) | set(other.identity))
        return [f"{k}: {_short(other.identity.get(k, '<absent>'))} there, "
                f"{_short(self.identity.get(k, '<absent>'))} now"
                for k in keys if other.identity.get(k, "<absent>") != self.identity.get(k, "<absent>")]


def _short(value: Any) -> str:
    text = json.dumps(value, sort_keys=True)
    return text if len(text) <= _VALUE_CHARS else text[:_VALUE_CHARS - 3] + "..."


def read_owner(folder: str | os.PathLike) -> Owner | None:
    """The owner ``folder/owner.json`` records (None where there is none); a damaged record raises
    OutputFolderError naming the file."""
    path = Path(folder) / OWNER_FILE
    if not path.exists():
        return None
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise OutputFolderError(f"{path}: damaged ownership record, not readable JSON ({e}); "
                                "remove the folder or the file") from None
    if not (isinstance(d, dict) and isinstance(d.get("job"), str) and isinstance(d.get("identity"), dict)):
        raise OutputFolderError(f"{path}: damaged ownership record, 'job' (a string) and 'identity' "
                                "(an object) are wanted; remove the folder or the file")
    return Owner(d["job"], d["identity"])


def _entries(folder: Path) -> list[str]:
    return sorted(e.name for e in folder.iterdir() if e.name not in _BOOKKEEPING)


def _names(items: list[str]) -> str:
    shown = ", ".join(items[:_SHOWN])
    return shown + (f" and {len(items) - _SHOWN} more" if len(items) > _SHOWN else "")


@dataclass(frozen=True)
class _Plan:
    """What a claim does once it holds the lock: which entries it deletes first."""

    delete: tuple[str, ...]


def check_folder(folder: str | os.PathLike, owner: Owner, *, overwrite: bool = False, resume: bool = False,
                 legacy: Collection[str] = (), adopt_legacy: bool = False, probe_lock: bool = True) -> _Plan:
    """Check that ``owner`` may write ``folder`` (see the module docstring); create and change nothing.
    Raises OutputFolderError with one line; returns what the claim deletes first. ``probe_lock``
    False: the caller holds the lock itself."""
    if overwrite and resume:
        raise OutputFolderError("--overwrite and --resume exclude each other: resume continues the "
                                "folder's job, overwrite deletes its output")
    path = Path(folder)
    if path.exists() and not path.is_dir():
        raise OutputFolderError(f"{path} is an existing file; an output folder is wanted")
    if not path.exists():
        if resume:
            raise OutputFolderError(f"{path} does not exist: there is no {owner.job} output to resume")
        return _Plan(())
    pid = held_by(path) if probe_lock else None
    if pid is not None:
        raise FolderLockedError(f"{path} is in use by process {pid} (it holds {path / LOCK_FILE}); wait "
                                "until it ends, or choose another folder")
    holder = read_owner(path)
    entries = _entries(path)
    if holder is not None:
        diffs = owner.differences(holder)
        if diffs and not overwrite:
            what = ("another job's output" if holder.job != owner.job
                    else f"the output of another {owner.job} configuration")
            raise OutputFolderError(f"{path} holds {what} ({holder.job}; " + "; ".join(diffs)
                                    + "): choose another folder, or --overwrite to delete it")
        if overwrite:
            return _Plan(tuple(entries))
        return _Plan(())
    temporary = {f.name for f in iter_temporaries(path)}  # an interrupted write's: removable under the lock
    own = [e for e in entries if any(fnmatch.fnmatchcase(e, pattern) for pattern in legacy)]
    foreign = [e for e in entries if e not in own and e not in temporary]
    if foreign:
        raise OutputFolderError(f"{path} holds files no {owner.job} job wrote ({_names(foreign)}) and no "
                                f"{OWNER_FILE}: choose an empty or new folder (they are not deleted, not "
                                "even with --overwrite)")
    if overwrite:
        return _Plan(tuple(own) + tuple(sorted(temporary)))
    if own and not adopt_legacy:
        raise OutputFolderError(f"{path} holds an earlier {owner.job} output ({_names(own)}) without an "
                                f"{OWNER_FILE} naming its configuration: --overwrite to delete it, or "
                                "choose another folder")
    if resume and not own:
        raise OutputFolderError(f"{path} holds no {owner.job} output to resume")
    return _Plan(())


def check_job(folder: str | os.PathLike, job: str, *, overwrite: bool = False, legacy: Collection[str] = (),
              adopt_legacy: bool = False) -> None:
    """The part of ``check_folder`` a job can make before it knows its identity: ``folder`` holds no
    other job's output and no unrelated files (so that the job's own checks of its files, e.g. a
    resume's, judge its files only). Creates nothing; raises OutputFolderError with one line."""
    path = Path(folder)
    holder = read_owner(path) if path.is_dir() else None
    if holder is None or holder.job != job:
        check_folder(path, Owner(job, {}), overwrite=overwrite, legacy=legacy, adopt_legacy=adopt_legacy)


def _delete(path: Path, names: Collection[str]) -> None:
    for name in names:
        p = path / name
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        else:  # a file, or a link (never followed)
            p.unlink(missing_ok=True)


def _read_pid(lock_path: Path) -> str:
    try:
        text = lock_path.read_text(encoding="ascii", errors="replace").strip()
    except OSError:
        return "?"
    return text.split()[0] if text else "?"


class ClaimedFolder:
    """A folder held by this process (see ``claim_folder``): ``path``, ``owner``, ``release()``."""

    def __init__(self, path: Path, owner: Owner, fd: int) -> None:
        self.path = path
        self.owner = owner
        self._fd: int | None = fd
        self._pid = os.getpid()

    @property
    def held(self) -> bool:
        return self._fd is not None

    def release(self) -> None:
        """Give the lock back (the OS does it at exit too); the lock file stays (see the module doc)."""
        if self._fd is not None:
            fd, self._fd = self._fd, None
            try:  # a forked worker shares the lock with its parent: it only closes its copy
                if os.getpid() == self._pid:
                    fcntl.flock(fd, fcntl.LOCK_UN)
            finally:
                os.close(fd)

    def record(self, identity: dict[str, Any]) -> None:
        """Record a new identity for the held folder's job (``owner.json``), for a job whose
        configuration grew on a resume in a way that keeps every result it holds (the generalisation
        benchmark's seeds); refused once the lock is given back."""
        if self._fd is None:
            raise OutputFolderError(f"{self.path}: the lock was given back; claim the folder again")
        self.owner = Owner(self.owner.job, identity)
        atomic_write_json(self.path / OWNER_FILE, self.owner.to_dict())

    def __enter__(self) -> ClaimedFolder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()

    def __del__(self) -> None:  # a claim dropped without release must not hold the folder
        self.release()


def _lock(path: Path, owner: Owner, wait_s: float = 0.0) -> int:
    lock_path = path / LOCK_FILE
    fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)  # no O_TRUNC: the holder's pid stays readable
    deadline = time.monotonic() + wait_s
    while True:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            break
        except OSError as e:
            if e.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                os.close(fd)
                raise
            if time.monotonic() >= deadline:
                os.close(fd)
                pid = _read_pid(lock_path)
                raise FolderLockedError(f"{path} is in use by process {pid} (it holds {lock_path}); wait "
                                        "until it ends, or choose another folder") from None
            time.sleep(0.05)
    os.ftruncate(fd, 0)
    os.write(fd, f"{os.getpid()} {owner.job}\n".encode("ascii", errors="replace"))
    return fd


def claim_folder(folder: str | os.PathLike, job: str, identity: dict[str, Any], *, overwrite: bool = False,
                 resume: bool = False, legacy: Collection[str] = (), adopt_legacy: bool = False,
                 wait_s: float = 0.0, record: bool = True) -> ClaimedFolder:
    """Check, create, lock and record ``folder`` for ``job`` of ``identity`` (see the module docstring).
    Use it as a context manager (or call ``release()``); raises OutputFolderError (FolderLockedError
    where another process holds the folder) with one line, having created nothing. ``wait_s``: how
    long to wait for another holder to finish (for jobs whose processes share a folder and take
    turns writing it, as tune's workers of one study). ``record`` False: an adopted legacy folder
    gets no ``owner.json`` (a job that only rewrites a summary there leaves the folder as it was)."""
    owner = Owner(job, identity)
    path = Path(folder)
    check_folder(path, owner, overwrite=overwrite, resume=resume, legacy=legacy, adopt_legacy=adopt_legacy,
                 probe_lock=wait_s <= 0)
    made = _missing_parents(path)
    path.mkdir(parents=True, exist_ok=True)
    fd: int | None = None
    try:
        fd = _lock(path, owner, wait_s)
        # again under the lock: another process may have claimed or written the folder meanwhile
        plan = check_folder(path, owner, overwrite=overwrite, resume=resume, legacy=legacy,
                            adopt_legacy=adopt_legacy, probe_lock=False)
        _delete(path, plan.delete)
        holder = read_owner(path)
        if holder != owner and (record or holder is not None):
            atomic_write_json(path / OWNER_FILE, owner.to_dict())
    except BaseException:
        if fd is not None:  # only the lock's holder may remove what it made (the lock file with it)
            _remove_made(made)
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)
        raise
    return ClaimedFolder(path, owner, fd)


def _missing_parents(path: Path) -> list[Path]:
    """``path`` and its ancestors that do not exist yet, deepest first."""
    made = []
    p = path.absolute()
    while not p.exists() and p != p.parent:
        made.append(p)
        p = p.parent
    return made


def _remove_made(made: list[Path]) -> None:
    """Remove the folders a refused claim made (only while they hold nothing but its lock file)."""
    for p in made:
        try:
            (p / LOCK_FILE).unlink(missing_ok=True)
            p.rmdir()
        except OSError:
            return


def hold_folder(folder: str | os.PathLike, job: str) -> ClaimedFolder:
    """Lock an existing folder of another job without claiming it (no ownership check, no record):
    for a study that adds its files to that job's folder, as compare_backends to a benchmark's. A
    folder another process holds is refused (FolderLockedError, one line)."""
    path = Path(folder)
    if not path.is_dir():
        raise OutputFolderError(f"{path} is not an existing folder")
    owner = Owner(job, {})
    return ClaimedFolder(path, owner, _lock(path, owner))


def held_by(folder: str | os.PathLike) -> int | None:
    """The pid of the live process holding ``folder``'s lock, None where none does (a probe: it
    takes and gives back the lock, creating nothing where there is no lock file)."""
    lock_path = Path(folder) / LOCK_FILE
    if not lock_path.is_file():
        return None
    fd = os.open(lock_path, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        pid = _read_pid(lock_path)
        return int(pid) if pid.isdigit() else -1
    finally:
        os.close(fd)  # closing gives a taken lock back
    return None


def iter_temporaries(folder: Path) -> Iterator[Path]:
    """Temporary files of an interrupted atomic write (``.NAME.XXXX.tmp``, or ``.tmp.zip`` where SB3
    added its suffix) directly in ``folder``."""
    if folder.is_dir():
        for f in folder.iterdir():
            if f.is_file() and f.name.startswith(".") and f.name.endswith((".tmp", ".tmp.zip")):
                yield f


def remove_stale_temporaries(claim: ClaimedFolder, subfolders: Collection[str] = ()) -> list[Path]:
    """Delete the temporary files of interrupted writes in the claimed folder and ``subfolders`` of it.
    Only a held claim may do it: the lock's holder is the folder's only writer, so no temporary file
    there belongs to a live process."""
    if not claim.held:
        raise RuntimeError(f"{claim.path}: stale temporaries are removed only under the folder's lock")
    stale = [f for d in (claim.path, *(claim.path / s for s in subfolders)) for f in iter_temporaries(d)]
    for f in stale:
        f.unlink(missing_ok=True)
    return stale
