"""One place for argument checks: every error names the field, the value and the allowed range."""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any


def check_range(
    name: str,
    value: float,
    low: float = -math.inf,
    high: float = math.inf,
    *,
    low_open: bool = False,
    high_open: bool = False,
) -> float:
    """Return ``float(value)`` or raise ValueError naming ``name``, the value and the range."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    lo_ok = x > low if low_open else x >= low
    hi_ok = x < high if high_open else x <= high
    if not (math.isfinite(x) or (x == high == math.inf)) or not lo_ok or not hi_ok:
        lb = "(" if low_open else "["
        rb = ")" if high_open else "]"
        raise ValueError(f"{name} = {value!r} is outside the allowed range {lb}{low}, {high}{rb}")
    return x


def check_positive(name: str, value: float) -> float:
    return check_range(name, value, 0.0, math.inf, low_open=True, high_open=True)


def check_nonnegative(name: str, value: float) -> float:
    return check_range(name, value, 0.0, math.inf, high_open=True)


def check_choice(name: str, value: Any, choices: Iterable[Any]) -> Any:
    options = list(choices)
    if value not in options:
        raise ValueError(f"{name} = {value!r} is not one of the accepted values: {options}")
    return value


def check_keywords(what: str, given: Iterable[str], accepted: Iterable[str]) -> None:
    """Raise TypeError for unknown keywords, listing the accepted ones."""
    accepted = sorted(set(accepted))
    unknown = sorted(set(given) - set(accepted))
    if unknown:
        raise TypeError(f"unknown {what} keyword(s) {unknown}; accepted: {accepted}")
