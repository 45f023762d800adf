"""Compiled plant step (``_plant_kernel``) == numpy reference (``backend="numpy"``).

Every scenario runs both backends side by side for a few hundred control periods
and compares every truth field at every step (floats to 1e-12, flags exactly).
Each scenario also asserts that it really exercises what it is named after
(sticking, breakaway, saturation, ...), so a comparison cannot pass vacuously.

The compiled closed loop of ``simulate`` (``_loop_kernel``, which calls the same
per-member plant and controller functions) equals the step-by-step loop exactly, on
several threads and with noise chunk boundaries that fall anywhere.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from isp_core.montecarlo import MonteCarloParams, draw_perturbation
from isp_core.plant import GimbalPlant, Perturbation, PlantParams, PlantTruth, level_base
from isp_core.simulation import Scenario, SimResult

from isp_core import _loop_kernel, simulation
from isp_core.config import load_node_params

CONFIG = Path(__file__).resolve().parents[2] / "config"
FILES = [CONFIG / "gimbal.yaml", CONFIG / "scenario.yaml", CONFIG / "plant.yaml"]
FIELDS = [f.name for f in dataclasses.fields(PlantTruth)]
FLAGS = ("saturated", "voltage_limited", "stuck")
G = 9.80665


@dataclass(frozen=True)
class Sample:
    t_s: float
    quat_gb_xyzw: np.ndarray
    omega_b_rad_s: np.ndarray
    specific_force_b_m_s2: np.ndarray


def _params(**over: object) -> PlantParams:
    flat = load_node_params("isp_plant", files=FILES)
    flat.update(over)
    return PlantParams.from_params(flat)


def _level(n: int) -> Callable[[int], Sample]:
    base = level_base(n)

    def fn(k: int) -> Sample:
        return Sample(1e-3 * k, base.quat_gb_xyzw, base.omega_b_rad_s, base.specific_force_b_m_s2)

    return fn


def _moving(n: int) -> Callable[[int], Sample]:
    """Rotation about a fixed tilted axis (rate consistent with attitude) plus vibration."""
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    phase = np.linspace(0.0, 1.0, n)[:, None]

    def fn(k: int) -> Sample:
        t = 1e-3 * k
        ang = 0.2 * np.sin(2 * np.pi * 1.5 * t + phase)
        rate = 0.2 * 2 * np.pi * 1.5 * np.cos(2 * np.pi * 1.5 * t + phase)
        quat = np.concatenate([np.sin(ang / 2) * axis, np.cos(ang / 2)], axis=1)
        # gravity in B: R_G^B [0, 0, g] (Rodrigues with -ang), plus a 7 Hz vibration
        c, s = np.cos(ang), np.sin(ang)
        gz = np.array([0.0, 0.0, G])
        g_b = gz * c - np.cross(axis, gz) * s + axis * (axis @ gz) * (1 - c)
        vib = np.array([0.4, -0.2, 1.1]) * np.sin(2 * np.pi * 7 * t)
        return Sample(t, quat, rate * axis, g_b + vib)

    return fn


def _compare(
    params: PlantParams,
    n: int,
    q0: np.ndarray,
    qd0: np.ndarray,
    cmd: Callable[[int], np.ndarray],
    base: Callable[[int], Sample],
    steps: int = 300,
    pert: Perturbation | None = None,
) -> list[PlantTruth]:
    """Run both backends side by side; assert equal truth; return the kernel's truths."""
    fast = GimbalPlant(params, n, pert)
    ref = GimbalPlant(params, n, pert, backend="numpy")
    assert fast.backend == "kernel"
    truths = []
    for pl in (fast, ref):
        pl.reset(q0, qd0, base(0))
    pairs = [(fast.truth, ref.truth)]
    for k in range(steps):
        c = cmd(k)
        b0, b1 = base(k), base(k + 1)
        pairs.append((fast.step(c, b0, b1), ref.step(c, b0, b1)))
    for k, (a, b) in enumerate(pairs):
        assert a.t_s == b.t_s
        for name in FIELDS[1:]:
            x, y = getattr(a, name), getattr(b, name)
            assert x.shape == y.shape and x.dtype == y.dtype, name
            if name in FLAGS:
                np.testing.assert_array_equal(x, y, err_msg=f"{name} at step {k}")
            else:
                np.testing.assert_allclose(
                    x, y, rtol=1e-12, atol=1e-12, err_msg=f"{name} at step {k}"
                )
        truths.append(a)
    return truths


