"""The offline control loop of docs/DESIGN.md, written out with the core calls.

Stand-in for ``isp_core.simulation.simulate`` until it exists (then the tests
compare against it): the graph must reproduce this run to 1e-9 rad.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from isp_core import controllers, plant, sensors
from isp_core.config import load_node_params
from isp_core.disturbances import make_profile
from isp_core.kinematics import joint_angles_for_los
from isp_core.trajectory import ReferenceSample, make_reference


def _core(flat: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in flat.items() if not k.startswith("ros.")}


def offline_los(
    scenario: Path | None, overrides: dict[str, Any], files: list[Path] | None = None
) -> np.ndarray:
    """LOS angles (n_steps + 1, 2) of the offline loop, samples k = 0 .. n_steps."""
    ov = [scenario] if scenario else []
    fp = _core(load_node_params("isp_plant", files, ov)) | overrides
    fc = _core(load_node_params("isp_controller", files, ov)) | overrides
    fs = _core(load_node_params("isp_swing_table", files, ov)) | overrides
    rate = float(fp["timing.control_rate_hz"])
    dt = 1.0 / rate
    every = round(rate / float(fp["timing.encoder_rate_hz"]))
    n = round(float(fp["scenario.duration_s"]) * rate)
    seed = int(fp["scenario.seed"])
    base = make_profile(fs).samples(n + 1, dt, 1)
    ref = make_reference(fs).evaluate(np.arange(n + 1, dtype=np.float64) * dt)
    gp = plant.GimbalPlant(plant.PlantParams.from_params(fp), 1)
    gyro = sensors.RateGyro(sensors.GyroParams.from_params(fp), 1, dt, seed)
    enc = sensors.Encoder(sensors.EncoderParams.from_params(fp), 1, seed)
    ctrl = controllers.make_controller(fc, 1)
    los0 = np.asarray(fp["scenario.initial_los_rad"], dtype=np.float64).reshape(1, 2)
    gp.reset(joint_angles_for_los(base[0].quat_gb_xyzw, los0), None, base[0])
    out = np.empty((n + 1, 2))
    for k in range(n + 1):
        truth = gp.truth
        out[k] = truth.los_angles_rad[0]
        if k == n:
            break
        q = enc.sample(truth.joint_angles_rad) if k % every == 0 else None
        w = gyro.sample(truth.omega_p_rad_s)
        if k == 0:
            ctrl.reset(los0, q if q is not None else np.zeros((1, 2)))
        r = ReferenceSample(
            ref.angle_rad[k : k + 1], ref.rate_rad_s[k : k + 1], ref.accel_rad_s2[k : k + 1]
        )
        cmd = ctrl.step(k * dt, w, q, r)
        gp.step(cmd.torque_sat_nm, base[k], base[k + 1])
    return out
