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

Two implementations of the loop give the same numbers, bit for bit: the step-by-step
loop (one kernel call per sensor, controller and plant step, as the ROS graph makes
them; it runs with faults or the safety supervisor) and, otherwise, the compiled loop
(:mod:`isp_core._loop_kernel`: the same per-member kernel functions for many steps per
call, contiguous member ranges on up to one thread per core for large N, the noise
drawn in the sensors' own streams). Base motions that are the same for every member
are then computed once and shared.
"""

from __future__ import annotations

import itertools
import os
import threading
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _loop_kernel as _lk
from . import config
from .config import (
    NODE_NAMES,
    ConfigError,
    ParamSpec,
    check_params_file,
    known_names,
    load_node_params,
    validate_params,
)
from .controllers import SIGNAL_NAMES, ControllerBase, make_controller
from .controllers import law as _cl
from .disturbances import (
    BaseSample,
    BaseSeries,
    Case1Profile,
    Case2Profile,
    CsvProfile,
    StillProfile,
    SweepProfile,
    SwingTableProfile,
    make_profile,
)
from .faults import FaultInjector, make_fault_injector
from .kinematics import joint_angles_for_los
from .metrics import Metrics, compute_metrics_batch
from .motor import MotorParams
from .plant import GimbalPlant, Perturbation, PlantParams, PlantTruth
from .recorded_motion import bag_run_params
from .safety import SafetySupervisor
from .sensors import Encoder, EncoderParams, GyroParams, RateGyro, _BlockNoise
from .timing import TimingParams
from .trajectory import ReferenceSample, make_reference

__all__ = [
    "AXES",
    "CHUNK_STEPS",
    "MIN_MEMBERS_PER_THREAD",
    "RANGES_PER_THREAD",
    "SCENARIO_PARAM_SPECS",
    "Scenario",
    "SimResult",
    "compiled_loop_threads",
    "encoder_due",
    "scenario_from_bag",
    "simulate",
    "step_time_s",
    "validate_scenario",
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
        """Merge the default parameter files and ``overlays`` (scenario files) per node.

        Raises
        ------
        ConfigError
            If an overlay sets a name no node reads where it stands (a typo:
            :func:`isp_core.config.check_params_file`), or a file is unusable.
        """
        base = [Path(p) for p in (config.default_files() if files is None else files)]
        extra = [Path(p) for p in overlays]
        if extra:
            known = config.known_names(base)
            for path in extra:
                config.check_params_file(path, known)
        paths = base + extra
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


def scenario_from_bag(path: str | Path, overlays: Sequence[str | Path] = ()) -> Scenario:
    """The :class:`~isp_core.simulation.Scenario` of a recorded run, from its ``isp_params``.

    Every node gets the bag's merged parameter set (each consumer reads only its own
    names); ``overlays`` (params files) apply on top, per node, as in ``isp-sim``.
    """
    merged = bag_run_params(path)
    if overlays:
        known = known_names()
        for f in overlays:
            check_params_file(f, known)
    nodes: dict[str, dict[str, Any]] = {name: dict(merged) for name in NODE_NAMES}
    for f in overlays:
        for name in NODE_NAMES:
            nodes[name].update(load_node_params(name, [], [Path(f)]))
    return Scenario(
        plant=nodes["isp_plant"],
        controller=nodes["isp_controller"],
        swing_table=nodes["isp_swing_table"],
        sources=(f"{path} (isp_params)", *(str(f) for f in overlays)),
    )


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


#: ``progress(member_steps)``: called as the loop advances, with how many member-steps
#: (members x control steps) it just completed; from the loop's threads.
ProgressFn = Callable[[int], None]


def simulate(
    scenario: Scenario,
    n_batch: int = 1,
    perturbation: Perturbation | None = None,
    members: Sequence[int] | None = None,
    progress: ProgressFn | None = None,
) -> SimResult:
    """Run the closed loop for ``scenario.duration_s``.

    Without faults and safety supervisor the steps run in one compiled loop
    (:mod:`isp_core._loop_kernel`, member ranges on parallel threads for large N);
    otherwise, and whenever that loop meets an input the step-by-step loop would
    refuse, the step-by-step loop runs (and raises its error). Both give the same
    numbers, bit for bit.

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
    progress : callable, optional
        Called with the member-steps just completed, every few hundred steps (the total
        is ``N * round(duration_s / dt)``); it must be cheap and thread-safe.

    Returns
    -------
    SimResult
    """
    return _simulate(scenario, n_batch, perturbation, members, compiled=True, progress=progress)


def validate_scenario(scenario: Scenario) -> None:
    """Check every consumer's parameters as a run would, without running a step.

    Builds and resets plant, sensors, base motion, reference, controller, supervisor
    and faults for one member, so that a bad value is reported before anything that
    depends on it (a tool's own checks, a long batch).

    Raises
    ------
    ConfigError
        With every reason of the first consumer that refuses its parameters.
    """
    _build(scenario, 1, None, None, False)


#: Steps per gyro noise block of the compiled loop (one (N, 128, 6) buffer, refilled).
CHUNK_STEPS = 128

#: Fewest members worth a thread of their own in the compiled loop: below this a batch
#: runs on one thread (starting one and splitting the noise draws costs ~0.1 ms).
MIN_MEMBERS_PER_THREAD = 64

#: Member ranges per thread of the compiled loop, taken from a queue: a thread slowed
#: down (another job on its core) runs fewer of them, the others take the rest.
RANGES_PER_THREAD = 4

#: Base-motion profiles whose motion is the same for every member (no per-member seed):
#: the compiled loop computes their samples once, for one member, and shares them.
_SHARED_MOTION_PROFILES: tuple[type, ...] = (
    StillProfile,
    Case1Profile,
    Case2Profile,
    SwingTableProfile,
    SweepProfile,
    CsvProfile,
)


@dataclass
class _Setup:
    """Everything a run builds before its first step (both loops)."""

    n_batch: int
    n_steps: int
    dt: float
    decimation: int
    plant: GimbalPlant
    gyro: RateGyro
    encoder: Encoder
    base: BaseSeries  # N or (compiled loop, shared motion) 1 member
    controller: ControllerBase
    ctrl: ControllerBase | SafetySupervisor  # what the loop calls
    supervisor: SafetySupervisor | None
    faults: FaultInjector | None
    torque_limit: float
    truth: PlantTruth  # at t_0
    encoder_k: FloatArray
    t_rec: FloatArray
    ref_all: ReferenceSample


def _simulate(
    scenario: Scenario,
    n_batch: int,
    perturbation: Perturbation | None,
    members: Sequence[int] | None,
    compiled: bool,
    progress: ProgressFn | None = None,
) -> SimResult:
    """:func:`simulate`; ``compiled=False`` forces the step-by-step loop (for tests)."""
    if members is not None and len(members) != n_batch:
        raise ValueError(f"members: expected {n_batch} indices, got {len(members)}")
    setup = _build(scenario, n_batch, perturbation, members, compiled)
    if compiled and setup.faults is None and setup.supervisor is None:
        res = _run_compiled(scenario, setup, progress)
        if res is not None:
            return res
        # an input the step loop refuses: run it from scratch, it raises the error
        setup = _build(scenario, n_batch, perturbation, members, False)
    return _run_steps(scenario, setup, progress)


def _build(
    scenario: Scenario,
    n_batch: int,
    perturbation: Perturbation | None,
    members: Sequence[int] | None,
    share_base: bool,
) -> _Setup:
    """Build and reset plant, sensors, base motion, reference, controller, faults."""
    first = 0 if members is None else int(members[0])
    plant_params = PlantParams.from_params(scenario.plant)
    timing: TimingParams = plant_params.timing
    dt = timing.dt_s
    n_steps = round(scenario.duration_s / dt)
    seed = scenario.seed

    plant = GimbalPlant(plant_params, n_batch, perturbation)
    gyro = RateGyro(GyroParams.from_params(scenario.plant), n_batch, dt, seed, members)
    encoder = Encoder(EncoderParams.from_params(scenario.plant), n_batch, seed, members)
    profile = make_profile(scenario.swing_table, first_member=first)
    reference = make_reference(scenario.swing_table)
    controller = make_controller(scenario.controller, n_batch)
    torque_limit = MotorParams.from_params(scenario.controller).torque_limit_nm
    supervisor = None
    if any(k.startswith("safety.") for k in scenario.controller):
        if SafetySupervisor.enabled_in(scenario.controller):
            supervisor = SafetySupervisor.from_params(controller, scenario.controller)
    faults = make_fault_injector(scenario.plant, n_batch, dt, seed, members)
    # One member's samples serve all when the motion is the same for every member and
    # the compiled loop (which indexes them so) runs.
    shared = (
        share_base
        and faults is None
        and supervisor is None
        and type(profile) in _SHARED_MOTION_PROFILES
    )
    base: BaseSeries = profile.samples(n_steps + 1, dt, 1 if shared else n_batch)

    los0 = np.tile(scenario.initial_los_rad, (n_batch, 1))
    base0 = base[0]
    if shared:
        base0 = BaseSample(
            base0.t_s,
            np.repeat(base0.quat_gb_xyzw, n_batch, axis=0),
            np.repeat(base0.omega_b_rad_s, n_batch, axis=0),
            np.repeat(base0.specific_force_b_m_s2, n_batch, axis=0),
        )
    q0 = joint_angles_for_los(base0.quat_gb_xyzw, los0)
    truth = plant.reset(q0, None, base0)
    encoder_k = encoder.sample(truth.joint_angles_rad)
    # The controller starts from what it can know: the scenario's initial LOS (the target
    # miss distance) and its first encoder reading.
    ctrl = controller if supervisor is None else supervisor
    ctrl.reset(los0, encoder_k)
    t_rec = np.array([step_time_s(k, dt) for k in range(n_steps)])
    # The reference is open loop: evaluate it once for the whole run (Horner's scheme, so
    # each element is bit-identical to a per-step evaluation, as the swing-table node does).
    ref_all = reference.evaluate(t_rec)
    return _Setup(
        n_batch=n_batch,
        n_steps=n_steps,
        dt=dt,
        decimation=timing.encoder_decimation,
        plant=plant,
        gyro=gyro,
        encoder=encoder,
        base=base,
        controller=controller,
        ctrl=ctrl,
        supervisor=supervisor,
        faults=faults,
        torque_limit=float(torque_limit),
        truth=truth,
        encoder_k=encoder_k,
        t_rec=t_rec,
        ref_all=ref_all,
    )


#: The step-by-step loop reports progress every this many steps.
_PROGRESS_EVERY_STEPS = 500


def _run_steps(scenario: Scenario, s: _Setup, progress: ProgressFn | None = None) -> SimResult:
    """The step-by-step loop (the calls the ROS lock-step graph makes, in its order)."""
    n_batch, n_steps, decimation = s.n_batch, s.n_steps, s.decimation
    plant, gyro, encoder, base, ctrl = s.plant, s.gyro, s.encoder, s.base, s.ctrl
    supervisor, faults, truth, ref_all = s.supervisor, s.faults, s.truth, s.ref_all
    encoder_k = s.encoder_k
    pert0 = plant.perturbation
    safety_rec = None if supervisor is None else np.empty((n_steps, n_batch), dtype=np.int8)

    # Recorded time-major (one contiguous block per step), returned member-major.
    shape2 = (n_steps, n_batch, 2)
    rec = {name: np.empty(shape2) for name in _REC_NAMES}
    gyro_rec = np.empty((n_steps, n_batch, 3))
    signals = {name: np.empty(shape2) for name in SIGNAL_NAMES}

    for k in range(n_steps):
        if progress is not None and k and k % _PROGRESS_EVERY_STEPS == 0:
            progress(n_batch * _PROGRESS_EVERY_STEPS)
        t_k = float(s.t_rec[k])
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
        if faults is not None and supervisor is not None:
            # a controller behind its samples knows it (the node: its arrival clock)
            lag_s = faults.controller_lag_s(t_k)
            supervisor.set_lag(lag_s, lag_s > 0.0)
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
        t_s=s.t_rec,
        gyro_rad_s=_member_major(gyro_rec),
        base_rate_rad_s=np.moveaxis(base.omega_b_rad_s[:n_steps], 0, 1).copy(),
        torque_limit_nm=s.torque_limit,
        signals={name: _member_major(v) for name, v in signals.items()},
        safety_state=None if safety_rec is None else np.ascontiguousarray(safety_rec.T),
        **{name: _member_major(v) for name, v in rec.items()},
    )


_REC_NAMES: tuple[str, ...] = (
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


def _valid_inputs(base: BaseSeries, ref_all: ReferenceSample) -> bool:
    """The base samples and reference pass the checks the step loop makes at every step."""
    for arr in (base.quat_gb_xyzw, base.omega_b_rad_s, base.specific_force_b_m_s2, *ref_all):
        if not np.isfinite(arr).all():
            return False
    quat = base.quat_gb_xyzw
    return bool(np.all(np.einsum("knj,knj->kn", quat, quat) >= 1e-24))


def compiled_loop_threads(n_batch: int) -> int:
    """Threads the compiled loop of :func:`simulate` uses for ``n_batch`` members.

    One per ``MIN_MEMBERS_PER_THREAD`` members, at most one per core this process may
    run on; they share ``RANGES_PER_THREAD`` contiguous member ranges each.
    """
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, min(cores or 1, n_batch // MIN_MEMBERS_PER_THREAD))


def _run_compiled(
    scenario: Scenario, s: _Setup, progress: ProgressFn | None = None
) -> SimResult | None:
    """The run in :func:`isp_core._loop_kernel.closed_loop_kernel` calls; None if it stopped
    at an input the step loop refuses."""
    n, n_steps, dec = s.n_batch, s.n_steps, s.decimation
    if not _valid_inputs(s.base, s.ref_all):
        return None
    ppar, pmem, pstate, truth, flags = s.plant.kernel_arrays()
    cpar, cstate = s.controller.kernel_arrays()
    due = np.array([encoder_due(k, dec) for k in range(n_steps)], dtype=np.bool_)
    step_dt, enc_mode, enc_dt = s.controller.kernel_schedule(s.t_rec, due)
    gscale, gbias, gdrift, gpar = s.gyro.kernel_arrays()
    gideal = bool(s.gyro.params.ideal)
    eparams = s.encoder.params
    eideal = bool(eparams.ideal)
    edraws = not eideal and eparams.noise_sigma_rad > 0.0
    enc_last = np.array(s.encoder_k, dtype=np.float64)
    base = s.base
    bquat, bomega, bforce = (
        np.ascontiguousarray(a, dtype=np.float64)
        for a in (base.quat_gb_xyzw, base.omega_b_rad_s, base.specific_force_b_m_s2)
    )
    ref = [np.ascontiguousarray(a, dtype=np.float64) for a in s.ref_all]

    # Noise: the steps are cut into chunks within which no noise block runs out; a block
    # is refilled (per member, so per thread) at the start of the chunk that needs it.
    gyro_noise = _NoiseStream(s.gyro.noise, 6, n, 0 if gideal else CHUNK_STEPS)
    enc_noise = _NoiseStream(s.encoder.noise, 2, n, s.encoder.noise.block_steps if edraws else 0)
    chunks: list[tuple[int, int, _NoiseBlock, _NoiseBlock]] = []
    k0 = 0
    while k0 < n_steps:
        first_enc = -(-max(k0, 1) // dec) * dec  # first sampling step >= k0 (k = 0: reset)
        g = gyro_noise.block(True)
        e = enc_noise.block(first_enc < n_steps)
        k1 = n_steps
        if g.active:
            k1 = min(k1, k0 + g.left)
        if e.active:
            k1 = min(k1, first_enc + e.left * dec)
        chunks.append((k0, k1, g, e))
        gyro_noise.consume(k1 - k0)
        enc_noise.consume((k1 - 1 - first_enc) // dec + 1 if first_enc < k1 else 0)
        k0 = k1

    shape2 = (n, n_steps, 2)
    rec = {name: np.empty(shape2) for name in _REC_NAMES if name not in _REC_CONTROL}
    rec_gyro = np.empty((n, n_steps, 3))
    rec_ctl = np.empty((_cl.O_SIZE, n, n_steps, 2))
    rec_base = np.empty((n, n_steps, 3))
    cout = np.empty((_cl.O_SIZE, n, 2))
    kernel = _lk.closed_loop_kernel
    plant = _lk.PlantArrays(ppar, pmem, pstate, truth, flags)
    base_arrays = _lk.BaseArrays(bquat, bomega, bforce)
    ctl = _lk.ControlArrays(cpar, cstate, cout, step_dt, enc_mode, enc_dt, *ref)
    records = _lk.Records(
        rec["joint_angle_rad"], rec["joint_rate_rad_s"], rec["los_angle_rad"],
        rec["los_rate_rad_s"], rec["torque_applied_nm"], rec["friction_torque_nm"],
        rec["imbalance_torque_nm"], rec_gyro, rec_ctl,
    )  # fmt: skip
    omega = np.moveaxis(bomega[:n_steps], 0, 1)  # (Nb, T, 3)

    stop = threading.Event()

    def run(lo: int, hi: int) -> int:
        # the open-loop records first (numpy releases the GIL for these copies)
        rec["reference_rad"][lo:hi] = ref[0]
        rec["reference_rate_rad_s"][lo:hi] = ref[1]
        rec_base[lo:hi] = omega if omega.shape[0] == 1 else omega[lo:hi]
        for k0, k1, g, e in chunks:
            if stop.is_set():
                return -1
            g.fill(lo, hi)
            e.fill(lo, hi)
            gyro = _lk.GyroArrays(gpar, gscale, gbias, gdrift, g.buf, g.pos, gideal)
            enc = _lk.EncoderArrays(
                s.encoder.offset_rad, eparams.lsb_rad, eparams.noise_sigma_rad, e.buf, e.pos,
                eideal, enc_last,
            )  # fmt: skip
            status: int = kernel(plant, base_arrays, ctl, gyro, enc, records, dec, lo, hi, k0, k1)
            if status:
                return status
            if progress is not None:
                progress((hi - lo) * (k1 - k0))
        return 0

    n_threads = compiled_loop_threads(n)
    if n_threads == 1:
        statuses = [run(0, n)]
    else:
        n_ranges = min(n, n_threads * RANGES_PER_THREAD)
        edges = [n * j // n_ranges for j in range(n_ranges + 1)]
        with ThreadPoolExecutor(n_threads) as pool:
            futures = [pool.submit(run, lo, hi) for lo, hi in itertools.pairwise(edges)]
            try:
                statuses = [f.result() for f in futures]
            except BaseException:
                stop.set()  # e.g. KeyboardInterrupt: the workers stop at their next chunk
                raise
    if any(statuses):
        return None

    return SimResult(
        controller=str(scenario.controller["type"]),
        scenario=scenario.name,
        t_s=s.t_rec,
        gyro_rad_s=rec_gyro,
        base_rate_rad_s=rec_base,
        torque_limit_nm=s.torque_limit,
        signals={name: rec_ctl[_cl.O_Z1 + j] for j, name in enumerate(SIGNAL_NAMES)},
        safety_state=None,
        torque_cmd_nm=rec_ctl[_cl.O_TC],
        torque_sent_nm=rec_ctl[_cl.O_TU],
        **rec,
    )


@dataclass(frozen=True)
class _NoiseBlock:
    """The noise block one chunk of the compiled loop reads (see :class:`_NoiseStream`)."""

    source: _BlockNoise
    buf: FloatArray  # (N, B, width)
    pos: int  # index of the chunk's first draw
    left: int  # draws left in the block from pos
    refill: bool  # draw the block first (each thread its members)
    active: bool  # the chunk draws from this stream

    def fill(self, lo: int, hi: int) -> None:
        """Draw the block for members ``lo .. hi-1`` if this chunk starts a new one."""
        if self.refill:
            self.source.fill_rows(self.buf, lo, hi)


class _NoiseStream:
    """Chunk planning of one sensor's noise stream for the compiled loop.

    Continues the sensor's current block, then refills blocks of ``refill_len`` draws
    into one buffer: the numbers are the sensor's own (its stream does not depend on
    the block length), in less memory than its own blocks at large N.
    ``refill_len = 0``: the stream is not drawn from.
    """

    def __init__(self, source: _BlockNoise, width: int, n: int, refill_len: int) -> None:
        self.source = source
        self.buf, self.pos = source.position()
        self.size = self.buf.shape[1]
        self.refill_len = refill_len
        self._refill_buf = np.empty((n, refill_len, width)) if refill_len else self.buf

    def block(self, needed: bool) -> _NoiseBlock:
        """The block of the next chunk (``needed``: it will draw, if the stream is on)."""
        active = needed and self.refill_len > 0
        refill = active and self.pos >= self.size
        if refill:
            self.buf, self.pos, self.size = self._refill_buf, 0, self.refill_len
        return _NoiseBlock(self.source, self.buf, self.pos, self.size - self.pos, refill, active)

    def consume(self, draws: int) -> None:
        """The chunk took ``draws`` draws (ignored when the stream is off)."""
        if self.refill_len:
            self.pos += draws


#: Fields the compiled loop records in ``rec_ctl`` (the controller's output block).
_REC_CONTROL: tuple[str, ...] = ("torque_cmd_nm", "torque_sent_nm")


def _member_major(time_major: FloatArray) -> FloatArray:
    """(T, N, ...) recording -> (N, T, ...) view (no copy: a strided transpose of a large
    Monte Carlo batch would cost as much as the simulation itself)."""
    return np.moveaxis(time_major, 0, 1)
