"""Compiled controller step == numpy oracle (``controller_oracle.py``); gyro sample == numpy.

Every scenario runs both backends side by side for a few hundred control steps of a
closed loop (a two-axis double integrator with a disturbance, fed back through a noisy
gyro and a quantised 125 Hz encoder), drives the plant with the *reference*
controller's torque, and compares the kernel's torque and every signal at every step
(floats to 1e-12 of their scale, saturation flags exactly). Each scenario also asserts
that it really exercises what it is named after (saturation, the auxiliary system out
of its dead zone, the PID anti-windup, the NN projection, ...), so a comparison cannot
pass vacuously.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from controller_oracle import make_oracle
from isp_core.controllers import SIGNAL_NAMES, ControlOutput, make_controller
from isp_core.controllers import kernel as _kern
from isp_core.controllers import law as _law
from isp_core.sensors import GyroParams, RateGyro

from isp_core.config import load_node_params

DT = 1e-3
J = np.array([4.0e-3, 1.46e-2])  # double-integrator inertias [kg m^2]
T_R = 0.1  # reference transition [s]


def _p(kind: str, **over: Any) -> dict[str, Any]:
    p = load_node_params("isp_controller")
    p["type"] = kind
    p.update(over)
    return p


@dataclass
class Run:
    """What a scenario saw (for the 'does it exercise X' assertions)."""

    ref: list[ControlOutput] = field(default_factory=list)
    ker: list[ControlOutput] = field(default_factory=list)

    def sig(self, name: str) -> np.ndarray:
        return np.array([o.signals[name] for o in self.ref])

    def saturated_steps(self, lim: float) -> int:
        return int(sum(np.any(np.abs(o.torque_cmd_nm) > lim) for o in self.ref))


def _assert_close(a: np.ndarray, b: np.ndarray, what: str) -> None:
    scale = max(1.0, float(np.abs(a).max()))
    err = float(np.abs(a - b).max())
    assert err <= 1e-12 * scale, f"{what}: |kernel - numpy| = {err:.3g} (scale {scale:.3g})"


def _compare(
    p: dict[str, Any],
    n: int = 1,
    steps: int = 300,
    th0: tuple[float, float] = (0.1047, 0.05),
    dist_nm: tuple[float, float] = (0.02, -0.03),
    noise: float = 2e-3,
    t0: float = 0.0,
    set_gains_at: tuple[int, dict[str, Any]] | None = None,
    gaps: frozenset[int] = frozenset(),
    holds: frozenset[int] = frozenset(),
    overrides: dict[int, tuple[np.ndarray, np.ndarray]] | None = None,
    tell: bool = True,
) -> Run:
    ref_c = make_oracle(p, n)
    ker_c = make_controller(p, n)
    lim = p["motor.torque_limit_nm"]
    rng = np.random.default_rng(11)
    spread = np.linspace(0.8, 1.2, n)[:, None]
    x = np.array(th0)[None] * spread
    v = np.zeros((n, 2))
    los0 = x.copy()
    for c in (ref_c, ker_c):
        c.reset(los0, x.copy())
    lsb = 2 * np.pi / 2**16
    run = Run()
    for k in range(steps):
        t = t0 + k * DT
        # Eq. 54-like reference from th0 to 0 in T_R (too fast for the drive: saturation)
        u = min(t / T_R, 1.0)
        on = float(t < T_R)
        ref = SimpleNamespace(
            angle_rad=los0 * (1 - (6 * u**2 - 8 * u**3 + 3 * u**4)),
            rate_rad_s=-los0 * (12 * u - 24 * u**2 + 12 * u**3) / T_R * on,
            accel_rad_s2=-los0 * (12 - 48 * u + 36 * u**2) / T_R**2 * on,
        )
        gyro = np.stack([v[:, 0], np.sin(x[:, 0]) * v[:, 1], np.cos(x[:, 0]) * v[:, 1]], axis=1)
        gyro = gyro + noise * rng.normal(size=(n, 3))
        enc = np.round(x / lsb) * lsb if k % 8 == 0 else None
        if k in gaps:
            # the controllers miss this sample (the plant goes on with the last torque)
            x, v = x + DT * v, v + DT * (run.ref[-1].torque_sat_nm + np.array(dist_nm)) / J
            continue
        for c in (ref_c, ker_c):
            c.hold_adaptation(k in holds)
        o_ref = ref_c.step(t, gyro, enc, ref)
        o_ker = ker_c.step(t, gyro, None if enc is None else enc.copy(), ref)
        _assert_close(o_ref.torque_cmd_nm, o_ker.torque_cmd_nm, f"step {k} torque_cmd_nm")
        _assert_close(o_ref.torque_sat_nm, o_ker.torque_sat_nm, f"step {k} torque_sat_nm")
        assert np.array_equal(
            np.abs(o_ref.torque_sat_nm) == lim, np.abs(o_ker.torque_sat_nm) == lim
        ), f"step {k}: saturation flags differ"
        assert set(o_ker.signals) == set(SIGNAL_NAMES)
        for name in SIGNAL_NAMES:
            _assert_close(o_ref.signals[name], o_ker.signals[name], f"step {k} {name}")
        run.ref.append(o_ref)
        run.ker.append(o_ker)
        if set_gains_at is not None and k == set_gains_at[0]:
            ref_c.set_gains(set_gains_at[1])
            ker_c.set_gains(set_gains_at[1])
        applied = o_ref.torque_sat_nm
        if overrides is not None and k in overrides:
            # another torque went to some drives (a supervisor's): both laws are told
            torque, mask = overrides[k]
            applied = np.where(mask[:, None], torque, applied)
            for c in (ref_c, ker_c):
                if tell:
                    c.note_applied(applied, mask)
        acc = (applied + np.array(dist_nm)) / J
        v = v + DT * acc
        x = x + DT * v
    return run


#: The paper's Eqs. 48-49 as written: no bound, no saturation or gap rule.
PAPER_NN: dict[str, Any] = {
    "bsmc_nn.robust": "none",
    "bsmc_nn.saturation_freeze": False,
    "bsmc_nn.max_adapt_step_s": 1e3,
}

CASES: dict[str, tuple[str, dict[str, Any]]] = {
    "bsmc_nn": ("bsmc_nn", {}),
    "bsmc_nn_paper": ("bsmc_nn", PAPER_NN),
    "bsmc_nn_sigma": ("bsmc_nn", {**PAPER_NN, "bsmc_nn.robust": "sigma", "bsmc_nn.sigma": 0.01}),
    "bsmc_nn_e": ("bsmc_nn", {**PAPER_NN, "bsmc_nn.robust": "e", "bsmc_nn.sigma": 0.01}),
    "bsmc_nn_projection": (
        "bsmc_nn",
        {
            **PAPER_NN,
            "bsmc_nn.robust": "projection",
            "bsmc_nn.max_weight_norm": 1.0,
            "bsmc_nn.max_eps_hat": 2.0,
        },
    ),
    "bsmc_nn_freeze": ("bsmc_nn", {**PAPER_NN, "bsmc_nn.saturation_freeze": True}),
    "bsmc_nn_hold_rigid_no_coupling": (
        "bsmc_nn",
        {
            "estimator.joint_propagation": "hold",
            "nominal.azimuth_gain": "rigid_body",
            "nominal.coupling_terms": False,
        },
    ),
    "bsmc_sign": ("bsmc", {"bsmc.f_bar": 15.0, "bsmc.phi": 0.05, "bsmc.switching": "sign"}),
    "bsmc_boundary_layer": (
        "bsmc",
        {"bsmc.f_bar": 15.0, "bsmc.phi": 0.05, "bsmc.switching": "saturation"},
    ),
    "smc_sign": ("smc", {"smc.switching": "sign"}),
    "smc_boundary_layer": ("smc", {"smc.switching": "saturation"}),
    "pid_back_calculation": ("pid", {"pid.anti_windup": "back_calculation"}),
    "pid_clamping": ("pid", {"pid.anti_windup": "clamping"}),
    "pid_none_no_feedforward": ("pid", {"pid.anti_windup": "none", "pid.accel_feedforward": False}),
    "adrc": ("adrc", {}),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_kernel_equals_numpy_in_closed_loop(case: str) -> None:
    kind, over = CASES[case]
    p = _p(kind, **over)
    run = _compare(p)
    lim = p["motor.torque_limit_nm"]
    # The fast 6 deg reference saturates the drive at first, later it does not.
    assert run.saturated_steps(lim) > 3, case
    assert run.saturated_steps(lim) < len(run.ref) - 50, case
    if kind == "bsmc_nn":
        norms = run.sig("nn_weight_norm")
        assert np.ptp(norms) > 1e-3  # the weights did adapt
        if case == "bsmc_nn_projection":
            assert np.isclose(norms.max(), 1.0, rtol=1e-12)  # the projection was active
            assert np.isclose(np.abs(run.sig("eps_hat")).max(), 2.0, rtol=1e-12)
        if over.get("bsmc_nn.saturation_freeze", True):
            # held on some saturated steps (eps_hat unchanged from one step to the next)
            held = np.diff(run.sig("eps_hat"), axis=0) == 0.0
            sat = np.array([np.abs(o.torque_cmd_nm) > lim for o in run.ref])[:-1]
            assert np.any(held & sat), case
    if kind == "pid" and over.get("pid.anti_windup") == "clamping":
        # the integrator was frozen on some steps: dI = 0 while the rate error is not 0
        di = np.diff(run.sig("disturbance_est"), axis=0)
        e_r = run.sig("z2")[:-1]
        assert np.any((di == 0.0) & (e_r != 0.0))


def test_auxiliary_system_out_of_its_dead_zone() -> None:
    """Small h, K_lambda: zeta leaves the dead zone and Eq. 37's split step runs every step."""
    for kind in ("bsmc", "bsmc_nn"):
        p = _p(kind, **{"backstepping.h": 2.0, "backstepping.k_lambda": 3.0})
        run = _compare(p, steps=200)
        zeta = np.abs(run.sig("zeta"))
        mu = p["backstepping.mu"]
        assert np.all(zeta[:150, 0, 0] >= mu), kind  # elevation: active, not frozen
        assert np.ptp(zeta[:, 0, 0]) > 1e-3, kind  # and moving
        assert np.all(zeta[1:, 0, 1] < mu), kind  # azimuth: saturated, into the dead zone
        assert run.saturated_steps(p["motor.torque_limit_nm"]) > 3, kind  # with dtau != 0


