"""experiments.studies.limit_cycle's windows on series built by hand."""

from __future__ import annotations

import numpy as np
import pytest

from experiments.studies.limit_cycle import windows


def test_windows_count_errors_bounds_and_chatter() -> None:
    t = (np.arange(40) + 1) * 0.01
    a = np.where(np.arange(40) < 20, 0.5, np.where(np.arange(40) % 2 == 0, 1.0, -1.0))  # then chatter
    agent = {"t": t, "e": np.where(np.arange(40) < 20, 1e-5, -2e-3), "a": a}
    loop = {"t": t, "e": np.full(40, 3e-5), "a": np.zeros(40)}
    first, second = windows(agent, loop, 0.2, 0.0, 0.4)
    assert first["agent_abs_e_m"] == pytest.approx(1e-5) and second["agent_abs_e_m"] == pytest.approx(2e-3)
    assert first["loop_abs_e_m"] == pytest.approx(3e-5) == second["loop_abs_e_m"]
    assert (first["at_bound"], first["opposite_bounds"]) == (0.0, 0.0)
    assert (second["at_bound"], second["opposite_bounds"], second["agent_abs_a"]) == (1.0, 1.0, 1.0)
