"""Safety supervisor: every condition injected, the reaction and state checked; never NaN."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from isp_core.controllers import CONTROLLER_TYPES, make_controller
from isp_core.controllers.estimator import los_axis_rates
from isp_core.safety import SafetyParams, SafetyState, SafetySupervisor, ramp_factor
from isp_core.simulation import Scenario, simulate
from isp_core.trajectory import ReferenceSample

from isp_core.config import ConfigError, load_node_params

SCEN = Path(__file__).resolve().parents[2] / "config" / "scenarios"
DT = 1e-3
S = SafetyState


def _flat(**over: Any) -> dict[str, Any]:
    flat = load_node_params("isp_controller")
    flat.update({f"safety.{k}": v for k, v in over.items()})
    return flat


def _sup(n: int = 1, kind: str = "bsmc_nn", **over: Any) -> SafetySupervisor:
    flat = _flat(**over)
    flat["type"] = kind
    sup = SafetySupervisor.from_params(make_controller(flat, n), flat)
    sup.reset(np.tile([0.1, 0.0], (n, 1)), np.tile([0.1, 0.0], (n, 1)))
    return sup


def _ref(n: int = 1) -> ReferenceSample:
    z = np.zeros((n, 2))
    return ReferenceSample(np.tile([0.1, 0.0], (n, 1)), z, z)


def _gyro(n: int = 1, w: float = 0.01) -> np.ndarray:
    return np.tile([w, 0.0, 0.002], (n, 1))


def _run(sup: SafetySupervisor, k0: int, k1: int, **kw: Any) -> list[Any]:
    outs = []
    n = sup.n_batch
    for k in range(k0, k1):
        g = kw.get("gyro", _gyro(n))
        enc = kw.get("enc", np.tile([0.1 + 1e-4 * k, 0.0], (n, 1))) if k % 8 == 0 else None
        outs.append(sup.step(kw.get("t", k * DT), g(k) if callable(g) else g, enc, _ref(n)))
    return outs


def test_params_and_levels() -> None:
    with pytest.raises(ConfigError, match="below"):
        SafetyParams.from_params(_flat(encoder_min_rad=[1.0, 0.0], encoder_max_rad=[0.5, 1.0]))
    with pytest.raises(ConfigError, match="fallback_angle_delay_s: the first delay"):
        SafetyParams.from_params(_flat(fallback_angle_delay_s=[0.02, 0.02]))
    assert [s.level for s in S] == [0, 0, 1, 1, 2]
    np.testing.assert_allclose(
        ramp_factor(1.0, np.array([0.9, 0.98, -np.inf]), 0.04), [1.0, 0.5, 1.0], rtol=1e-12
    )


def test_pass_through_bit_identical_in_closed_loop() -> None:
    sc = Scenario.load([SCEN / "case1.yaml"]).with_overrides("/**", {"scenario.duration_s": 0.5})
    a = simulate(sc)
    b = simulate(sc.with_overrides("isp_controller", {"safety.enabled": True}))
    np.testing.assert_array_equal(a.torque_sent_nm, b.torque_sent_nm)
    assert b.safety_state is not None and not b.safety_state.any()


def test_gyro_dropout_holds_then_recovers() -> None:
    sup = _sup()
    last = _run(sup, 0, 50)[-1].torque_sat_nm.copy()
    for k in range(50, 53):  # 3 ms < gyro_timeout_s
        gyro = None if k % 2 else np.full((1, 3), np.nan)
        out = sup.step(k * DT, gyro, None, _ref())
        assert sup.state == S.HOLDING and "gyro dropout" in sup.status.reason
        np.testing.assert_array_equal(out.torque_sat_nm, last)
    _run(sup, 53, 54)
    assert sup.state == S.NORMAL and sup.status.gyro_dropouts == 1


def test_gyro_lost_latches_fault_until_cleared_then_ramps() -> None:
    sup = _sup(takeover_ramp_s=0.01)
    _run(sup, 0, 60)  # 59 ms of samples: the latch is armed (safety.gyro_timeout_s 50 ms)
    outs = _run(sup, 60, 310, gyro=None)  # 250 ms > safety.gyro_lost_latch_s = 0.2 s
    assert sup.state == S.FAULT and "gyro lost" in sup.status.reason
    np.testing.assert_array_equal(outs[-1].torque_sat_nm, 0.0)
    outs = _run(sup, 310, 320)  # the gyro is back, the fault stays latched
    assert sup.state == S.FAULT and all(np.all(o.torque_sat_nm == 0.0) for o in outs)
    sup.clear_fault()
    outs = _run(sup, 320, 340)
    assert sup.member_states[0] == S.NORMAL
    t = np.array([o.torque_sat_nm[0] for o in outs])
    np.testing.assert_array_equal(t[0], 0.0)  # the ramp starts at zero torque
    assert np.abs(t[:10]).max() <= 0.5 and sup.status.faults_latched == 1


def test_a_gyro_that_starts_late_is_not_a_lost_gyro() -> None:
    """The start rule: sample 0, then 320 ms of silence (a source, or DDS, late at start)."""
    sup = _sup(takeover_ramp_s=0.01)
    _run(sup, 0, 1)
    outs = _run(sup, 1, 320, gyro=None)  # beyond safety.gyro_lost_latch_s = 0.2 s
    assert sup.state == S.HOLDING and "before its stream was steady" in sup.status.reason
    assert sup.status.faults_latched == 0
    assert all(np.all(o.torque_sat_nm == 0.0) for o in outs[60:])
    outs = _run(sup, 320, 400)  # it comes: re-initialised, ramped in from zero
    assert sup.state == S.NORMAL and sup.status.faults_latched == 0
    assert outs[0].torque_sat_nm.tolist() == [[0.0, 0.0]]
    _run(sup, 400, 650, gyro=None)  # armed now: the same silence latches
    assert sup.state == S.FAULT and "gyro lost (no valid sample" in sup.status.reason


def test_gyro_lost_briefly_zero_torque_then_reinit_and_ramp() -> None:
    sup = _sup(takeover_ramp_s=0.01, gyro_timeout_s=0.005)
    _run(sup, 0, 50)
    outs = _run(sup, 50, 100, gyro=None)  # 50 ms: beyond gyro_timeout_s, within the latch
    assert sup.state == S.HOLDING and "zero torque until it returns" in sup.status.reason
    assert all(np.all(o.torque_sat_nm == 0.0) for o in outs[6:])
    outs = _run(sup, 100, 130)  # back: re-initialised, ramped in from zero, no fault
    assert sup.status.faults_latched == 0
    assert outs[0].torque_sat_nm.tolist() == [[0.0, 0.0]]
    assert sup.state == S.NORMAL


def test_gyro_out_of_range_faults() -> None:
    sup = _sup()
    _run(sup, 0, 10)
    out = sup.step(0.01, np.array([[9.0, 0.0, 0.0]]), None, _ref())
    assert sup.state == S.FAULT and "out of range" in sup.status.reason
    np.testing.assert_array_equal(out.torque_sat_nm, 0.0)


def test_encoder_missing_falls_back_to_rate_damping_by_hand() -> None:
    sup = _sup()
    _run(sup, 0, 16)
    g = np.array([[0.02, 0.01, -0.03]])
    for k in range(16, 80):
        out = sup.step(k * DT, g, None, _ref())
    assert sup.state == S.FALLBACK and "no encoder sample" in sup.status.reason
    kd = np.array(sup.params.fallback_damping_nm_s_rad)
    want = -kd * los_axis_rates(g, np.array([0.1 + 1e-4 * 8]))
    np.testing.assert_allclose(out.torque_sat_nm, want, rtol=1e-12)
    _run(sup, 80, 81)  # k = 80 carries an encoder sample: back, ramping in
    assert sup.state == S.RECOVERING
    _run(sup, 81, 140)
    assert sup.state == S.NORMAL and sup.status.encoder_fallbacks == 1


def test_encoder_frozen_only_while_gyro_moves() -> None:
    quiet = _sup()
    _run(quiet, 0, 400, enc=np.array([[0.1, 0.0]]), gyro=_gyro(1, 1e-4))
    assert quiet.state == S.NORMAL  # still base, still encoder: no alarm
    moving = _sup()
    _run(moving, 0, 400, enc=np.array([[0.1, 0.0]]), gyro=_gyro(1, 0.2))
    assert moving.state == S.FALLBACK and "frozen" in moving.status.reason


def test_encoder_out_of_range_faults() -> None:
    sup = _sup()
    _run(sup, 0, 8)
    out = sup.step(8 * DT, _gyro(), np.array([[2.0, 0.0]]), _ref())
    assert sup.state == S.FAULT and "encoder out of range" in sup.status.reason
    np.testing.assert_array_equal(out.torque_sat_nm, 0.0)


@pytest.mark.parametrize(("t_next", "word"), [(0.0, "back"), (0.049, "back"), (5.0, "forward")])
def test_time_jump_reinitialises_and_ramps(t_next: float, word: str) -> None:
    sup = _sup()
    last = _run(sup, 0, 50)[-1].torque_sat_nm.copy()
    out = sup.step(t_next, _gyro(), None, _ref())  # the controller itself would raise here
    assert sup.state == S.RECOVERING and word in sup.status.reason
    np.testing.assert_array_equal(out.torque_sat_nm, last)  # blend starts at the last torque
    assert sup.status.time_jumps == 1
    for k in range(1, 80):
        enc = np.array([[0.1 + 1e-4 * k, 0.0]]) if k % 8 == 0 else None
        sup.step(t_next + k * DT, _gyro(), enc, _ref())
    assert sup.state == S.NORMAL


def test_non_finite_time_and_reference_fault() -> None:
    sup = _sup()
    _run(sup, 0, 5)
    out = sup.step(float("nan"), _gyro(), None, _ref())
    assert sup.state == S.FAULT and "non-finite t" in sup.status.reason
    assert np.all(out.torque_sat_nm == 0.0)
    sup2 = _sup()
    bad = ReferenceSample(np.full((1, 2), np.nan), np.zeros((1, 2)), np.zeros((1, 2)))
    out = sup2.step(0.0, _gyro(), np.array([[0.1, 0.0]]), bad)
    assert sup2.state == S.FAULT and "controller error" in sup2.status.reason
    assert np.all(out.torque_sat_nm == 0.0)


def test_per_member_states_and_reason() -> None:
    sup = _sup(n=3)
    _run(sup, 0, 10, gyro=_gyro(3))
    g = _gyro(3)
    g[1] = np.nan
    sup.step(0.010, g, None, _ref(3))
    assert list(sup.member_states) == [S.NORMAL, S.HOLDING, S.NORMAL]
    assert sup.status.reason.startswith("member 1:")


def test_bumpless_takeover_in_closed_loop() -> None:
    """A restarted controller (takeover mid-run) starts from zero torque, no step."""
    sc = Scenario.load([SCEN / "case1.yaml"]).with_overrides("/**", {"scenario.duration_s": 0.3})
    ref = simulate(sc)
    lim = ref.torque_limit_nm
    sup = _sup(takeover_ramp_s=0.05)
    _run(sup, 0, 100)
    sup.takeover()
    outs = _run(sup, 100, 200)
    t = np.array([o.torque_sat_nm[0] for o in outs])
    np.testing.assert_array_equal(t[0], 0.0)
    assert np.abs(np.diff(t[:50], axis=0)).max() < 0.1 * lim  # no bump during the ramp
    assert sup.state == S.NORMAL


@pytest.mark.parametrize("kind", CONTROLLER_TYPES)
def test_fuzz_never_nan_and_always_bounded(kind: str) -> None:
    """Random sequences of every injected condition (numpy fuzzing, seeded)."""
    rng = np.random.default_rng(1234 + len(kind))
    n = 3
    sup = _sup(n=n, kind=kind, takeover_ramp_s=0.01)
    lim = 0.5
    t = 0.0
    q = np.tile([0.1, 0.0], (n, 1))
    seen = set()
    for k in range(1500):
        r = rng.random()
        if r < 0.02:
            t = t - rng.uniform(0, 1.0)  # jump back
        elif r < 0.03:
            t = t + rng.uniform(0.06, 3.0)  # forward
        elif r < 0.035:
            t = float(rng.choice([np.nan, np.inf]))
        else:
            t = t + DT * rng.uniform(0.5, 1.5)  # jitter
        gyro: np.ndarray | None = rng.normal(0, 0.05, (n, 3))
        u = rng.random()
        if u < 0.05:
            gyro = None
        elif u < 0.1 and gyro is not None:
            gyro[rng.integers(n), rng.integers(3)] = rng.choice([np.nan, np.inf, 50.0, -1e300])
        q = q + rng.normal(0, 1e-3, (n, 2))
        enc: np.ndarray | None = q.copy() if k % 8 == 0 and rng.random() > 0.2 else None
        if enc is not None and rng.random() < 0.05:
            enc[rng.integers(n), rng.integers(2)] = rng.choice([np.nan, 3.0, -1e9])
        xd = np.tile([0.1, 0.0], (n, 1)) + rng.normal(0, 0.01, (n, 2))
        if rng.random() < 0.01:
            xd[0, 0] = np.nan
        out = sup.step(t, gyro, enc, ReferenceSample(xd, np.zeros((n, 2)), np.zeros((n, 2))))
        assert np.isfinite(out.torque_sat_nm).all() and np.isfinite(out.torque_cmd_nm).all()
        assert np.abs(out.torque_sat_nm).max() <= lim
        assert out.torque_sat_nm.shape == (n, 2)
        seen.update(int(m) for m in sup.member_states)
        if not np.isfinite(t):
            t = (k + 1) * DT
        if rng.random() < 0.02:
            sup.clear_fault()
    assert {int(S.NORMAL), int(S.HOLDING), int(S.FAULT), int(S.RECOVERING)} <= seen


def _delayed_case1(delay_steps: int, kind: str = "bsmc_nn", **safety: Any) -> Any:
    sc = (
        Scenario.load([SCEN / "case1.yaml"])
        .with_overrides("/**", {"scenario.duration_s": 1.5})
        .with_controller(kind)
        .with_overrides(
            "isp_controller",
            {"safety.enabled": True, **{f"safety.{k}": v for k, v in safety.items()}},
        )
        .with_overrides(
            "isp_plant",
            {
                "faults.command_link.enabled": True,
                "faults.command_link.delay_steps": delay_steps,
                "faults.command_link.jitter_steps": 0,
                "faults.command_link.loss_probability": 0.0,
            },
        )
    )
    return simulate(sc)


def test_lost_gimbal_latches_zero_torque() -> None:
    """6 periods of command delay: the loop saturates in a limit cycle; the supervisor
    notices (saturated share with a tracking error), latches FAULT and sends zero."""
    res = _delayed_case1(6)
    st = res.safety_state[0]
    faulted = np.flatnonzero(st == S.FAULT)
    assert faulted.size, "the lost gimbal was not noticed"
    k = int(faulted[0])
    assert np.all(st[k:] == S.FAULT)  # latched
    assert 0.1 < res.t_s[k] < 1.5
    sent = res.torque_sent_nm[0, k:]
    assert np.all(sent == 0.0)
    # the same run with the lost-gimbal check out of reach saturates to the end
    blind = _delayed_case1(6, saturation_share=1.0)
    assert not np.any(blind.safety_state[0] == S.FAULT)
    tail = np.abs(blind.torque_cmd_nm[0, -200:]) > res.torque_limit_nm
    assert np.mean(np.any(tail, axis=1)) > 0.5


def test_healthy_loop_never_trips_lost_gimbal() -> None:
    for kind in CONTROLLER_TYPES:
        res = _delayed_case1(0, kind)
        assert not np.any(res.safety_state[0] != S.NORMAL), kind


def test_weight_norm_beyond_bound_latches() -> None:
    flat = _flat()
    flat["type"] = "bsmc_nn"
    flat["bsmc_nn.robust"] = "none"  # no projection: the bound is only watched
    flat["bsmc_nn.saturation_freeze"] = False
    flat["bsmc_nn.max_weight_norm"] = 0.75  # W_hat(0) has 0.1 sqrt(50) = 0.707
    sup = SafetySupervisor.from_params(make_controller(flat, 1), flat)
    sup.reset(np.array([[0.1, 0.0]]), np.array([[0.1, 0.0]]))
    outs = _run(sup, 0, 100, gyro=_gyro(1, 0.5))
    assert sup.state == S.FAULT
    assert "NN weight norm" in sup.status.reason and "max_weight_norm" in sup.status.reason
    assert np.all(outs[-1].torque_sat_nm == 0.0)


def test_enabled_in_realtime() -> None:
    flat = _flat(enabled=False, enabled_in_realtime=True)
    assert not SafetySupervisor.enabled_in(flat)
    assert SafetySupervisor.enabled_in(flat, realtime=True)
    off = _flat(enabled=False, enabled_in_realtime=False)
    assert not SafetySupervisor.enabled_in(off, realtime=True)


@pytest.mark.parametrize("kind", CONTROLLER_TYPES)
def test_fifty_ms_gyro_dropout_degrades_gracefully(kind: str) -> None:
    """Case 1, every sample lost for 50 ms at 2 s: no fault, and the loop is as held as
    without the dropout half a second later."""
    base = (
        Scenario.load([SCEN / "case1.yaml"])
        .with_overrides("/**", {"scenario.duration_s": 3.0})
        .with_controller(kind)
        .with_overrides("isp_controller", {"safety.enabled": True})
    )
    drop = base.with_overrides(
        "isp_plant",
        {
            "faults.gyro_dropout.enabled": True,
            "faults.gyro_dropout.start_s": 2.0,
            "faults.gyro_dropout.duration_s": 0.05,
            "faults.gyro_dropout.probability": 1.0,
            "faults.gyro_dropout.mode": "nan",
        },
    )
    got, ref = simulate(drop), simulate(base)
    assert got.safety_state is not None and not np.any(got.safety_state == S.FAULT)
    assert np.any(got.safety_state == S.HOLDING)  # the dropout happened
    m, m0 = (r.metrics(axis=0, transient_s=1.9)[0] for r in (got, ref))
    assert m.tracking_error_peak_mrad < 2.0 * m0.tracking_error_peak_mrad + 0.5, kind
    late, late0 = (r.metrics(axis=0, transient_s=2.5)[0] for r in (got, ref))
    assert late.los_rate_rms_mrad_s < 1.1 * late0.los_rate_rms_mrad_s, kind


def test_saturated_recovery_is_not_lost_but_growth_is() -> None:
    """Sustained saturation alone is no lost gimbal while the error is being brought back."""
    from isp_core.controllers import SIGNAL_NAMES, ControlOutput

    def out(z1: float) -> ControlOutput:
        sig = {name: np.zeros((1, 2)) for name in SIGNAL_NAMES}
        sig["z1"] = np.array([[z1, 0.0]])
        return ControlOutput(np.array([[2.0, 0.0]]), np.array([[0.5, 0.0]]), sig)

    for z1s, lost in ((np.linspace(0.1, 0.02, 400), False), (np.linspace(0.02, 0.1, 400), True)):
        sup = _sup()
        for z1 in z1s:
            sup._check_lost(out(float(z1)), DT, np.ones(1, dtype=bool))
        assert bool(sup._fault[0]) is lost


def test_lag_fallback_holds_the_torque_with_damping_then_ramps_back() -> None:
    """set_lag: beyond lag_limit_s inside a backlog -> FALLBACK (the torque of the step
    before plus rate damping and the angle term on the controller's z1, tapered with the
    delay), named; a late sample that came spaced does not enter; back within half the
    limit -> RECOVERING, then NORMAL; counted apart from the encoder's fallbacks."""
    sup = _sup(fallback_angle_zero_rad_s=50.0, fallback_angle_delay_s=[0.006, 0.016])
    limit = sup.params.lag_limit_s
    assert limit == 0.004  # the tapers below: 8 ms -> 4/5 of w, 2.4 ms -> all of it
    _run(sup, 0, 40)
    sup.set_lag(2.0 * limit, backlog=False)  # the source paused: not a lag
    held = _run(sup, 40, 41)[0].torque_sat_nm.copy()
    assert sup.state == S.NORMAL
    g = np.array([[0.02, 0.01, -0.03]])
    kd = np.array(sup.params.fallback_damping_nm_s_rad)
    rates = los_axis_rates(g, np.array([0.1 + 1e-4 * 40]))
    sup.set_lag(2.0 * limit, backlog=True)
    out = sup.step(41 * DT, g, None, _ref())
    assert sup.state == S.FALLBACK
    assert sup.status.reason.startswith("behind the gyro: a sample processed")
    # the torque of the step before holds, with the damping and the angle term about it
    z1 = out.signals["z1"]
    assert np.all(np.abs(z1) > 1e-5)
    np.testing.assert_allclose(out.torque_sat_nm, held - kd * (rates + 40.0 * z1), rtol=1e-12)
    sup.set_lag(0.6 * limit, backlog=False)  # still behind: stays (hysteresis)
    out = sup.step(42 * DT, 2.0 * g, None, _ref())
    assert sup.state == S.FALLBACK
    z1 = out.signals["z1"]
    np.testing.assert_allclose(out.torque_sat_nm, held - kd * (2.0 * rates + 50.0 * z1), rtol=1e-12)
    sup.set_lag(0.02, backlog=True)  # beyond the taper: rate damping only
    out = sup.step(43 * DT, g, None, _ref())
    np.testing.assert_allclose(out.torque_sat_nm, held - kd * rates, rtol=1e-12)
    sup.set_lag(0.4 * limit, backlog=False)  # back within half the limit
    _run(sup, 44, 45)
    assert sup.state == S.RECOVERING
    sup.set_lag(0.0, backlog=False)
    _run(sup, 45, 120)
    assert sup.state == S.NORMAL
    assert sup.status.lag_fallbacks == 1 and sup.status.encoder_fallbacks == 0