def test_auxiliary_system_enters_the_dead_zone() -> None:
    """Default gains: zeta drops into the dead zone (the clamp of aux_step) and stays."""
    p = _p("bsmc_nn")
    run = _compare(p, steps=100)
    zeta = run.sig("zeta")
    mu = p["backstepping.mu"]
    assert abs(zeta[0, 0, 0]) >= mu
    assert np.all(np.abs(zeta[5:]) < mu)


@pytest.mark.parametrize("kind", ["bsmc_nn", "bsmc", "smc", "pid", "adrc"])
def test_kernel_batch_equals_numpy_and_singles(kind: str) -> None:
    p = _p(kind)
    n = 5
    _compare(p, n=n, steps=120)  # batch kernel == batch numpy
    # batch kernel == single kernels (member i of the batch alone)
    rng = np.random.default_rng(2)
    gyro = 0.5 * rng.normal(size=(60, n, 3))
    enc = 0.3 * rng.normal(size=(60, n, 2))
    refs = 0.1 * rng.normal(size=(60, 3, n, 2))
    los0, q0 = 0.1 * rng.normal(size=(n, 2)), 0.3 * rng.normal(size=(n, 2))
    batch = make_controller(p, n)
    batch.reset(los0, q0)
    singles = [make_controller(p, 1) for _ in range(n)]
    for i, c in enumerate(singles):
        c.reset(los0[i : i + 1], q0[i : i + 1])
    for k in range(60):
        e = enc[k] if k % 8 == 0 else None
        ob = batch.step(k * DT, gyro[k], e, SimpleNamespace(
            angle_rad=refs[k, 0], rate_rad_s=refs[k, 1], accel_rad_s2=refs[k, 2]))  # fmt: skip
        for i, c in enumerate(singles):
            oi = c.step(k * DT, gyro[k, i : i + 1], None if e is None else e[i : i + 1],
                        SimpleNamespace(angle_rad=refs[k, 0, i : i + 1],
                                        rate_rad_s=refs[k, 1, i : i + 1],
                                        accel_rad_s2=refs[k, 2, i : i + 1]))  # fmt: skip
            # one code path: the member's arithmetic does not depend on the batch
            assert np.array_equal(oi.torque_cmd_nm, ob.torque_cmd_nm[i : i + 1])
            for name in SIGNAL_NAMES:
                assert np.array_equal(oi.signals[name], ob.signals[name][i : i + 1]), name