def _stack(truths: list[PlantTruth], name: str) -> np.ndarray:
    return np.array([getattr(t, name) for t in truths])


def test_moving_with_imbalance_and_base_motion() -> None:
    n = 1
    tr = _compare(
        _params(),
        n,
        np.array([[0.3, -0.2]]),
        np.array([[0.5, -1.0]]),
        lambda k: np.array([[0.15 * np.sin(0.02 * k), 0.1 * np.cos(0.015 * k)]]),
        _moving(n),
    )
    assert np.abs(_stack(tr[1:], "imbalance_torque_nm")).min() > 1e-3  # imbalance really acts
    assert np.ptp(_stack(tr, "joint_angles_rad")[:, 0, 1]) > 0.05  # it really moves


@pytest.mark.parametrize("imbalance", [False, True])
def test_stick_and_breakaway(imbalance: bool) -> None:
    """Ramps through M_s = 0.06, stops, reversals: sticking, breakaway, re-check of the other."""
    n = 3
    p = _params(**{"plant.imbalance.enabled": imbalance})

    def cmd(k: int) -> np.ndarray:
        ramp = 0.1 * k / 400.0  # crosses M_s at k = 240
        square = np.sign(np.sin(2 * np.pi * k / 120.0) + 0.3)
        return np.array(
            [
                [ramp, 0.3 if k < 30 else 0.0],  # stuck -> breaks away; moving -> stops, sticks
                [ramp, -1.1 * ramp],  # both candidates together, one breaks first
                [0.05 * square, 0.07 * square],  # reversals below and above M_s
            ]
        )

    tr = _compare(p, n, np.zeros((n, 2)), np.array([[0.0, 0.0], [4e-4, 0.0], [0.3, -0.2]]), cmd,
                  _level(n), steps=400)  # fmt: skip
    s = _stack(tr[1:], "stuck").reshape(len(tr) - 1, -1)
    assert (s[:-1] & ~s[1:]).any()  # a stuck joint breaks away
    assert (~s[:-1] & s[1:]).any()  # a moving joint comes to rest
    if not imbalance:
        assert s[200, 0] and not s[-1, 0] and s[-1, 1]  # member 0: ramp breaks away; az rests
        np.testing.assert_array_equal(_stack(tr, "imbalance_torque_nm"), 0.0)


def test_breakaway_second_round() -> None:
    """Elevation reversing at full torque while azimuth holds just below M_s.

    At each elevation reversal both joints are candidates; elevation breaks away in
    round 1, and its acceleration (through ``M01``) pushes some members' azimuth
    holding torque over ``M_s`` in round 2 (``|M01/M00| * 0.56 N m ~ 2 mN m``).
    """
    n = 6
    az = np.linspace(0.0570, 0.0599, n)

    def cmd(k: int) -> np.ndarray:
        el = 0.5 * np.sign(np.sin(2 * np.pi * (k + 0.5) / 10.0))
        return np.stack([np.full(n, el), az * np.sign(np.sin(2 * np.pi * k / 200.0) + 0.1)], 1)

    p = _params(**{"plant.imbalance.enabled": False})
    tr = _compare(p, n, np.zeros((n, 2)), np.zeros((n, 2)), cmd, _level(n), steps=300)
    s = _stack(tr[1:], "stuck")
    assert s[:, :, 1].any() and (~s[:, :, 1]).any()