def test_old_commands_at_the_drive_go_to_the_lag_fallback() -> None:
    """set_lag's command_age_s (the drive's echo): a command applied beyond lag_limit_s
    after its sample enters FALLBACK with the controller on time and no backlog, named
    for the drive; it leaves once the age is back within half the limit."""
    sup = _sup()
    limit = sup.params.lag_limit_s
    _run(sup, 0, 40)
    sup.set_lag(0.0, backlog=False, command_age_s=0.9 * limit)  # within the limit
    _run(sup, 40, 41)
    assert sup.state == S.NORMAL
    sup.set_lag(0.0, backlog=False, command_age_s=3.0 * limit)
    _run(sup, 41, 42)
    assert sup.state == S.FALLBACK
    assert sup.status.reason.startswith(
        f"commands applied {3.0 * limit * 1e3:.1f} ms after their sample by the drive"
    )
    sup.set_lag(0.0, backlog=False, command_age_s=0.6 * limit)  # hysteresis
    _run(sup, 42, 43)
    assert sup.state == S.FALLBACK
    sup.set_lag(0.0, backlog=False, command_age_s=0.4 * limit)
    _run(sup, 43, 44)
    assert sup.state == S.RECOVERING
    assert sup.status.lag_fallbacks == 1


@pytest.mark.parametrize("kind", CONTROLLER_TYPES)
def test_controller_behind_goes_to_the_lag_fallback_and_holds(kind: str) -> None:
    """Case 1, the controller 10 periods behind its samples for 0.35 s (a controller
    starved of CPU; faults.command_link.in_controller): told so, the supervisor's lag
    fallback keeps the gimbal within a few mrad and the drive unsaturated, where the
    same delay unnoticed makes every tuned law oscillate (docs/STATUS.md)."""
    over = {
        "scenario.duration_s": 3.5,
        "safety.enabled": True,
        "faults.command_link.enabled": True,
        "faults.command_link.delay_steps": 10,
        "faults.command_link.jitter_steps": 0,
        "faults.command_link.loss_probability": 0.0,
        "faults.command_link.start_s": 2.0,
        "faults.command_link.duration_s": 0.35,
    }
    base = Scenario.load([SCEN / "case1.yaml"]).with_controller(kind)
    runs = {
        told: simulate(
            base.with_overrides("/**", {**over, "faults.command_link.in_controller": told})
        )
        for told in (False, True)
    }

    def figures(r: Any) -> tuple[float, float]:
        w = r.t_s > 1.9
        err = np.abs(r.los_angle_rad - r.reference_rad)[0, w, 0] * 1e3
        sat = np.mean(np.abs(r.torque_sent_nm[0, w]) >= r.torque_limit_nm * (1 - 1e-6))
        return float(err.max()), float(sat)

    (err0, sat0), (err1, sat1) = figures(runs[False]), figures(runs[True])
    told = runs[True].safety_state
    assert told is not None and np.any(told == S.FALLBACK) and not np.any(told == S.FAULT)
    assert err1 < 8.0 and sat1 == 0.0, (kind, err1, sat1)
    assert sat0 > 0.001 and err0 > 2.0 * err1, (kind, err0, sat0)  # unnoticed: oscillates
    # and back to normal control after it
    assert np.all(told[0, runs[True].t_s > 2.6] == S.NORMAL)


