"""Offline closed-loop simulation: the control step of ``docs/DESIGN.md``, run fast.

One step ``k`` at ``t_k = k * dt`` (the ROS lock-step graph performs exactly these calls
in the same order, in three processes):

1. the gyro samples the plant's inner-gimbal rate at ``t_k``; on encoder steps the
   encoder samples the joint angles;
2. the controller maps (gyro, encoder, reference at ``t_k``) to a torque command;
3. the plant applies that command over ``[t_k, t_{k+1})`` with base samples ``k``, ``k+1``.

With ``faults.*`` enabled (:mod:`isp_core.faults`) a :class:`~isp_core.faults.FaultInjector`
alters the gyro and encoder samples after 1, the command and the plant factors before
3; with ``safety.enabled`` the controller runs inside a
:class:`~isp_core.safety.SafetySupervisor`. With neither, the loop is unchanged.

Every array carries the batch dimension ``N`` first, so one call runs a single case
(``N = 1``) or a Monte Carlo batch.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import config
from .config import ConfigError, ParamSpec, validate_params
from .controllers import SIGNAL_NAMES, make_controller
from .disturbances import BaseSeries, make_profile
from .faults import make_fault_injector
from .kinematics import joint_angles_for_los
from .metrics import Metrics, compute_metrics_batch
from .motor import MotorParams
from .plant import GimbalPlant, Perturbation, PlantParams, TimingParams
from .safety import SafetySupervisor
from .sensors import Encoder, EncoderParams, GyroParams, RateGyro
from .trajectory import ReferenceSample, make_reference

__all__ = [
    "AXES",
    "SCENARIO_PARAM_SPECS",
    "Scenario",
    "SimResult",
    "encoder_due",
    "simulate",
    "step_time_s",
]

FloatArray = NDArray[np.float64]

#: Axis names in the order of every ``(..., 2)`` array.
AXES: tuple[str, str] = ("elevation", "azimuth")

#: ``scenario.*`` parameters read by the simulation itself (the others' owners declare theirs).
SCENARIO_PARAM_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("scenario.name", "string", "Scenario name used in reports [-]"),
    ParamSpec(
        "scenario.duration_s",
        "double",
        "Simulated duration of a run [s]",
        min_value=0.001,
        max_value=86400.0,
        read_only=True,
    ),
)


def step_time_s(k: int, dt_s: float) -> float:
    """Time of control step ``k`` [s]; the one formula every process uses (bit-identical)."""
    return k * dt_s


def encoder_due(k: int, decimation: int) -> bool:
    """True on the steps that carry an encoder sample (0, 8, 16, ... at 1 kHz / 125 Hz)."""
    return k % decimation == 0


@dataclass(frozen=True)
class Scenario:
    """The merged parameters of each node for one case.

    Attributes
    ----------
    plant, controller, swing_table : mapping
        Flat parameters as the nodes ``isp_plant``, ``isp_controller`` and
        ``isp_swing_table`` see them.
    sources : tuple of str
        Parameter files merged, in order (for the run record).
    """

    plant: Mapping[str, Any]
    controller: Mapping[str, Any]
    swing_table: Mapping[str, Any]
    sources: tuple[str, ...] = ()

    @classmethod
    def load(
        cls,
        overlays: Iterable[Path | str] = (),
        files: Sequence[Path | str] | None = None,
    ) -> Scenario:
        """Merge the default parameter files and ``overlays`` (scenario files) per node."""
        paths = [Path(p) for p in (config.default_files() if files is None else files)]
        paths += [Path(p) for p in overlays]
        return cls(
            plant=config.load_node_params("isp_plant", paths),
            controller=config.load_node_params("isp_controller", paths),
            swing_table=config.load_node_params("isp_swing_table", paths),
            sources=tuple(str(p) for p in paths),
        )

    def with_overrides(self, node: str, values: Mapping[str, Any]) -> Scenario:
        """Copy with parameters of one node (or ``"/**"`` for all) replaced."""
        if node not in ("/**", *config.NODE_NAMES):
            raise ConfigError(f"unknown node '{node}' (one of /**, {', '.join(config.NODE_NAMES)})")

        def merged(name: str, current: Mapping[str, Any]) -> Mapping[str, Any]:
            return {**current, **values} if node in ("/**", name) else current

        return replace(
            self,
            plant=merged("isp_plant", self.plant),
            controller=merged("isp_controller", self.controller),
            swing_table=merged("isp_swing_table", self.swing_table),
        )

    def with_controller(self, controller_type: str) -> Scenario:
        """Copy running controller ``controller_type`` (smc, bsmc, bsmc_nn, pid, adrc)."""
        return self.with_overrides("isp_controller", {"type": controller_type})

    @property
    def name(self) -> str:
        """``scenario.name``."""
        return str(self._scenario()["scenario.name"])

    @property
    def duration_s(self) -> float:
        """``scenario.duration_s``."""
        return float(self._scenario()["scenario.duration_s"])

    @property
    def seed(self) -> int:
        """``scenario.seed``."""
        return int(self.plant["scenario.seed"])

    @property
    def initial_los_rad(self) -> FloatArray:
        """``scenario.initial_los_rad`` [elevation, azimuth] [rad]."""
        return np.asarray(self.plant["scenario.initial_los_rad"], dtype=np.float64)

    def _scenario(self) -> dict[str, Any]:
        own = {k: v for k, v in self.plant.items() if k in {s.name for s in SCENARIO_PARAM_SPECS}}
        return validate_params(own, SCENARIO_PARAM_SPECS)


@dataclass(frozen=True)
class SimResult:
    """Time series of one simulation (``T`` control steps, ``N`` members).

    Sample ``k`` holds the state at ``t_k``, the sensor readings and command of step ``k``,
    and the torques the plant applied over ``[t_k, t_{k+1})``.

    Attributes
    ----------
    controller : str
        Controller type.
    t_s : ndarray, shape (T,)
    los_angle_rad, los_rate_rad_s : ndarray, shape (N, T, 2)
        True LOS angles and inertial LOS rates in G [elevation, azimuth].
    reference_rad, reference_rate_rad_s : ndarray, shape (N, T, 2)
    joint_angle_rad, joint_rate_rad_s : ndarray, shape (N, T, 2)
    gyro_rad_s : ndarray, shape (N, T, 3)
        Gyro samples as the controller received them.
    torque_cmd_nm : ndarray, shape (N, T, 2)
        Designed law T_c (before the controller's own clip).
    torque_sent_nm : ndarray, shape (N, T, 2)
        What was sent to the drive (T_u).
    torque_applied_nm, friction_torque_nm, imbalance_torque_nm : ndarray, shape (N, T, 2)
        Period means from the plant.
    base_rate_rad_s : ndarray, shape (N, T, 3)
        Base inertial rate in B.
    signals : dict of str to ndarray, shape (N, T, 2)
        Controller internals (``SIGNAL_NAMES``: s, zeta, nn_weight_norm, ...).
    torque_limit_nm : float
    safety_state : ndarray of int8, shape (N, T), or None
        :class:`~isp_core.safety.SafetyState` per member and step when the supervisor
        ran (``safety.enabled``), else None.
    """

    controller: str
    scenario: str
    t_s: FloatArray
    los_angle_rad: FloatArray
    los_rate_rad_s: FloatArray
    reference_rad: FloatArray
    reference_rate_rad_s: FloatArray
    joint_angle_rad: FloatArray
    joint_rate_rad_s: FloatArray
    gyro_rad_s: FloatArray
    torque_cmd_nm: FloatArray
    torque_sent_nm: FloatArray
    torque_applied_nm: FloatArray
    friction_torque_nm: FloatArray
    imbalance_torque_nm: FloatArray
    base_rate_rad_s: FloatArray
    torque_limit_nm: float
    signals: dict[str, FloatArray] = field(default_factory=dict)
    safety_state: NDArray[np.int8] | None = None

    @property
    def n_batch(self) -> int:
        """Number of members N."""
        return int(self.los_angle_rad.shape[0])

    def metrics(
        self,
        axis: int = 0,
        transient_s: float = 1.0,
        disturbance_hz: float | None = None,
        base_axis: int = 0,
    ) -> list[Metrics]:
        """Metrics per member for one axis (0 elevation, 1 azimuth), ``docs/METRICS.md``.

        ``base_axis`` selects the component of the base rate in B used for isolation.
        """
        return compute_metrics_batch(
            self.t_s,
            self.los_angle_rad[:, :, axis],
            self.reference_rad[:, :, axis],
            self.los_rate_rad_s[:, :, axis],
            torque_cmd_nm=self.torque_cmd_nm[:, :, axis],
            torque_applied_nm=self.torque_applied_nm[:, :, axis],
            torque_limit_nm=self.torque_limit_nm,
            base_rate_rad_s=self.base_rate_rad_s[:, :, base_axis],
            transient_s=transient_s,
            disturbance_hz=disturbance_hz,
        )


def simulate(
    scenario: Scenario,
    n_batch: int = 1,
    perturbation: Perturbation | None = None,
    members: Sequence[int] | None = None,
) -> SimResult:
    """Run the closed loop for ``scenario.duration_s``.

    Parameters
    ----------
    scenario : Scenario
    n_batch : int
        Number of members N (Monte Carlo); sensor noise of member ``i`` is seeded
        from ``(scenario.seed, members[i])``.
    perturbation : Perturbation, optional
        Per-member plant factors (default: ``plant.perturbation.*`` for all members).
    members : sequence of int, optional
        Member indices (default ``0 .. N-1``); a single run of member ``i`` of a
        batch uses ``members=[i]`` and reproduces it exactly.

    Returns
    -------
    SimResult
    """
    if members is not None and len(members) != n_batch:
        raise ValueError(f"members: expected {n_batch} indices, got {len(members)}")
    first = 0 if members is None else int(members[0])
    plant_params = PlantParams.from_params(scenario.plant)
    timing: TimingParams = plant_params.timing
    dt = timing.dt_s
    decimation = timing.encoder_decimation
    n_steps = round(scenario.duration_s / dt)
    seed = scenario.seed

    plant = GimbalPlant(plant_params, n_batch, perturbation)
    gyro = RateGyro(GyroParams.from_params(scenario.plant), n_batch, dt, seed, members)
    encoder = Encoder(EncoderParams.from_params(scenario.plant), n_batch, seed, members)
    profile = make_profile(scenario.swing_table, first_member=first)
    base: BaseSeries = profile.samples(n_steps + 1, dt, n_batch)
    reference = make_reference(scenario.swing_table)
    controller = make_controller(scenario.controller, n_batch)
    torque_limit = MotorParams.from_params(scenario.controller).torque_limit_nm
    supervisor = None
    if any(k.startswith("safety.") for k in scenario.controller):
        if SafetySupervisor.enabled_in(scenario.controller):
            supervisor = SafetySupervisor.from_params(controller, scenario.controller)
    faults = make_fault_injector(scenario.plant, n_batch, dt, seed, members)
    pert0 = plant.perturbation

    los0 = np.tile(scenario.initial_los_rad, (n_batch, 1))
    q0 = joint_angles_for_los(base.quat_gb_xyzw[0], los0)
    truth = plant.reset(q0, None, base[0])
    encoder_k = encoder.sample(truth.joint_angles_rad)
    # The controller starts from what it can know: the scenario's initial LOS (the target
    # miss distance) and its first encoder reading.
    ctrl = controller if supervisor is None else supervisor
    ctrl.reset(los0, encoder_k)
    safety_rec = None if supervisor is None else np.empty((n_steps, n_batch), dtype=np.int8)

    # Recorded time-major (one contiguous block per step), returned member-major.
    shape2 = (n_steps, n_batch, 2)
    rec = {
        name: np.empty(shape2)
        for name in (
            "los_angle_rad",
            "los_rate_rad_s",
            "reference_rad",
            "reference_rate_rad_s",
            "joint_angle_rad",
            "joint_rate_rad_s",
            "torque_cmd_nm",
            "torque_sent_nm",
            "torque_applied_nm",
            "friction_torque_nm",
            "imbalance_torque_nm",
        )
    }
    gyro_rec = np.empty((n_steps, n_batch, 3))
    signals = {name: np.empty(shape2) for name in SIGNAL_NAMES}
    t_rec = np.array([step_time_s(k, dt) for k in range(n_steps)])
    # The reference is open loop: evaluate it once for the whole run (Horner's scheme, so
    # each element is bit-identical to a per-step evaluation, as the swing-table node does).
    ref_all = reference.evaluate(t_rec)

    for k in range(n_steps):
        t_k = float(t_rec[k])
        gyro_k = gyro.sample(truth.omega_p_rad_s)
        if encoder_due(k, decimation):
            if k > 0:
                encoder_k = encoder.sample(truth.joint_angles_rad)
            enc: FloatArray | None = encoder_k
        else:
            enc = None
        if faults is not None:
            gyro_k = faults.on_gyro(k, t_k, gyro_k)
            enc = faults.on_encoder(k, t_k, enc)
        if n_batch == 1:
            ref_k = ReferenceSample(*(part[k : k + 1] for part in ref_all))
        else:
            ref_k = ReferenceSample(*(np.broadcast_to(part[k], (n_batch, 2)) for part in ref_all))
        out = ctrl.step(t_k, gyro_k, enc, ref_k)
        if safety_rec is not None and supervisor is not None:
            safety_rec[k] = supervisor.member_states

        rec["los_angle_rad"][k] = truth.los_angles_rad
        rec["los_rate_rad_s"][k] = truth.los_rates_rad_s
        rec["joint_angle_rad"][k] = truth.joint_angles_rad
        rec["joint_rate_rad_s"][k] = truth.joint_rates_rad_s
        rec["reference_rad"][k] = ref_k.angle_rad
        rec["reference_rate_rad_s"][k] = ref_k.rate_rad_s
        rec["torque_cmd_nm"][k] = out.torque_cmd_nm
        rec["torque_sent_nm"][k] = out.torque_sat_nm
        gyro_rec[k] = gyro_k
        for name in SIGNAL_NAMES:
            signals[name][k] = out.signals[name]

        if faults is None:
            truth = plant.step(out.torque_sat_nm, base[k], base[k + 1])
        else:
            pert = faults.on_params(t_k, pert0)
            if pert is not None:
                plant.set_perturbation(pert)
            truth = plant.step(faults.on_command(k, t_k, out.torque_sat_nm), base[k], base[k + 1])
        rec["torque_applied_nm"][k] = truth.applied_torque_nm
        rec["friction_torque_nm"][k] = truth.friction_torque_nm
        rec["imbalance_torque_nm"][k] = truth.imbalance_torque_nm

    return SimResult(
        controller=str(scenario.controller["type"]),
        scenario=scenario.name,
        t_s=t_rec,
        gyro_rad_s=_member_major(gyro_rec),
        base_rate_rad_s=np.moveaxis(base.omega_b_rad_s[:n_steps], 0, 1).copy(),
        torque_limit_nm=float(torque_limit),
        signals={name: _member_major(v) for name, v in signals.items()},
        safety_state=None if safety_rec is None else np.ascontiguousarray(safety_rec.T),
        **{name: _member_major(v) for name, v in rec.items()},
    )


def _member_major(time_major: FloatArray) -> FloatArray:
    """(T, N, ...) recording -> (N, T, ...) view (no copy: a strided transpose of a large
    Monte Carlo batch would cost as much as the simulation itself)."""
    return np.moveaxis(time_major, 0, 1)