def test_broadcast_and_strided_inputs() -> None:
    """Read-only broadcast references and strided gyro views (what simulate passes)."""
    p = _p("bsmc_nn")
    n = 3
    a = make_controller(p, n)
    b = make_controller(p, n)
    for c in (a, b):
        c.reset(np.full((n, 2), 0.05), np.zeros((n, 2)))
    wide = np.random.default_rng(4).normal(size=(n, 7))
    row = np.array([0.01, -0.02])
    bc = SimpleNamespace(**{k: np.broadcast_to(row * (j + 1), (n, 2)) for j, k in
                            enumerate(("angle_rad", "rate_rad_s", "accel_rad_s2"))})  # fmt: skip
    cp = SimpleNamespace(**{k: np.ascontiguousarray(v) for k, v in vars(bc).items()})
    for k in range(10):
        oa = a.step(k * DT, wide[:, 2:5], wide[:, 0:2] if k == 0 else None, bc)
        ob = b.step(k * DT, wide[:, 2:5].copy(), wide[:, 0:2].copy() if k == 0 else None, cp)
        assert np.array_equal(oa.torque_cmd_nm, ob.torque_cmd_nm)


def test_set_gains_mid_run_keeps_equivalence() -> None:
    p = _p("bsmc_nn")
    new = _p("bsmc_nn", **{"bsmc_nn.gamma1": 50.0, "backstepping.h": 150.0,
                           "backstepping.k_lambda": 12000.0, "bsmc_nn.width": 4.0,
                           "motor.torque_limit_nm": 0.8})  # fmt: skip
    _compare(p, steps=200, set_gains_at=(100, new))
    pid_new = _p("pid", **{"pid.anti_windup": "clamping", "pid.rate_kp": [0.6, 2.2]})
    _compare(_p("pid"), steps=200, set_gains_at=(100, pid_new))