def test_base_motion_stiction_on_moving_base() -> None:
    """Zero command on a moving base: the base drags stuck joints (holding torque varies)."""
    n = 2
    tr = _compare(_params(), n, np.array([[0.0, 0.0], [0.4, 1.0]]), np.zeros((n, 2)),
                  lambda k: np.zeros((n, 2)), _moving(n), steps=300)  # fmt: skip
    assert _stack(tr, "stuck").any() and (~_stack(tr, "stuck")).any()


@pytest.mark.parametrize("per_stage", [True, False])
def test_saturated_torque_and_voltage(per_stage: bool) -> None:
    n = 2
    p = _params(**{"plant.integration.drive_limit_per_stage": per_stage})
    tr = _compare(
        p,
        n,
        np.array([[0.1, 0.0], [-0.2, 0.5]]),
        np.array([[5.0, 60.0], [-40.0, 0.0]]),
        lambda k: np.array([[0.9, 0.6], [-0.7, -2.0]]) * np.cos(0.01 * k),
        _moving(n),
        steps=250,
    )
    sat, vl = _stack(tr, "saturated"), _stack(tr, "voltage_limited")
    assert vl.any() and (sat & ~vl).any() and (~sat).any()


def test_per_member_perturbation_factors() -> None:
    n = 4
    pert = Perturbation(
        np.array([1.0, 1.2, 0.8, 0.5]),
        np.array([1.0, 0.5, 2.0, 0.0]),
        np.array([1.0, 0.0, 1.5, 2.0]),
    )
    q0 = np.array([[0.1, 0.0], [0.0, 0.2], [-0.2, 0.1], [0.4, -0.3]])
    cmds = np.array([[0.04, -0.1], [0.2, 0.05], [-0.3, 0.0], [0.07, 0.07]])
    tr = _compare(_params(), n, q0, np.zeros((n, 2)), lambda k: cmds * np.cos(0.01 * k),
                  _moving(n), pert=pert)  # fmt: skip
    ti = _stack(tr, "imbalance_torque_nm")
    np.testing.assert_array_equal(ti[:, 1], 0.0)  # imbalance factor 0
    tf = _stack(tr, "friction_torque_nm")
    np.testing.assert_array_equal(tf[:, 3], 0.0)  # friction factor 0


def test_inductance_current_state() -> None:
    n = 2
    p = _params(**{"motor.inductance_h": 2e-3})
    tr = _compare(p, n, np.zeros((n, 2)), np.array([[0.0, 45.0], [1.0, 0.0]]),
                  lambda k: np.array([[0.3, 0.8], [-0.1 * (k % 50 < 25), 0.2]]), _moving(n),
                  steps=200)  # fmt: skip
    tm = _stack(tr, "applied_torque_nm")
    # the current lags the command (not the algebraic value) and the voltage limit is hit
    assert abs(tm[1, 1, 1] - 0.2) > 1e-3
    assert _stack(tr, "voltage_limited").any()


def test_frictionless_and_substeps() -> None:
    n = 2
    p = _params(**{"plant.friction.enabled": False, "timing.substeps": 3})
    tr = _compare(p, n, np.array([[0.2, 0.1], [0.0, -1.0]]), np.array([[0.5, -1.0], [0.0, 2.0]]),
                  lambda k: np.array([[0.1 * np.sin(0.01 * k), 0.05], [0.0, -0.1]]), _moving(n),
                  steps=200)  # fmt: skip
    np.testing.assert_array_equal(_stack(tr, "friction_torque_nm"), 0.0)
    assert not _stack(tr, "stuck").any()


