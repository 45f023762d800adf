"""Delay margin of every controller's default gains (docs/TUNING.md, REPRODUCTION.md).

The real-time stack delivers commands late now and then (p99 1-2 ms, gaps of tens of
ms): every default gain set must keep Case 1 bounded with 3 periods of command delay
plus up to 1 of jitter (peak tracking error after 1 s below 5 mrad), and BSMC-NN's
nominal RMS LOS rate may not pay more than 25 % for it (<= 5.2 mrad/s).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from isp_core.controllers import CONTROLLER_TYPES
from isp_core.simulation import Scenario, SimResult, simulate

SCEN = Path(__file__).resolve().parents[2] / "config" / "scenarios"


def _case1(kind: str, delay: int, jitter: int, duration_s: float = 3.0) -> SimResult:
    sc = (
        Scenario.load([SCEN / "case1.yaml"])
        .with_overrides("/**", {"scenario.duration_s": duration_s})
        .with_controller(kind)
    )
    if delay or jitter:
        sc = sc.with_overrides(
            "isp_plant",
            {
                "faults.command_link.enabled": True,
                "faults.command_link.start_s": 0.0,
                "faults.command_link.delay_steps": delay,
                "faults.command_link.jitter_steps": jitter,
                "faults.command_link.loss_probability": 0.0,
            },
        )
    return simulate(sc)


@pytest.mark.parametrize("kind", CONTROLLER_TYPES)
def test_bounded_with_three_periods_plus_jitter(kind: str) -> None:
    res = _case1(kind, 3, 1)
    assert np.all(np.isfinite(res.los_angle_rad))
    m = res.metrics(axis=0, transient_s=1.0)[0]
    assert m.tracking_error_peak_mrad < 5.0, (kind, m.tracking_error_peak_mrad)


def test_bsmc_nn_nominal_cost_of_the_margin() -> None:
    res = _case1("bsmc_nn", 0, 0, duration_s=6.0)
    rate = res.metrics(axis=0, transient_s=1.0)[0].los_rate_rms_mrad_s
    assert rate <= 5.2, rate


def test_paper_adaptation_loses_the_gimbal_with_delay() -> None:
    """The guard: Eqs. 48-49 as written (no bound, no saturation rule) diverge at 3+1."""
    sc = (
        Scenario.load([SCEN / "case1.yaml"])
        .with_overrides("/**", {"scenario.duration_s": 3.0})
        .with_controller("bsmc_nn")
        .with_overrides(
            "isp_controller",
            {
                "bsmc_nn.robust": "none",
                "bsmc_nn.saturation_freeze": False,
                "bsmc_nn.max_adapt_step_s": 1e3,
            },
        )
        .with_overrides(
            "isp_plant",
            {
                "faults.command_link.enabled": True,
                "faults.command_link.delay_steps": 3,
                "faults.command_link.jitter_steps": 1,
                "faults.command_link.loss_probability": 0.0,
            },
        )
    )
    m = simulate(sc).metrics(axis=0, transient_s=1.0)[0]
    assert m.tracking_error_peak_mrad > 100.0