def test_state_reproduces_the_oracle_state() -> None:
    p = _p("bsmc_nn", **{"bsmc_nn.robust": "e", "bsmc_nn.sigma": 0.2})
    ref_c = make_oracle(p, 2)
    ker_c = make_controller(p, 2)
    rng = np.random.default_rng(8)
    for c in (ref_c, ker_c):
        c.reset(np.full((2, 2), 0.05), np.full((2, 2), 0.2))
    for k in range(40):
        g = rng.normal(size=(2, 3))
        # first encoder sample only at step 3: steps without any sample yet, too
        e = 0.2 + 0.01 * rng.normal(size=(2, 2)) if k % 8 == 3 else None
        r = SimpleNamespace(angle_rad=np.zeros((2, 2)), rate_rad_s=np.zeros((2, 2)),
                            accel_rad_s2=np.ones((2, 2)))  # fmt: skip
        ref_c.step(k * DT, g, e, r)
        ker_c.step(k * DT, g, e, r)
    law_state = {"_w": "w_hat", "_eps": "eps_hat", "_theta": "theta", "_zeta": "zeta",
                 "_s": "s", "_b": "b", "_dtau": "dtau"}  # fmt: skip
    for name, kname in law_state.items():
        want = getattr(ref_c, name).reshape(2, -1)
        _assert_close(want, ker_c.state(kname), name)
    est = {"los_rad": "los_rad", "los_rate_rad_s": "los_rate_rad_s", "joint_rad": "joint_rad",
           "joint_rate_rad_s": "joint_rate_rad_s", "_enc_last": "encoder_last_rad"}  # fmt: skip
    for name, kname in est.items():
        _assert_close(getattr(ref_c._est, name), ker_c.state(kname), name)