def test_kernel_batch_equals_single_runs_bitwise() -> None:
    p = _params()
    n = 3
    pert = Perturbation(
        np.array([1.0, 1.2, 0.8]), np.array([1.0, 0.5, 2.0]), np.array([1.0, 0.0, 1.5])
    )
    q0 = np.array([[0.1, 0.0], [0.0, 0.2], [-0.2, 0.1]])
    cmds = np.array([[0.04, -0.1], [0.2, 0.05], [-0.3, 0.0]])
    base_n, base_1 = _moving(n), _moving(1)
    batch = GimbalPlant(p, n, pert)
    batch.reset(q0, base=base_n(0))
    singles = []
    for i in range(n):
        s = GimbalPlant(p, 1, Perturbation(*(np.array([f[i]]) for f in pert)))
        s.reset(q0[i : i + 1], base=_member(base_n(0), i))
        singles.append(s)
    assert base_1(0).quat_gb_xyzw.shape == (1, 4)
    for k in range(300):
        c = cmds * np.cos(0.01 * k)
        tb = batch.step(c, base_n(k), base_n(k + 1))
        for i, s in enumerate(singles):
            ts = s.step(c[i : i + 1], _member(base_n(k), i), _member(base_n(k + 1), i))
            for name in FIELDS[1:]:
                np.testing.assert_array_equal(getattr(ts, name)[0], getattr(tb, name)[i])


def _member(b: Sample, i: int) -> Sample:
    return Sample(
        b.t_s,
        b.quat_gb_xyzw[i : i + 1],
        b.omega_b_rad_s[i : i + 1],
        b.specific_force_b_m_s2[i : i + 1],
    )


def test_truth_object_complete_and_read_only() -> None:
    pl = GimbalPlant(_params(), 2)
    pl.reset(np.zeros((2, 2)))
    b = level_base(2)
    tr = pl.step(np.full((2, 2), 0.1), b, b)
    assert set(vars(tr)) == set(FIELDS)  # every dataclass field is set
    assert dataclasses.replace(tr, t_s=5.0).joint_angles_rad is tr.joint_angles_rad
    for name in FIELDS[1:]:
        with pytest.raises(ValueError):
            getattr(tr, name)[0, 0] = 0
    with pytest.raises(dataclasses.FrozenInstanceError):
        tr.t_s = 1.0  # type: ignore[misc]


def test_errors_leave_state_unchanged() -> None:
    pl = GimbalPlant(_params(), 1)
    pl.reset(np.array([[0.1, 0.2]]), np.array([[0.3, 0.4]]))
    b = level_base(1)
    before = pl.step(np.array([[0.1, 0.0]]), b, b)
    nan_w = Sample(0.0, b.quat_gb_xyzw, np.array([[0.0, np.nan, 0.0]]), b.specific_force_b_m_s2)
    zero_q = Sample(0.0, np.zeros((1, 4)), b.omega_b_rad_s, b.specific_force_b_m_s2)
    with pytest.raises(ValueError, match="NaN"):
        pl.step(np.array([[np.inf, 0.0]]), b, b)
    with pytest.raises(ValueError, match=r"base_k1\.omega_b_rad_s: must be finite"):
        pl.step(np.zeros((1, 2)), b, nan_w)
    with pytest.raises(ValueError, match=r"base_k\.quat_gb_xyzw: quaternion norm is zero"):
        pl.step(np.zeros((1, 2)), zero_q, b)
    with pytest.raises(ValueError, match=r"base_k\.omega_b_rad_s: expected shape"):
        pl.step(np.zeros((1, 2)), Sample(0.0, b.quat_gb_xyzw, np.zeros((1, 2)), b.omega_b_rad_s), b)
    with pytest.raises(ValueError, match="torque_cmd_nm: expected shape"):
        pl.step(np.zeros((2, 2)), b, b)
    assert pl.truth is before
    ref = GimbalPlant(_params(), 1, backend="numpy")
    ref.reset(np.array([[0.1, 0.2]]), np.array([[0.3, 0.4]]))
    ref.step(np.array([[0.1, 0.0]]), b, b)
    a, r = pl.step(np.array([[0.1, 0.0]]), b, b), ref.step(np.array([[0.1, 0.0]]), b, b)
    np.testing.assert_allclose(a.joint_angles_rad, r.joint_angles_rad, rtol=1e-12, atol=1e-15)
    with pytest.raises(ValueError, match="backend"):
        GimbalPlant(_params(), 1, backend="fortran")  # type: ignore[arg-type]


