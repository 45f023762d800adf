"""The paper's comparison claims (Sec. IV-B) under the fair tuning of config/controller.yaml.

Claim (Ding et al., Sec. IV-B): BSMC-NN beats BSMC, which beats SMC, on the peak tracking
error and the RMS LOS rate in Case 1 (Eq. 52) and Case 2 (Eq. 53), with the torque always
within the 0.5 N m limit. Each relation is its own test. Relations that do not hold in this
reproduction are ``xfail(strict=True)`` with the finding (docs/REPRODUCTION.md): the test
fails (XPASS) as soon as the finding changes, so it stays a real check.

Runs: the default configuration plus ``config/scenarios/case{1,2}.yaml``, shortened to 3 s
(Case 1: the 1 s acquisition plus two whole 1 Hz periods; Case 2: the 1.375-1.875 s bump
plus 1.1 s of recovery). Metrics are those of the tuning cost (tools/tune.py): elevation,
RMS LOS rate after 1 s, peak tracking error (Case 1 whole run, Case 2 after 1 s). No
expected values: only orderings and the limit.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from isp_core.controllers import validate_gains
from isp_core.simulation import Scenario, SimResult, simulate

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "config" / "scenarios"
CONTROLLERS = ("bsmc_nn", "bsmc", "smc", "pid", "adrc")
DURATION_S = {"case1": 3.0, "case2": 3.0}
#: The initial catch of the moving base (the gimbal starts at rest) may use the limit.
GRACE_S = 0.2


def _scenario(case: str) -> Scenario:
    sc = Scenario.load([SCENARIOS / f"{case}.yaml"])
    return sc.with_overrides("/**", {"scenario.duration_s": DURATION_S[case]})


@pytest.fixture(scope="module")
def runs() -> dict[str, dict[str, SimResult]]:
    out: dict[str, dict[str, SimResult]] = {}
    for case in DURATION_S:
        sc = _scenario(case)
        out[case] = {c: simulate(sc.with_controller(c)) for c in CONTROLLERS}
    return out


def _metric(res: SimResult, case: str, name: str) -> float:
    m = res.metrics(axis=0, transient_s=1.0)[0]
    if name == "peak":
        v = m.tracking_error_peak_total_mrad if case == "case1" else m.tracking_error_peak_mrad
    elif name == "rate":
        v = m.los_rate_rms_mrad_s
    elif name == "ptp":
        v = m.los_angle_ptp_mrad
    else:
        raise ValueError(name)
    assert v is not None and math.isfinite(v)
    return float(v)


def _xfail(reason: str) -> Any:
    return pytest.mark.xfail(strict=True, reason=f"{reason}; see docs/REPRODUCTION.md")


#: A relation holds if the better controller is at least this fraction lower: differences
#: under 1 % are not resolved (the paper's smallest claimed margin is 1.9 %, Case 2 vs SMC).
MARGIN = 0.01

SMC_PEAK = (
    "fairly tuned BSMC (F_bar = 5, phi = 0) has a larger peak error than SMC (eta = 5): "
    "same linear part at equal poles, SMC's small switching term helps"
)
SMC_RATE = "BSMC and SMC have the same linear part at equal poles: RMS LOS rates agree to <0.1 %"

# (case, metric, better, worse): "better" has the smaller value according to the paper.
CLAIMS = [
    pytest.param("case1", "peak", "bsmc_nn", "bsmc", id="case1-peak-bsmc_nn<bsmc"),
    pytest.param("case1", "rate", "bsmc_nn", "bsmc", id="case1-rate-bsmc_nn<bsmc"),
    pytest.param("case1", "peak", "bsmc", "smc", id="case1-peak-bsmc<smc", marks=_xfail(SMC_PEAK)),
    pytest.param("case1", "rate", "bsmc", "smc", id="case1-rate-bsmc<smc", marks=_xfail(SMC_RATE)),
    pytest.param("case1", "rate", "bsmc_nn", "smc", id="case1-rate-bsmc_nn<smc"),
    pytest.param("case2", "peak", "bsmc_nn", "bsmc", id="case2-peak-bsmc_nn<bsmc"),
    pytest.param("case2", "rate", "bsmc_nn", "bsmc", id="case2-rate-bsmc_nn<bsmc"),
    pytest.param("case2", "ptp", "bsmc_nn", "bsmc", id="case2-ptp-bsmc_nn<bsmc"),
    pytest.param("case2", "peak", "bsmc", "smc", id="case2-peak-bsmc<smc", marks=_xfail(SMC_PEAK)),
    pytest.param("case2", "rate", "bsmc", "smc", id="case2-rate-bsmc<smc", marks=_xfail(SMC_RATE)),
    pytest.param("case2", "rate", "bsmc_nn", "smc", id="case2-rate-bsmc_nn<smc"),
]


@pytest.mark.parametrize(("case", "metric", "better", "worse"), CLAIMS)
def test_paper_ordering(
    runs: dict[str, dict[str, SimResult]], case: str, metric: str, better: str, worse: str
) -> None:
    a = _metric(runs[case][better], case, metric)
    b = _metric(runs[case][worse], case, metric)
    assert a < (1.0 - MARGIN) * b, f"{case} {metric}: {better} {a:.4g} vs {worse} {b:.4g}"


@pytest.mark.parametrize("case", list(DURATION_S))
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_torque_within_limit(
    runs: dict[str, dict[str, SimResult]], case: str, controller: str
) -> None:
    """Applied torque never beyond T_max; designed torque T_c inside it after the catch."""
    res = runs[case][controller]
    limit = res.torque_limit_nm
    assert np.all(np.isfinite(res.torque_applied_nm))
    assert np.max(np.abs(res.torque_applied_nm)) <= limit * (1.0 + 1e-9)
    late = res.t_s >= GRACE_S
    assert np.max(np.abs(res.torque_cmd_nm[:, late])) <= limit


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_config_gains_respect_stability_conditions(controller: str) -> None:
    """The chosen gains pass validate_gains (paper's conditions after Eq. 51)."""
    validate_gains(controller, _scenario("case1").controller)