@pytest.mark.parametrize("kind", ["bsmc_nn", "pid"])
def test_input_errors_identical(kind: str) -> None:
    """Same ValueError messages, raised in the same order, state untouched after refusals."""
    p = _p(kind)
    ctrls = [make_oracle(p, 2), make_controller(p, 2)]
    z = np.zeros((2, 2))
    ok = SimpleNamespace(angle_rad=z, rate_rad_s=z, accel_rad_s2=z)
    nan_g = np.zeros((2, 3))
    nan_g[1, 2] = np.nan
    inf_e = np.zeros((2, 2))
    inf_e[0, 1] = -np.inf
    bad_acc = SimpleNamespace(angle_rad=z, rate_rad_s=z, accel_rad_s2=np.full((2, 2), np.nan))
    cases = [
        (0.0, nan_g, None, ok),
        (0.0, np.zeros((2, 3)), inf_e, ok),
        (0.0, np.zeros((2, 3)), None, bad_acc),
        (np.nan, np.zeros((2, 3)), None, ok),
        (np.nan, nan_g, None, ok),  # the input's NaN is named first
        (0.0, np.zeros((1, 3)), None, ok),
    ]
    for c in ctrls:
        c.reset(np.full((2, 2), 0.01), z)
    for args in cases:
        msgs = []
        for c in ctrls:
            with pytest.raises(ValueError) as info:
                c.step(*args)
            msgs.append(str(info.value))
        assert msgs[0] == msgs[1]
    outs = [c.step(0.0, np.zeros((2, 3)), z, ok) for c in ctrls]
    _assert_close(outs[0].torque_cmd_nm, outs[1].torque_cmd_nm, "after refusals")
    for c in ctrls:
        with pytest.raises(ValueError, match=re.escape("t_s must increase: got 0.0 after 0.0")):
            c.step(0.0, np.zeros((2, 3)), None, ok)
    outs = [c.step(DT, np.ones((2, 3)), None, ok) for c in ctrls]
    _assert_close(outs[0].torque_cmd_nm, outs[1].torque_cmd_nm, "after the time refusal")


def test_outputs_are_not_overwritten_by_later_steps() -> None:
    c = make_controller(_p("bsmc_nn"), 1)
    c.reset(np.array([[0.05, 0.0]]), np.zeros((1, 2)))
    z = np.zeros((1, 2))
    r = SimpleNamespace(angle_rad=z, rate_rad_s=z, accel_rad_s2=z)
    o0 = c.step(0.0, np.zeros((1, 3)), z, r)
    kept = o0.torque_cmd_nm.copy()
    c.step(DT, np.ones((1, 3)), None, r)
    assert np.array_equal(o0.torque_cmd_nm, kept)


# ---------------------------------------------------------------------------- gyro
def _gyro_params(**over: Any) -> GyroParams:
    flat = load_node_params("isp_plant")
    flat.update({
        "sensors.gyro.ideal": False,
        "sensors.gyro.noise_density_rad_s_sqrt_hz": 2e-4,
        "sensors.gyro.turn_on_bias_sigma_rad_s": 1e-3,
        "sensors.gyro.bias_rad_s": [1e-3, -2e-3, 5e-4],
        "sensors.gyro.bias_random_walk_rad_s2_sqrt_hz": 1e-3,
        "sensors.gyro.scale_factor_error_ppm": [300.0, -200.0, 100.0],
        "sensors.gyro.resolution_rad_s": 1e-4,
        "sensors.gyro.range_rad_s": 1.0,
    })  # fmt: skip
    flat.update(over)
    return GyroParams.from_params(flat)


@pytest.mark.parametrize(
    "over",
    [
        {},
        {"sensors.gyro.resolution_rad_s": 0.0, "sensors.gyro.range_rad_s": 0.0},
        {"sensors.gyro.ideal": True},
    ],
)
def test_gyro_kernel_bit_identical(over: dict[str, Any]) -> None:
    params = _gyro_params(**over)
    n = 3
    # block_steps 7: several refills inside the run
    ref = RateGyro(params, n, DT, 42, members=[4, 0, 9], block_steps=7, backend="numpy")
    ker = RateGyro(params, n, DT, 42, members=[4, 0, 9], block_steps=7)
    single = RateGyro(params, 1, DT, 42, members=[0], block_steps=7)
    rng = np.random.default_rng(0)
    clipped = 0
    for _ in range(50):
        wide = 0.8 * rng.normal(size=(n, 5))
        wide.setflags(write=False)
        omega = wide[:, 1:4]  # strided read-only view, as the plant's truth
        a, b = ref.sample(omega), ker.sample(omega)
        assert np.array_equal(a, b)
        assert np.array_equal(single.sample(omega[1:2]), b[1:2])
        clipped += int(np.sum(np.abs(a) == params.range_rad_s))
    assert np.array_equal(ref.drift_rad_s, ker.drift_rad_s)
    if not params.ideal:
        assert np.any(ref.drift_rad_s != 0.0)
        if params.resolution_rad_s > 0.0:
            lsb = params.resolution_rad_s
            assert np.allclose(b / lsb, np.round(b / lsb), rtol=0, atol=1e-6)
            assert clipped > 0