def test_non_contiguous_and_integer_inputs_accepted() -> None:
    """Views and non-float inputs are converted (one compiled signature, same result)."""
    p = _params()
    a, b = GimbalPlant(p, 2), GimbalPlant(p, 2)
    for pl in (a, b):
        pl.reset(np.zeros((2, 2)))
    lv = level_base(2)
    big = np.zeros((2, 6))
    big[:, 0] = [1.0, -1.0]
    view = Sample(0.0, lv.quat_gb_xyzw, big[:, ::2], lv.specific_force_b_m_s2)
    cmd_int = np.array([[0, 1], [1, 0]])
    ta = a.step(cmd_int, view, view)
    tb = b.step(cmd_int.astype(float), *(2 * [Sample(0.0, lv.quat_gb_xyzw, big[:, ::2].copy(),
                                                        lv.specific_force_b_m_s2)]))  # fmt: skip
    np.testing.assert_array_equal(ta.joint_angles_rad, tb.joint_angles_rad)


# ---- the compiled closed loop of simulate() == its step-by-step loop, bit for bit

SCENARIOS = CONFIG / "scenarios"
RESULT_ARRAYS = [
    f.name
    for f in dataclasses.fields(SimResult)
    if f.name not in ("controller", "scenario", "torque_limit_nm", "signals", "safety_state")
]


def _scenario(name: str, duration_s: float, controller: str, **over: object) -> Scenario:
    sc = Scenario.load([SCENARIOS / name]).with_controller(controller)
    return sc.with_overrides("/**", {"scenario.duration_s": duration_s, **over})


def _assert_same_run(a: SimResult, b: SimResult) -> None:
    for name in RESULT_ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape and x.dtype == y.dtype, name
        np.testing.assert_array_equal(x, y, err_msg=name)
    assert a.signals.keys() == b.signals.keys()
    for name in a.signals:
        np.testing.assert_array_equal(a.signals[name], b.signals[name], err_msg=name)
    assert (a.controller, a.scenario, a.torque_limit_nm) == (b.controller, b.scenario,
                                                             b.torque_limit_nm)  # fmt: skip
    assert a.safety_state is None and b.safety_state is None


def _both_loops(
    sc: Scenario, n: int, monkeypatch: pytest.MonkeyPatch, threads: int = 3, chunk: int = 37
) -> tuple[SimResult, SimResult]:
    """(compiled, step-by-step) runs of ``n`` members; the compiled one on ``threads``
    member ranges and noise chunks of ``chunk`` steps (boundaries off the encoder grid)."""
    pert = draw_perturbation(MonteCarloParams.from_params(sc.plant), sc.seed, range(n))
    with monkeypatch.context() as m:
        m.setattr(simulation, "compiled_loop_threads", lambda n_batch: min(threads, n_batch))
        m.setattr(simulation, "CHUNK_STEPS", chunk)
        fast = simulation.simulate(sc, n, pert)
    ref = simulation._simulate(sc, n, pert, None, compiled=False)
    _assert_same_run(fast, ref)
    return fast, ref


