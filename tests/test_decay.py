"""analysis.decay: the fitted exponential rate against analytic ones; Fig. 5 by rates."""

from __future__ import annotations

import math

import numpy as np
import pytest

from analysis.decay import decay_rate
from analysis.experiment import run_experiment
from gmpc.errors import ValidationError


@pytest.mark.parametrize("tau", [2.0, 21.0])
def test_rate_of_a_synthetic_exponential(tau: float) -> None:
    dt = 0.02
    t = np.arange(7500) * dt  # 150 s
    e = 0.05 * np.exp(-t / tau)
    e[:100] = 0.3  # a 2 s start transient, left out by the window (t_start = 5 s)
    assert decay_rate(e, dt) == pytest.approx(1.0 / tau, rel=1e-9)


def test_floor_window_and_edge_cases() -> None:
    dt = 0.02
    t = np.arange(5000) * dt
    e = np.maximum(1e-3 * np.exp(-0.5 * t), 1e-16)  # hits a numerical floor at ~55 s
    assert decay_rate(e, dt) == pytest.approx(0.5, rel=1e-9)  # the floor is left out
    assert decay_rate(e, dt, floor=0.0) < 0.4  # fitting the floor biases the rate
    assert math.isnan(decay_rate(np.full(100, 1e-12), dt))  # nothing above the floor
    assert decay_rate(0.01 * np.exp(0.1 * t), dt) == pytest.approx(-0.1, rel=1e-9)  # grows
    with pytest.raises(ValidationError, match="e"):
        decay_rate(-np.ones(10), dt)
    with pytest.raises(ValidationError, match="t_start"):
        decay_rate(np.ones(10), dt, t_start=-1.0)


def test_fig5_claims_are_rates_and_the_papers_window(tmp_path) -> None:
    res = run_experiment("fig5", tmp_path, progress=False, figures=False)
    s = res.summary.set_index("label")
    rate = s["e_p_decay_rate_mean"]
    assert rate["GMPC improved"] > 5 * rate["GMPC naive"]
    assert 1 / rate["GMPC naive"] == pytest.approx(21.0, rel=0.1)  # time constant ~21 s
    assert s.loc["GMPC naive", "e_p_ss_mean"] >= 0.01  # 33 s window: >= 1 cm left
    assert all(c["holds"] for c in res.claims) and len(res.claims) == 5
    long = run_experiment("fig5_long", tmp_path / "long", quick=True, progress=False,
                          figures=False)
    L = long.summary.set_index("label")
    assert L.loc["GMPC naive", "e_p_ss_mean"] < 1e-3  # still decaying at 100 s: no bias
    assert L.loc["GMPC naive", "e_p_decay_rate_mean"] == pytest.approx(
        rate["GMPC naive"], rel=0.1)  # the same rate from the 33 s and the long run
    assert all(c["holds"] for c in long.claims)