def test_gyro_kernel_rejects_non_finite_without_consuming_noise() -> None:
    params = _gyro_params()
    ref = RateGyro(params, 2, DT, 1, block_steps=4, backend="numpy")
    ker = RateGyro(params, 2, DT, 1, block_steps=4)
    bad = np.zeros((2, 3))
    bad[1, 0] = np.inf
    for k in range(12):
        if k % 5 == 4:  # refusals at various positions in the noise block
            for g in (ref, ker):
                with pytest.raises(ValueError, match="omega_p_rad_s contains non-finite"):
                    g.sample(bad)
        assert np.array_equal(ref.sample(np.ones((2, 3))), ker.sample(np.ones((2, 3))))


def test_kernel_basis_equals_reference_basis() -> None:
    """The kernel's blocked evaluation of Eq. 30 == the oracle's ``basis`` to ~1e-14.

    Inputs from the centres' range out to far outside it (Theta down to underflow).
    """
    p = _p("bsmc_nn", **{"bsmc_nn.n_neurons": 53})  # blocks of 8 do not divide 53
    n = 400
    rng = np.random.default_rng(6)
    scale = np.logspace(-3, 2.5, n)[:, None]
    los0 = 0.1 * rng.normal(size=(n, 2)) * scale
    c = make_controller(p, n)
    c.reset(los0, np.zeros((n, 2)))
    gyro = 5.0 * rng.normal(size=(n, 3)) * scale
    z = np.zeros((n, 2))
    out = c.step(0.0, gyro, z, SimpleNamespace(angle_rad=z, rate_rad_s=z, accel_rad_s2=z))
    want = make_oracle(p, n).basis(out.signals["z1"], out.signals["s"])  # the oracle's formula
    got = c.state("theta").reshape(n, 2, -1)
    assert want.min() < 1e-100 and want.max() > 0.99  # the range claimed above
    # The reference itself rounds the exponent E to ~|E| ulp: compare relative to that.
    exponent = np.log(np.maximum(want, 1e-300))
    near = want > 1e-280
    rel = np.abs(got[near] / want[near] - 1.0)
    assert np.all(rel <= 1e-14 + 4e-16 * np.abs(exponent[near]))
    assert np.all(np.abs(got[~near] - want[~near]) < 1e-270)  # (gradual) underflow


def test_noise_refilled_in_other_blocks_and_row_ranges_is_the_same_stream() -> None:
    """The compiled loop draws the gyro noise in its own block lengths and per member
    range (``_BlockNoise.fill_rows``): the numbers are the sensor's own, in order."""
    params = _gyro_params()
    own = RateGyro(params, 3, DT, 8, members=[2, 5, 1], block_steps=7).noise
    other = RateGyro(params, 3, DT, 8, members=[2, 5, 1], block_steps=7).noise
    want = np.stack([own.take() for _ in range(21)], axis=1)  # 3 blocks of 7 steps
    got = []
    for length in (5, 11, 5):  # another block length, rows drawn in two ranges
        buf = np.empty((3, length, 6))
        other.fill_rows(buf, 0, 2)
        other.fill_rows(buf, 2, 3)
        got.append(buf)
    np.testing.assert_array_equal(np.concatenate(got, axis=1), want)


@pytest.mark.parametrize("propagation", ["extrapolate", "hold"])
def test_kernel_schedule_is_the_timing_step_derives(propagation: str) -> None:
    """``kernel_schedule`` (the compiled loop's per-step timing) drives the kernel to the
    very numbers ``step`` gives, and refuses the times ``step`` refuses."""
    p = _p("bsmc_nn", **{"estimator.joint_propagation": propagation})
    n, steps = 2, 40
    a, b = make_controller(p, n), make_controller(p, n)
    x0 = np.array([[0.1, 0.05], [0.08, -0.02]])
    for c in (a, b):
        c.reset(x0, x0)
    t = 0.25 + np.arange(steps) * DT
    due = np.arange(steps) % 8 == 0
    dt, mode, enc_dt = b.kernel_schedule(t, due)
    assert set(mode.tolist()) >= {_law.ENC_FIRST, _law.ENC_SAMPLE}
    assert (_law.ENC_EXTRAPOLATE if propagation == "extrapolate" else _law.ENC_NONE) in mode
    par, state = b.kernel_arrays()
    kernel = _kern.control_kernel()
    rng = np.random.default_rng(3)
    z = np.zeros((n, 2))
    ref = SimpleNamespace(angle_rad=z, rate_rad_s=z, accel_rad_s2=z)
    for k in range(steps):
        gyro = 0.1 * rng.normal(size=(n, 3))
        enc = x0 + 1e-3 * k if due[k] else None
        want = a.step(float(t[k]), gyro, enc, ref)
        out = np.empty((_law.O_SIZE, n, 2))
        enc_arr = z if enc is None else enc
        assert kernel(par, state, gyro, enc_arr, z, z, z, out, dt[k], mode[k], enc_dt[k]) == 0
        np.testing.assert_array_equal(out[_law.O_TC], want.torque_cmd_nm)
        np.testing.assert_array_equal(out[_law.O_LOS], want.signals["los_est_rad"])
    with pytest.raises(ValueError, match="must increase"):
        make_controller(p, 1).kernel_schedule(np.array([0.0, 0.0]), np.ones(2, dtype=bool))


