"""Constraint monitor for the output bounds -F1(t) < y < F2(t)."""

from __future__ import annotations

from hydro_env.jit import njit


@njit
def bound_margin(y, f1, f2):
    """Distance [m] from y to the nearer bound; <= 0 means the constraint is violated."""
    return min(y + f1, f2 - y)