@pytest.mark.parametrize("controller", ["bsmc_nn", "bsmc", "smc", "pid", "adrc"])
def test_compiled_loop_equals_step_loop(controller: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Swing table, friction, imbalance, sensor noise: every recorded array identical."""
    sc = _scenario("swing_table.yaml", 0.25, controller)
    fast, _ = _both_loops(sc, 5, monkeypatch)
    assert np.any(fast.friction_torque_nm != 0.0) and np.any(fast.imbalance_torque_nm != 0.0)
    assert np.all(np.diff(fast.gyro_rad_s, axis=1) != 0.0, axis=(1, 2)).all()  # noisy gyro
    _both_loops(sc, 1, monkeypatch)


@pytest.mark.parametrize(
    ("case", "over"),
    [
        # encoder noise and a run longer than the encoder's noise block (128 samples)
        ("encoder_noise", {"sensors.encoder.noise_sigma_rad": 2e-5}),
        ("ideal_gyro", {"sensors.gyro.ideal": True, "sensors.encoder.noise_sigma_rad": 2e-5}),
        ("ideal_encoder", {"sensors.encoder.ideal": True}),
        ("substeps_frictionless", {"plant.friction.enabled": False, "timing.substeps": 3}),
        (
            "inductance",
            {"motor.inductance_h": 2e-3, "plant.integration.drive_limit_per_stage": False},
        ),
        (
            "travel_limits",
            {
                "plant.travel_limits.enabled": True,
                "plant.travel_limits.min_rad": [-0.02, -3.0],
                "plant.travel_limits.max_rad": [0.02, 3.0],
            },
        ),
    ],
)
def test_compiled_loop_equals_step_loop_options(
    case: str, over: dict[str, object], monkeypatch: pytest.MonkeyPatch
) -> None:
    duration = 1.2 if case == "encoder_noise" else 0.2
    sc = _scenario("swing_table.yaml", duration, "bsmc_nn", **over)
    fast, _ = _both_loops(sc, 4, monkeypatch)
    enc = fast.signals["los_est_rad"]  # finite, and the run did something
    assert np.all(np.isfinite(enc)) and np.ptp(fast.torque_sent_nm) > 0.0
    if case == "ideal_gyro":  # the readings are not the noisy gyro's
        noisy_over = {**over, "sensors.gyro.ideal": False}
        sc_noisy = _scenario("swing_table.yaml", duration, "bsmc_nn", **noisy_over)
        pert = draw_perturbation(MonteCarloParams.from_params(sc.plant), sc.seed, range(4))
        noisy = simulation.simulate(sc_noisy, 4, pert)
        assert not np.any(fast.gyro_rad_s[:, 1:] == noisy.gyro_rad_s[:, 1:])
    if case == "travel_limits":
        assert np.any(fast.joint_angle_rad[:, :, 0] > 0.02)  # beyond the stop


def test_compiled_loop_per_member_base_motion(monkeypatch: pytest.MonkeyPatch) -> None:
    """Road profile: every member has its own base motion (not shared)."""
    fast, _ = _both_loops(_scenario("road.yaml", 0.2, "bsmc_nn"), 3, monkeypatch)
    assert not np.array_equal(fast.base_rate_rad_s[0], fast.base_rate_rad_s[1])


def test_compiled_batch_member_equals_single_run(monkeypatch: pytest.MonkeyPatch) -> None:
    """``members=[i]`` reproduces member i of a threaded batch exactly."""
    sc = _scenario("case1.yaml", 0.2, "bsmc_nn", **{"sensors.encoder.noise_sigma_rad": 1e-5})
    batch, _ = _both_loops(sc, 6, monkeypatch)
    p = MonteCarloParams.from_params(sc.plant)
    for i in (0, 4):
        single = simulation.simulate(sc, 1, draw_perturbation(p, sc.seed, [i]), members=[i])
        np.testing.assert_array_equal(single.t_s, batch.t_s)
        for name in RESULT_ARRAYS[1:]:  # t_s has no member axis
            np.testing.assert_array_equal(getattr(single, name)[0], getattr(batch, name)[i], name)


def test_compiled_loop_falls_back_to_the_step_loop(monkeypatch: pytest.MonkeyPatch) -> None:
    """A loop that stops (an input the step loop refuses) hands over to the step loop."""
    sc = _scenario("swing_table.yaml", 0.05, "bsmc_nn")
    calls = []

    def refuses(*args: object) -> int:
        calls.append(args)
        return _loop_kernel.STATUS_BAD_TORQUE

    monkeypatch.setattr(_loop_kernel, "closed_loop_kernel", refuses)
    got = simulation.simulate(sc, 2)
    assert calls
    _assert_same_run(got, simulation._simulate(sc, 2, None, None, compiled=False))


def test_compiled_loop_threads() -> None:
    assert simulation.compiled_loop_threads(1) == 1
    assert simulation.compiled_loop_threads(simulation.MIN_MEMBERS_PER_THREAD - 1) == 1
    many = simulation.compiled_loop_threads(10**6)
    assert 1 <= many <= (os.cpu_count() or 1)