def test_kernel_equals_numpy_across_gaps() -> None:
    """Missed samples (dt of 2, 4 and 9 periods): the gap rule skips the adaptation."""
    p = _p("bsmc_nn", **{"bsmc_nn.saturation_freeze": False})
    gaps = frozenset({150, 200, 201, 202, 250, *range(260, 268)})
    run = _compare(p, gaps=gaps)
    eps = run.sig("eps_hat")[:, 0, 0]
    done = [k for k in range(300) if k not in gaps]  # the steps the controllers ran
    # after step 149: step 151 (dt = 2 ms, adapted); after 199: 203 (4 ms, skipped);
    # after 259: 268 (9 ms, skipped)
    assert eps[done.index(151)] != eps[done.index(149)]
    assert eps[done.index(203)] == eps[done.index(199)]
    assert eps[done.index(268)] == eps[done.index(259)]
    assert eps[done.index(204)] != eps[done.index(203)]  # and it adapts again after


def test_kernel_equals_numpy_with_held_adaptation() -> None:
    """Steps on stale samples (hold_adaptation): the estimator runs, the network holds."""
    p = _p("bsmc_nn", **{"bsmc_nn.saturation_freeze": False})
    holds = frozenset(range(120, 140))
    run = _compare(p, holds=holds)
    eps = run.sig("eps_hat")[:, 0, 0]
    los = run.sig("los_est_rad")[:, 0, 0]
    assert np.all(eps[120:140] == eps[119])  # held
    assert np.ptp(los[119:140]) > 0.0  # the LOS estimate still integrates the gyro
    assert eps[141] != eps[140]  # released


def _overridden(n: int, steps: range, members: tuple[int, ...]) -> dict[int, tuple[Any, Any]]:
    """A supervisor's torque of 0.05 N m on ``members`` at ``steps``."""
    mask = np.isin(np.arange(n), members)
    return {k: (np.full((n, 2), 0.05), mask) for k in steps}


@pytest.mark.parametrize("kind", ["bsmc_nn", "pid", "adrc"])
def test_kernel_equals_numpy_with_the_torque_overridden(kind: str) -> None:
    """Steps whose torque a supervisor replaced on some members (note_applied): the
    network and the PID's integrators hold there, the ADRC observer takes the torque
    applied; the other members go on as before."""
    n = 3
    over = range(120, 160)
    p = _p(kind, **({"bsmc_nn.saturation_freeze": False} if kind == "bsmc_nn" else {}))
    run = _compare(p, n=n, overrides=_overridden(n, over, (0, 2)))
    if kind == "bsmc_nn":
        eps = run.sig("eps_hat")[:, :, 0]
        # steps 121..160 integrate over the intervals after the overridden steps
        assert np.all(eps[121:161, 0] == eps[120, 0]) and np.all(eps[121:161, 2] == eps[120, 2])
        assert np.ptp(eps[120:161, 1]) > 0.0  # member 1 adapts on
        assert eps[162, 0] != eps[161, 0]  # released
    elif kind == "pid":
        i_rate = run.sig("disturbance_est")[:, :, 0]
        assert np.all(i_rate[121:161, 0] == i_rate[120, 0])
        assert np.ptp(i_rate[120:161, 1]) > 0.0
        assert i_rate[162, 0] != i_rate[161, 0]
    else:
        # the ESO told the torque applied estimates another disturbance than one told
        # its own torque (the same run without the note)
        told = run.sig("disturbance_est")[:, 0, 0]
        blind_run = _compare(p, n=n, overrides=_overridden(n, over, (0, 2)), tell=False)
        blind = blind_run.sig("disturbance_est")[:, 0, 0]
        assert np.max(np.abs(told[130:160] - blind[130:160])) > 1.0