@pytest.mark.parametrize("kind", ["bsmc_nn", "pid"])
def test_the_lag_fallback_pulls_back_the_angle_that_drifts(kind: str) -> None:
    """Case 1, the controller 7 periods behind for 0.17 s (soak 16's episode, STATUS.md),
    told, at 10 phases of the 0.5 s base cycle: the angle term of the lag fallback
    (``safety.fallback_angle_zero_rad_s``) cuts the 2 s window's RMS LOS rate on average
    and most at the worst phase, against rate damping alone (measured: BSMC-NN 0.58 and
    0.31 of it, PID 0.77 and 0.38)."""
    base = Scenario.load([SCEN / "case1.yaml"]).with_controller(kind)
    rms: dict[float, list[float]] = {60.0: [], 0.0: []}
    for start in np.arange(2.0, 2.5, 0.05):
        for zero in rms:
            over = {
                "scenario.duration_s": 3.5,
                "safety.enabled": True,
                "safety.fallback_angle_zero_rad_s": zero,
                "faults.command_link.enabled": True,
                "faults.command_link.delay_steps": 7,
                "faults.command_link.jitter_steps": 0,
                "faults.command_link.loss_probability": 0.0,
                "faults.command_link.start_s": float(start),
                "faults.command_link.duration_s": 0.17,
                "faults.command_link.in_controller": True,
            }
            r = simulate(base.with_overrides("/**", over))
            w = r.t_s > 1.5
            rms[zero].append(float(np.sqrt(np.mean(r.los_rate_rad_s[0, w, 0] ** 2))))
            assert r.safety_state is not None and not np.any(r.safety_state == S.FAULT)
    on, off = np.array(rms[60.0]), np.array(rms[0.0])
    assert on.mean() < 0.85 * off.mean(), (kind, on, off)
    assert on.max() < 0.5 * off.max(), (kind, on, off)


