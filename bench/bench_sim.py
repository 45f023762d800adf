"""Speed of the offline closed loop (prints figures, asserts nothing).

1. One 10 s two-axis BSMC-NN run (swing-table scenario: pitch and yaw base motion,
   gyro and encoder models on): wall time, x real time, control steps per second.
2. A Monte Carlo batch (N perturbed members, default N = 1000 for 1 s): controller steps
   (members x steps) per second of the whole ``simulate`` call (set-up, sensors with
   noise, controller, plant with friction, recording), the median of ``MC_REPEATS`` runs.
   ``simulate`` runs its compiled loop, on up to one thread per core.
3. Baseline, measured in the same run: the same model and controller with the plant
   integrated by ``scipy.integrate.solve_ivp`` (RK45) over each control period, on a
   numpy right-hand side built from ``isp_core.dynamics`` / ``motor`` / ``imbalance``.
   Its tolerance is the loosest of 1e-3 .. 1e-10 whose LOS-angle error against a tight
   solve_ivp reference is no larger than our RK4's error against a 32-sub-step RK4
   reference. Plain solve_ivp cannot hold the Karnopp stick/slip switch of our plant,
   so the baseline comparison runs both integrators with ``plant.friction.enabled:
   false`` (rigid body, drive limits per stage, imbalance, base motion: the same model
   on both sides); the figures of 1 and 2 are the full model with friction.

    python bench/bench_sim.py [--quick] [--duration 10] [--members 1000] [--mc-duration 1]
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from isp_core.controllers import make_controller
from isp_core.disturbances import make_profile
from isp_core.montecarlo import MonteCarloParams, draw_perturbation
from isp_core.plant import PlantParams
from isp_core.sensors import Encoder, EncoderParams, GyroParams, RateGyro
from isp_core.simulation import (
    Scenario,
    compiled_loop_threads,
    encoder_due,
    simulate,
    step_time_s,
)
from isp_core.trajectory import make_reference
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

from isp_core import dynamics, imbalance, kinematics, motor
from isp_core.config import default_config_dir

FloatArray = NDArray[np.float64]
SCENARIO = default_config_dir() / "scenarios" / "swing_table.yaml"
RTOL_LADDER = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10)
MC_REPEATS = 3


def _scenario(duration_s: float, **over: Any) -> Scenario:
    sc = Scenario.load([SCENARIO]).with_controller("bsmc_nn")
    return sc.with_overrides("/**", {"scenario.duration_s": duration_s, **over})


def _timed(sc: Scenario, **kw: Any) -> tuple[float, Any]:
    t0 = time.perf_counter()
    res = simulate(sc, **kw)
    return time.perf_counter() - t0, res


def solve_ivp_loop(sc: Scenario, rtol: float) -> tuple[float, FloatArray]:
    """The closed loop of ``simulate`` with the plant integrated by solve_ivp (RK45).

    Returns the wall time [s] and the LOS angles (T, 2) at the control steps.
    """
    p = PlantParams.from_params(sc.plant)
    if p.friction_enabled:
        raise ValueError("the solve_ivp baseline has no stick/slip: run it without friction")
    dt = p.timing.dt_s
    n_steps = round(sc.duration_s / dt)
    gyro = RateGyro(GyroParams.from_params(sc.plant), 1, dt, sc.seed)
    encoder = Encoder(EncoderParams.from_params(sc.plant), 1, sc.seed)
    base = make_profile(sc.swing_table).samples(n_steps + 1, dt, 1)
    reference = make_reference(sc.swing_table)
    controller = make_controller(sc.controller, 1)
    imb = p.imbalance
    rho = imb.pivot_offset_b_m
    per_stage = p.drive_limit_per_stage

    los0 = np.tile(sc.initial_los_rad, (1, 1))
    q = kinematics.joint_angles_for_los(base.quat_gb_xyzw[0], los0)
    qd = np.tile(p.initial_joint_rates_rad_s, (1, 1))
    enc = encoder.sample(q)
    controller.reset(los0, enc)
    out = np.empty((n_steps, 2))

    t0 = time.perf_counter()
    for k in range(n_steps):
        bk, bk1 = base[k], base[k + 1]
        w_p = kinematics.inner_gimbal_rate(bk.omega_b_rad_s, q, qd)
        quat = bk.quat_gb_xyzw / np.linalg.norm(bk.quat_gb_xyzw, axis=1, keepdims=True)
        out[k] = kinematics.los_state(quat, q, w_p)[0][0]
        gyro_k = gyro.sample(w_p)
        e: FloatArray | None = None
        if encoder_due(k, p.timing.encoder_decimation):
            if k > 0:
                enc = encoder.sample(q)
            e = enc
        t_k = step_time_s(k, dt)
        cmd = controller.step(t_k, gyro_k, e, reference.evaluate(t_k, 1)).torque_sat_nm
        w0 = bk.omega_b_rad_s
        dwb = (bk1.omega_b_rad_s - w0) / dt
        f_piv = imbalance.pivot_specific_force(bk.specific_force_b_m_s2, w0, dwb, rho)
        held = motor.drive_torque(p.motor, cmd, qd).torque_nm

        def rhs(
            tau: float,
            y: FloatArray,
            cmd: FloatArray = cmd,
            w0: FloatArray = w0,
            dwb: FloatArray = dwb,
            f_piv: FloatArray = f_piv,
            held: FloatArray = held,
        ) -> FloatArray:
            qs, qds = y[None, :2], y[None, 2:]
            tm = motor.drive_torque(p.motor, cmd, qds).torque_nm if per_stage else held
            ti = imbalance.imbalance_torque(imb, qs, f_piv)
            qdd = dynamics.joint_accelerations(p.inertia, qs, qds, w0 + dwb * tau, dwb, tm + ti)
            return np.concatenate([qds[0], qdd[0]])

        sol = solve_ivp(rhs, (0.0, dt), np.concatenate([q[0], qd[0]]), rtol=rtol, atol=rtol * 1e-3)
        y = sol.y[:, -1]
        q, qd = y[None, :2], y[None, 2:]
    return time.perf_counter() - t0, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="short runs (a few seconds in all)")
    ap.add_argument("--duration", type=float, help="single run [s] (default 10, quick 2)")
    ap.add_argument("--members", type=int, help="Monte Carlo members (default 1000, quick 200)")
    ap.add_argument("--mc-duration", type=float, help="Monte Carlo run [s] (default 1, quick 0.5)")
    ap.add_argument("--calib", type=float, help="baseline runs [s] (default 1, quick 0.3)")
    a = ap.parse_args()
    duration = a.duration or (2.0 if a.quick else 10.0)
    members = a.members or (200 if a.quick else 1000)
    mc_duration = a.mc_duration or (0.5 if a.quick else 1.0)
    calib = a.calib or (0.3 if a.quick else 1.0)
    print(f"bench_sim: scenario {Path(SCENARIO).name}, controller bsmc_nn, sensors on")

    _timed(_scenario(0.05))  # compile / warm caches (the plant kernel) outside the timing
    wall, res = _timed(_scenario(duration))
    steps = res.t_s.shape[0]
    single_sps = steps / wall
    print(
        f"  single run {duration:g} s: wall {wall:.2f} s, x{duration / wall:.1f} real time, "
        f"{single_sps:,.0f} steps/s (target >= x20)"
    )

    sc_mc = _scenario(mc_duration)
    pert = draw_perturbation(MonteCarloParams.from_params(sc_mc.plant), sc_mc.seed, range(members))
    _timed(_scenario(0.02), n_batch=members, perturbation=pert)
    # MC_REPEATS whole runs, the median is the figure and all are shown: the machine is
    # shared (one run can be slowed by other jobs), and the first run of a process also
    # pays for fresh memory pages (~400 MB of results), the later ones reuse freed pages.
    walls = []
    for _ in range(MC_REPEATS):
        wall_1, res_mc = _timed(sc_mc, n_batch=members, perturbation=pert)
        walls.append(wall_1)
        mc_steps = members * res_mc.t_s.shape[0]
        del res_mc  # free the results before the next run
    wall_mc = float(np.median(walls))
    mc_sps = mc_steps / wall_mc
    print(
        f"  Monte Carlo {members} x {mc_duration:g} s ({compiled_loop_threads(members)} threads): "
        f"wall {wall_mc:.2f} s (median of {' '.join(f'{w:.2f}' for w in walls)}), "
        f"{mc_sps:,.0f} controller steps/s (target >= 1e6), "
        f"x{members * mc_duration / wall_mc:.0f} real time in total"
    )

    # ---- baseline, same model on both sides (no stick/slip friction)
    nofric = {"plant.friction.enabled": False}
    sc_b = _scenario(calib, **nofric)
    t_ours, ours = _timed(sc_b)
    _, fine = _timed(_scenario(calib, **nofric, **{"timing.substeps": 32}))
    err_ours = float(np.max(np.abs(ours.los_angle_rad[0] - fine.los_angle_rad[0])))
    _, ref = solve_ivp_loop(sc_b, 1e-11)
    chosen = None
    for rtol in RTOL_LADDER:
        t_b, los_b = solve_ivp_loop(sc_b, rtol)
        err_b = float(np.max(np.abs(los_b - ref)))
        if err_b <= err_ours:
            chosen = (rtol, t_b, err_b)
            break
    if chosen is None:
        chosen = (RTOL_LADDER[-1], t_b, err_b)
        print("  (no tolerance of the ladder reached our RK4 error; the tightest is used)")
    rtol, t_b, err_b = chosen
    # same model on both sides: the tight solve_ivp run against our fine RK4
    cross = float(np.max(np.abs(ref - fine.los_angle_rad[0])))
    steps_b = ours.t_s.shape[0]
    base_sps = steps_b / t_b
    ours_sps = steps_b / t_ours
    print(
        f"  accuracy: our RK4 (1 sub-step) LOS error {err_ours:.2e} rad vs 32 sub-steps; "
        f"solve_ivp RK45 rtol {rtol:g} (atol {rtol * 1e-3:g}): {err_b:.2e} rad vs rtol 1e-11"
    )
    print(f"  model check: solve_ivp (rtol 1e-11) vs our 32-sub-step RK4: {cross:.2e} rad")
    print(
        f"  baseline solve_ivp, {calib:g} s without friction: wall {t_b:.2f} s, "
        f"x{calib / t_b:.2f} real time, {base_sps:,.0f} steps/s"
    )
    print(
        f"  ours on the same model: {ours_sps:,.0f} steps/s = {ours_sps / base_sps:.1f}x baseline"
    )
    print(
        f"  ratio vs baseline: single run (full model) {single_sps / base_sps:.1f}x, "
        f"Monte Carlo {mc_sps / base_sps:.0f}x"
    )
    if not math.isfinite(base_sps):
        raise SystemExit("baseline timing failed")


if __name__ == "__main__":
    main()
