"""The one compilation switch of the project: numba's njit with an on-disk cache.

Set ``HYDROSERVO_DISABLE_JIT=1`` (or numba's own ``NUMBA_DISABLE_JIT=1``) to run the kernels as
plain Python, e.g. for debugging; results are the same, only slower.
"""

from __future__ import annotations

import os

import numba

_DISABLED = os.environ.get("HYDROSERVO_DISABLE_JIT", "0") == "1"


def njit(func=None, **kwargs):
    """``numba.njit(cache=True)``: compiled once per machine, then loaded from ``__pycache__``."""
    kwargs.setdefault("cache", True)
    kwargs.setdefault("nogil", True)

    def wrap(f):
        return f if _DISABLED else numba.njit(**kwargs)(f)

    return wrap(func) if func is not None else wrap