@pytest.mark.parametrize("kind", ["bsmc_nn", "pid"])
def test_the_law_learns_nothing_from_the_fallback_torque(kind: str) -> None:
    """Case 1, the controller 15 periods behind for 0.11 s (as in soak 11, STATUS.md),
    told: through the lag fallback BSMC-NN's network and the PID's integrators hold
    (``ControllerBase.note_applied``), so the law comes back where it left and the LOS
    rate stays near the undisturbed run's. A network that learnt on through the
    fallback came back with a disturbance estimate five times too large and a burst."""
    over = {
        "scenario.duration_s": 3.5,
        "safety.enabled": True,
        "faults.command_link.delay_steps": 15,
        "faults.command_link.jitter_steps": 0,
        "faults.command_link.loss_probability": 0.0,
        "faults.command_link.start_s": 2.0,
        "faults.command_link.duration_s": 0.11,
        "faults.command_link.in_controller": True,
    }
    base = Scenario.load([SCEN / "case1.yaml"]).with_controller(kind)
    runs = {
        on: simulate(base.with_overrides("/**", {**over, "faults.command_link.enabled": on}))
        for on in (False, True)
    }
    lag = runs[True]
    states = lag.safety_state
    assert states is not None
    fallback = np.flatnonzero(states[0] == S.FALLBACK)
    assert fallback.size > 100
    est = lag.signals["eps_hat" if kind == "bsmc_nn" else "disturbance_est"][0, :, 0]
    # held from the step after the fallback's first to the first after its last
    k0, k1 = fallback[0] + 1, fallback[-1] + 1
    assert np.all(est[k0 : k1 + 1] == est[k0]), (est[k0], est[k1])
    w = (lag.t_s > 1.9) & (lag.t_s < 3.5)
    rate = {on: np.abs(r.los_rate_rad_s[0, w, 0]) * 1e3 for on, r in runs.items()}
    rms = {on: float(np.sqrt(np.mean(v**2))) for on, v in rate.items()}
    # (before: BSMC-NN 119 against 25 mrad/s peak, 3.2x the RMS; PID 49 and 1.3x)
    assert rate[True].max() < 1.2 * rate[False].max(), (rate[True].max(), rate[False].max())
    assert rms[True] < 1.15 * rms[False], rms
