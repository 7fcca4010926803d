"""A job's command line in a process of its own, forked from the process pool's fork server
(:func:`agents.job_backend.pool_context`) instead of a new interpreter.

``python -m experiments.train ...`` in a fresh interpreter spends about 2.5 CPU-s importing torch,
Stable-Baselines3 and numba before it reaches the folder's lock; the fork server has them imported
already, so the child starts in milliseconds. It is still another process (its own pid, its own
file descriptors: the fork server holds none of the test's locks), and it runs the module as
``python -m`` does (``runpy``, ``__main__``, ``sys.argv``), with its stdout and stderr in files.
What differs from a new interpreter: torch's one thread (the fork server's setting) and no atexit
handlers at the end (the project registers none)."""

from __future__ import annotations

import itertools
import os
import runpy
import sys
import time
from multiprocessing.process import BaseProcess
from pathlib import Path

from agents.job_backend import pool_context

_COUNT = itertools.count()  # each child's log files get a name of their own


def _run(module: str | None, code: str | None, argv: list[str], stdout: str, stderr: str) -> None:
    """The child: both streams to their files (file descriptors too, for what writes below Python),
    then the module as ``__main__`` (or the code, as ``python -c`` runs it); its SystemExit code is
    the process's exit code."""
    for fd, path in ((1, stdout), (2, stderr)):
        f = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.dup2(f, fd)
        os.close(f)
    sys.stdout = open(1, "w", buffering=1, closefd=False)
    sys.stderr = open(2, "w", buffering=1, closefd=False)
    if code is not None:
        sys.argv = ["-c", *argv]
        exec(compile(code, "<string>", "exec"), {"__name__": "__main__"})
        return
    assert module is not None
    sys.argv = [module, *argv]
    runpy.run_module(module, run_name="__main__", alter_sys=True)


class CliProcess:
    """``python -m MODULE ARGV`` (or, with ``code``, ``python -c CODE ARGV``) as a child process:
    ``pid``, ``poll()``, ``wait()``, ``kill()``, and ``stdout`` / ``stderr`` (the text written so far)."""

    def __init__(self, module: str | None, argv: list[str], logs: Path, *, code: str | None = None) -> None:
        logs.mkdir(parents=True, exist_ok=True)
        stem = f"{module or 'c'}.{os.getpid()}.{next(_COUNT)}"
        self._out, self._err = logs / f"{stem}.out", logs / f"{stem}.err"
        self._proc: BaseProcess = pool_context().Process(
            target=_run, args=(module, code, list(argv), str(self._out), str(self._err)))
        self._proc.start()
        assert self._proc.pid is not None
        self.pid: int = self._proc.pid

    def poll(self) -> int | None:
        """The exit code, or None while the process runs (a signal's: minus its number)."""
        return self._proc.exitcode

    def wait(self, timeout: float | None = None) -> int | None:
        self._proc.join(timeout)
        return self._proc.exitcode

    def kill(self) -> None:
        """SIGKILL, as a crash or ``kill -9`` would end the job, then reap it."""
        if self._proc.exitcode is None:
            self._proc.kill()
        self._proc.join()

    @property
    def stdout(self) -> str:
        return self._out.read_text() if self._out.exists() else ""

    @property
    def stderr(self) -> str:
        return self._err.read_text() if self._err.exists() else ""

    def wait_for_output(self, line: str, timeout: float = 120) -> None:
        """Until the child has printed ``line`` on its stdout (it must not end before)."""
        deadline = time.monotonic() + timeout
        while line not in self.stdout.splitlines():
            assert self.poll() is None, f"ended with {self.poll()} before printing {line!r}: {self.stderr}"
            assert time.monotonic() < deadline, f"did not print {line!r} within {timeout} s"
            time.sleep(0.01)


def run_cli(module: str | None, argv: list[str], logs: Path, timeout: float = 300, *,
            code: str | None = None) -> CliProcess:
    """Run ``python -m MODULE ARGV`` (or ``python -c CODE ARGV``) to its end (killed after ``timeout``
    s) and return it."""
    p = CliProcess(module, argv, logs, code=code)
    if p.wait(timeout) is None:
        p.kill()
        raise TimeoutError(f"python {module or '-c'} {' '.join(argv)} ran past {timeout} s")
    return p
