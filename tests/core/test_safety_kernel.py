"""The compiled supervisor against its numpy oracle, step by step on random fault sequences.

Every branch of the supervisor is driven: missing and non-finite gyro rows, out-of-range
gyro and encoder, frozen and missing encoders, time jumps both ways, a non-finite time,
a raising controller, saturation with a growing error, an NN weight norm beyond its
bound, ``clear_fault`` and ``takeover`` at random steps, and episodes of a controller
behind its samples (``set_lag``). States, reasons, counters and
torques must agree at every step (``tests/core/safety_oracle.py`` is the numpy
implementation the kernels replaced).
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np
import pytest
from isp_core.controllers import SIGNAL_NAMES, ControlOutput
from isp_core.safety import SafetyParams, SafetySupervisor
from isp_core.trajectory import ReferenceSample
from safety_oracle import OracleSupervisor

from isp_core.config import load_node_params

LIMIT_NM = 0.5


class StubController:
    """A deterministic controller whose output depends on its inputs (so any difference
    in what the supervisor passes on shows), saturating and growing on some members."""

    def __init__(self, n: int, seed: int) -> None:
        self.n_batch = n
        self.rng = np.random.default_rng(seed)
        self.calls: list[tuple[Any, ...]] = []

    def set_gains(self, flat: Any) -> None:
        pass

    def note_applied(self, torque: np.ndarray, overridden: np.ndarray) -> None:
        self.calls.append(("note", torque.copy(), overridden.copy()))

    def reset(self, los: np.ndarray, q: np.ndarray) -> None:
        self.calls.append(("reset", los.copy(), q.copy()))
        self.z = np.zeros(self.n_batch)

    def step(self, t: float, gyro: np.ndarray, enc: Any, ref: Any) -> ControlOutput:
        n = self.n_batch
        self.calls.append(("step", t, gyro.copy(), None if enc is None else enc.copy()))
        draw = self.rng.random(4)
        if draw[0] < 0.01:
            raise ValueError("stub: bad state")
        # members 0 and 2 drift into a growing, saturated error, member 3 into a slowly
        # growing one within the limit; the others stay small
        grow = np.array([0.0015 if i in (0, 2) else 4e-4 if i == 3 else -0.001 for i in range(n)])
        self.z = np.maximum(self.z + grow, 0.0)
        hard = np.isin(np.arange(n), (0, 2)) & (self.z > 0.01)
        t_c = 0.3 * gyro[:, :2] + np.where(hard, 2.0, 0.1)[:, None] * [[1.0, -0.5]]
        sig = {name: np.zeros((n, 2)) for name in SIGNAL_NAMES}
        sig["z1"] = np.stack([self.z, 0.1 * self.z], axis=1)
        wn = np.full((n, 2), 1.0)
        if draw[1] < 0.005:
            wn[n - 1, 0] = 1e9  # beyond any bound
        sig["nn_weight_norm"] = wn
        sig["los_est_rad"] = np.tile([0.1, 0.0], (n, 1)) + 1e-3 * gyro[:, :2]
        return ControlOutput(t_c, np.clip(t_c, -LIMIT_NM, LIMIT_NM), sig)


def _flat() -> dict[str, Any]:
    flat = load_node_params("isp_controller")
    flat.update(
        {
            "safety.gyro_timeout_s": 0.004,
            "safety.gyro_lost_latch_s": 0.03,
            "safety.encoder_timeout_s": 0.03,
            "safety.encoder_stale_s": 0.02,
            "safety.encoder_stale_motion_rad": 0.004,
            "safety.saturation_window_s": 0.05,
            "safety.saturation_share": 0.3,
            "safety.saturation_error_rad": 0.02,
            "safety.takeover_ramp_s": 0.01,
            "safety.tracking_error_max_rad": 0.03,
            "safety.tracking_error_time_s": 0.02,
            "safety.tracking_error_break_s": 0.005,
        }
    )
    return flat


def _inputs(rng: np.random.Generator, n: int, k: int, t: float) -> tuple[Any, ...]:
    """Time, gyro, encoder and an action for step ``k`` (random faults)."""
    r = rng.random(8)
    if r[0] < 0.01:
        t = t - 0.005  # back
    elif r[0] < 0.02:
        t = t + 0.5  # forward
    elif r[0] < 0.022:
        t = float("nan")
    gyro: Any = 0.05 * rng.normal(size=(n, 3))
    if r[1] < 0.05:
        gyro = None
    elif r[1] < 0.15:
        gyro[rng.integers(n)] = np.nan
    elif r[1] < 0.16:
        gyro[rng.integers(n), 1] = 1e3  # out of range
    # a gyro silent for a while on member 1 (loss, then back)
    if gyro is not None and 200 <= k % 400 < 240 and n > 1:
        gyro[1] = np.nan
    enc: Any = None
    if k % 8 == 0 and r[2] > 0.1:
        enc = 0.1 + 1e-3 * rng.normal(size=(n, 2))
        if r[3] < 0.1:
            enc[rng.integers(n)] = np.nan
        elif r[3] < 0.12:
            enc[rng.integers(n), 0] = 50.0  # out of range
        if 500 <= k % 700 < 600:
            enc[:] = 0.1  # frozen while the gyro moves
    action = "clear" if r[4] < 0.01 else "takeover" if r[4] < 0.015 else ""
    # behind its samples now and then: late in a backlog, late but spaced, on time again
    lag = (0.0, False, 0.0)
    if 1000 <= k % 1200 < 1100:
        if k % 50 < 25:
            lag = (0.02 * r[5], r[6] < 0.7, 0.0)  # across the angle term's taper
        else:  # the drive applying old commands (its echo), the controller on time
            lag = (0.0, False, 0.02 * r[5])
            if k % 50 == 25:
                action = "clear"  # out of a latched fault, else nothing shows
    return t, gyro, enc, action, lag


@pytest.mark.parametrize(("n", "seed"), [(1, 0), (1, 1), (4, 2)])
def test_kernel_matches_the_oracle(n: int, seed: int) -> None:
    flat = _flat()
    params = SafetyParams.from_params(flat)
    stubs = [StubController(n, seed), StubController(n, seed)]
    sups = [
        cls(stub, params, LIMIT_NM, 100.0)
        for cls, stub in zip((SafetySupervisor, OracleSupervisor), stubs, strict=True)
    ]
    q0 = np.tile([0.1, 0.0], (n, 1))
    for s in sups:
        s.reset(q0.copy(), q0.copy())
    rng = np.random.default_rng(100 + seed)
    ref = ReferenceSample(np.tile([0.1, 0.0], (n, 1)), np.zeros((n, 2)), np.zeros((n, 2)))
    seen: set[int] = set()
    causes: set[str] = set()
    lag_reasons = 0
    age_reasons = 0
    for k in range(2500):
        t, gyro, enc, action, lag = _inputs(rng, n, k, k * 1e-3)
        outs = []
        for s in sups:
            s.set_lag(*lag)
            if action == "clear":
                s.clear_fault()
            elif action == "takeover":
                s.takeover()
            g = None if gyro is None else gyro.copy()
            e = None if enc is None else enc.copy()
            outs.append(s.step(t, g, e, ref))
        got, want = outs
        where = f"step {k}"
        np.testing.assert_allclose(got.torque_cmd_nm, want.torque_cmd_nm, rtol=1e-12, err_msg=where)
        np.testing.assert_allclose(got.torque_sat_nm, want.torque_sat_nm, rtol=1e-12, err_msg=where)
        assert np.all(np.abs(got.torque_sat_nm) <= LIMIT_NM), where
        np.testing.assert_array_equal(got.signals["z1"], want.signals["z1"], err_msg=where)
        a, b = sups[0].status, sups[1].status
        assert a == b, where
        seen.update(int(m) for m in sups[0].member_states)
        causes.update(r for r in sups[0]._fault_reason if r)
        lag_reasons += any(r.startswith("behind the gyro") for r in sups[0]._reasons)
        age_reasons += any(r.startswith("commands applied") for r in sups[0]._reasons)
    # the controllers saw the same calls (inputs passed on, re-initialisations)
    c0, c1 = (stub.calls for stub in stubs)
    assert len(c0) == len(c1)
    for x, y in zip(c0, c1, strict=True):
        assert x[0] == y[0]
        if x[0] == "note":  # the torque sent, as the outputs above; the members exactly
            np.testing.assert_allclose(x[1], y[1], rtol=1e-12)
            np.testing.assert_array_equal(x[2], y[2])
            continue
        for u, v in zip(x[1:], y[1:], strict=True):
            np.testing.assert_array_equal(u, v)
    # the law was told of every step whose torque was not its own
    assert sum(x[0] == "note" for x in c0) > 100
    assert seen == {0, 1, 2, 3, 4}  # every state was visited
    assert sups[0].faults_latched > 5 and sups[0].time_jumps > 5
    # (the lag fallback of a member in a latched fault does not count)
    assert sups[0].lag_fallbacks >= 1 and sups[0].encoder_fallbacks >= 1
    # both causes of the lag fallback were named on some steps
    assert lag_reasons >= 2 and age_reasons >= 2, (lag_reasons, age_reasons)
    if n > 3:  # both lost-gimbal rules fired (members 0 and 2, member 3)
        for cause in ("gimbal lost: drive saturated", "gimbal lost: tracking error"):
            assert any(r.startswith(cause) for r in causes), causes


class FixedErrorController(StubController):
    """A controller whose tracking error follows ``errors`` (one per step), torque small."""

    def __init__(self, errors: list[float]) -> None:
        super().__init__(1, 0)
        self.errors = list(errors)

    def step(self, t: float, gyro: np.ndarray, enc: Any, ref: Any) -> ControlOutput:
        sig = {name: np.zeros((1, 2)) for name in SIGNAL_NAMES}
        sig["z1"] = np.array([[0.0, self.errors.pop(0)]])
        t_c = np.full((1, 2), 0.05)
        return ControlOutput(t_c, t_c.copy(), sig)


@pytest.mark.parametrize("cls", [SafetySupervisor, OracleSupervisor])
def test_tracking_error_held_beyond_its_bound_latches(cls: Any) -> None:
    """|z1| above safety.tracking_error_max_rad for tracking_error_time_s without a break
    latches, unsaturated; a shorter excursion, or one with a break of
    tracking_error_break_s, does not; a shorter break (an oscillation's zero crossing)
    is no break."""
    flat = load_node_params("isp_controller")
    params = SafetyParams.from_params(flat)
    bound, dwell = params.tracking_error_max_rad, params.tracking_error_time_s
    steps = round(dwell / 1e-3)
    pause = round(params.tracking_error_break_s / 1e-3)
    assert pause >= 10
    big = 2.0 * bound
    # through a short dip (no break) the dwell goes on and latches
    errors = [big] * (steps // 2) + [0.0] * (pause - 5) + [big] * steps
    sup = cls(FixedErrorController(errors), params, LIMIT_NM)
    sup.reset(np.zeros((1, 2)), np.zeros((1, 2)))
    ref = ReferenceSample(np.zeros((1, 2)), np.zeros((1, 2)), np.zeros((1, 2)))
    for k in range(len(errors)):
        sup.step(k * 1e-3, np.zeros((1, 3)), np.zeros((1, 2)) if k % 8 == 0 else None, ref)
        if int(sup.member_states[0]) == 4:
            break
    assert abs(k - steps) <= 2, (k, steps)
    # beyond for dwell - 1 ms, a break, beyond again for the whole dwell
    errors = [big] * steps + [0.0] * (pause + 1) + [big] * (steps + 2)
    sup = cls(FixedErrorController(errors), params, LIMIT_NM)
    sup.reset(np.zeros((1, 2)), np.zeros((1, 2)))
    ref = ReferenceSample(np.zeros((1, 2)), np.zeros((1, 2)), np.zeros((1, 2)))
    states = []
    for k in range(len(errors)):
        out = sup.step(k * 1e-3, np.zeros((1, 3)), np.zeros((1, 2)) if k % 8 == 0 else None, ref)
        states.append(int(sup.member_states[0]))
    first = states.index(4)  # FAULT
    # the dwell counts from the break, not before it (one step of float rounding at the end)
    assert first in (2 * steps + pause + 1, 2 * steps + pause + 2), (first, steps)
    np.testing.assert_array_equal(out.torque_sat_nm, 0.0)
    reason = sup.status.reason
    m = re.fullmatch(
        r"gimbal lost: tracking error 100 mrad beyond safety.tracking_error_max_rad = "
        r"\S+ rad for (\S+) s",
        reason,
    )
    assert m is not None, reason
    assert dwell <= float(m[1]) <= dwell + 2e-3, reason


@pytest.mark.parametrize("cls", [SafetySupervisor, OracleSupervisor])
def test_a_loop_thrashing_through_lag_fallbacks_far_off_is_lost(cls: Any) -> None:
    """A controller that cannot keep up with its samples goes in and out of the lag
    fallback (each one ends in a ramp back): with the tracking error beyond its bound
    all along, the tracking-error rule counts through the fallbacks and latches, naming
    them; the same error for as long in the gyro-dropout hold does not latch."""
    flat = load_node_params("isp_controller")
    params = SafetyParams.from_params(flat)
    bound, dwell = params.tracking_error_max_rad, params.tracking_error_time_s
    steps = round(2 * dwell / 1e-3)
    sup = cls(FixedErrorController([2.0 * bound] * steps), params, LIMIT_NM)
    sup.reset(np.zeros((1, 2)), np.zeros((1, 2)))
    ref = ReferenceSample(np.zeros((1, 2)), np.zeros((1, 2)), np.zeros((1, 2)))
    behind = 2.0 * params.lag_limit_s
    states = []
    for k in range(steps):
        # 40 ms behind inside a backlog, then 20 ms on time (the ramp back), and again
        lag = behind if k % 60 < 40 else 0.0
        sup.set_lag(lag, backlog=lag > 0.0)
        sup.step(k * 1e-3, np.zeros((1, 3)), np.zeros((1, 2)) if k % 8 == 0 else None, ref)
        states.append(int(sup.member_states[0]))
    assert 2 in states and 1 in states  # FALLBACK and RECOVERING both happened
    first = states.index(4)  # FAULT
    assert abs(first - round(dwell / 1e-3)) <= 2, first
    m = re.fullmatch(
        r"gimbal lost: tracking error 100 mrad beyond safety.tracking_error_max_rad = "
        r"\S+ rad for \S+ s, through (\d+) lag fallbacks \(the controller behind its samples\)",
        sup.status.reason,
    )
    assert m is not None, sup.status.reason
    assert int(m[1]) == 9, sup.status.reason  # k = 0, 60, ..., 480 within the 0.5 s dwell
    # the gyro-dropout hold is not the loop's own error: it starts the dwell anew
    sup = cls(FixedErrorController([2.0 * bound] * steps), params, LIMIT_NM)
    sup.reset(np.zeros((1, 2)), np.zeros((1, 2)))
    for k in range(steps):
        gyro = None if k % 60 < 40 else np.zeros((1, 3))
        sup.step(k * 1e-3, gyro, np.zeros((1, 2)) if k % 8 == 0 else None, ref)
        assert int(sup.member_states[0]) != 4, (k, sup.status.reason)
