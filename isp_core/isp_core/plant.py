"""The gimbal plant: rigid-body dynamics, drive, friction and imbalance, stepped by RK4.

One control period ``dt = 1 / timing.control_rate_hz`` is integrated with
``timing.substeps`` fixed RK4 sub-steps (``docs/DESIGN.md``, control step 3):

* torque command held over the period; the drive limit (torque and voltage
  against back-EMF) is re-evaluated at every RK4 stage from the stage's joint rate
  (``plant.integration.drive_limit_per_stage``; false: once per sub-step);
* base rate linear between samples ``k`` and ``k+1``, its derivative constant,
  specific force (and the centripetal/tangential correction to the pivot) of
  sample ``k`` held;
* stick/slip decided once per sub-step from the sub-step start state and kept for
  its four stages: a stuck joint has its rate zeroed and its acceleration
  constrained to 0 (the other joint still moves, the 2x2 system is solved with
  the constraint); a joint breaking away gets ``M_s`` opposing the drive; a
  sliding joint gets the Stribeck curve with the direction of motion of the
  sub-step start (smooth stages; a reversal inside a sub-step is caught at the
  next sub-step start, where the joint may stick);
* mechanical stops (``plant.travel_limits.*``, :class:`TravelLimits`): beyond a stop
  angle a one-sided spring-damper acts (:func:`stop_torque`, evaluated at every RK4
  stage, never pulling the joint into the stop); at every sub-step start a joint at
  or beyond a stop has the drive command that pushes further in cut to zero
  (:func:`isp_core.motor.cut_at_stop`, flag ``PlantTruth.at_stop``). The azimuth
  has no stops by default (continuous slip ring, ``azimuth_continuous``).

Everything is batched over N members; the per-member parameter perturbation
(``plant.perturbation.*``) makes the plant differ from the nominal ``gimbal.*``
model the controllers use.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _plant_kernel as _kern
from . import dynamics, friction, imbalance, kinematics, motor
from .config import ConfigError, ParamSpec, validate_params
from .dynamics import GimbalInertia
from .friction import FrictionParams
from .imbalance import ImbalanceParams
from .motor import MotorParams
from .timing import TIMING_PARAM_SPECS, TimingParams

__all__ = [
    "BACKENDS",
    "OWN_PARAM_SPECS",
    "PARAM_SPECS",
    "TIMING_PARAM_SPECS",
    "TRAVEL_PARAM_SPECS",
    "Backend",
    "BaseMotionLike",
    "GimbalPlant",
    "Perturbation",
    "PlantParams",
    "PlantTruth",
    "TimingParams",
    "TravelLimits",
    "level_base",
    "stop_state",
    "stop_torque",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: ``"kernel"``: compiled per-period step (:mod:`isp_core._plant_kernel`, the default);
#: ``"numpy"``: the vectorised reference implementation (slow; for equivalence tests).
Backend = Literal["kernel", "numpy"]
BACKENDS: tuple[Backend, ...] = ("kernel", "numpy")


#: The plant's own parameters (``config/plant.yaml``, section ``isp_plant``).
OWN_PARAM_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("plant.friction.enabled", "bool", "joint friction on (false: frictionless joints)"),
    ParamSpec(
        "plant.integration.drive_limit_per_stage",
        "bool",
        "re-evaluate the drive limit at every RK4 stage (false: once per sub-step)",
    ),
    ParamSpec(
        "plant.initial_joint_rates_rad_s",
        "double_array",
        "joint rates [elevation, azimuth] at reset [rad/s]",
        -100.0,
        100.0,
        length=2,
    ),
    ParamSpec(
        "plant.perturbation.inertia_factor",
        "double",
        "plant/nominal factor on both inertia tensors [-] (Monte Carlo: 0.8..1.2)",
        0.1,
        10.0,
    ),
    ParamSpec(
        "plant.perturbation.friction_factor",
        "double",
        "plant/nominal factor on M_c, M_s, sigma [-] (Monte Carlo: 0.5..2)",
        0.0,
        10.0,
    ),
    ParamSpec(
        "plant.perturbation.imbalance_factor",
        "double",
        "plant/nominal factor on both CG offsets [-] (Monte Carlo: 0..2)",
        0.0,
        10.0,
    ),
)

#: Mechanical stops (``config/plant.yaml``, section ``isp_plant``), ``docs/SAFETY.md``.
TRAVEL_PARAM_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "plant.travel_limits.enabled",
        "bool",
        "mechanical stops modelled (false: unlimited joints, no stop torque, no cut-off)",
        read_only=True,
    ),
    ParamSpec(
        "plant.travel_limits.azimuth_continuous",
        "bool",
        "azimuth turns without stops (continuous slip ring); its min/max are then unused",
        read_only=True,
    ),
    ParamSpec(
        "plant.travel_limits.min_rad",
        "double_array",
        "lower stop angle per joint [elevation, azimuth] [rad]",
        -1.0e4,
        1.0e4,
        read_only=True,
        length=2,
    ),
    ParamSpec(
        "plant.travel_limits.max_rad",
        "double_array",
        "upper stop angle per joint [elevation, azimuth] [rad]",
        -1.0e4,
        1.0e4,
        read_only=True,
        length=2,
    ),
    ParamSpec(
        "plant.travel_limits.stiffness_nm_rad",
        "double_array",
        "stop contact stiffness per joint [N m/rad] (RK4 needs sqrt(k/J) * dt/substeps < ~2)",
        0.0,
        1.0e7,
        read_only=True,
        length=2,
    ),
    ParamSpec(
        "plant.travel_limits.damping_nm_s_rad",
        "double_array",
        "stop contact damping per joint [N m s/rad] (one-sided: the stop never pulls)",
        0.0,
        1.0e5,
        read_only=True,
        length=2,
    ),
)

#: Every parameter :meth:`PlantParams.from_params` reads (the plant node declares these).
PARAM_SPECS: tuple[ParamSpec, ...] = (
    dynamics.PARAM_SPECS
    + friction.PARAM_SPECS
    + motor.PARAM_SPECS
    + TIMING_PARAM_SPECS
    + imbalance.PARAM_SPECS
    + OWN_PARAM_SPECS
    + TRAVEL_PARAM_SPECS
)


class BaseMotionLike(Protocol):
    """What the plant needs of a base-motion sample (``isp_core.disturbances.BaseSample``)."""

    @property
    def t_s(self) -> float: ...

    @property
    def quat_gb_xyzw(self) -> FloatArray: ...

    @property
    def omega_b_rad_s(self) -> FloatArray: ...

    @property
    def specific_force_b_m_s2(self) -> FloatArray: ...


@dataclass(frozen=True)
class _LevelBase:
    t_s: float
    quat_gb_xyzw: FloatArray
    omega_b_rad_s: FloatArray
    specific_force_b_m_s2: FloatArray


def level_base(n_batch: int, t_s: float = 0.0, gravity_m_s2: float = 9.80665) -> BaseMotionLike:
    """A base at rest and level (identity attitude, ``f = [0, 0, g]``), for tests and reset.

    ``gravity_m_s2`` is the standard gravity of ``docs/DESIGN.md`` (a physical
    constant, not configuration).
    """
    quat = np.zeros((n_batch, 4))
    quat[:, 3] = 1.0
    f = np.zeros((n_batch, 3))
    f[:, 2] = gravity_m_s2
    return _LevelBase(float(t_s), quat, np.zeros((n_batch, 3)), f)


@dataclass(frozen=True)
class TravelLimits:
    """Mechanical stops of both joints (``plant.travel_limits.*``).

    Attributes
    ----------
    enabled : bool
    azimuth_continuous : bool
        No azimuth stop (slip ring).
    min_rad, max_rad : ndarray, shape (2,)
        Stop angles ``[elevation, azimuth]`` [rad].
    stiffness_nm_rad, damping_nm_s_rad : ndarray, shape (2,)
        Contact spring [N m/rad] and damper [N m s/rad] per joint.
    """

    enabled: bool
    azimuth_continuous: bool
    min_rad: FloatArray
    max_rad: FloatArray
    stiffness_nm_rad: FloatArray
    damping_nm_s_rad: FloatArray

    @property
    def active(self) -> BoolArray:
        """Which joints have stops, shape (2,)."""
        return np.array([self.enabled, self.enabled and not self.azimuth_continuous])

    @classmethod
    def from_params(cls, flat: Mapping[str, Any]) -> TravelLimits:
        """Build from ``plant.travel_limits.*``; min must lie below max on a limited joint.

        Raises
        ------
        ConfigError
            Missing, unknown or invalid parameter, or ``min_rad >= max_rad``.
        """
        own = {k: v for k, v in flat.items() if k.startswith("plant.travel_limits.")}
        p = validate_params(own, TRAVEL_PARAM_SPECS)
        pre = "plant.travel_limits."
        out = cls(
            enabled=p[pre + "enabled"],
            azimuth_continuous=p[pre + "azimuth_continuous"],
            min_rad=np.array(p[pre + "min_rad"]),
            max_rad=np.array(p[pre + "max_rad"]),
            stiffness_nm_rad=np.array(p[pre + "stiffness_nm_rad"]),
            damping_nm_s_rad=np.array(p[pre + "damping_nm_s_rad"]),
        )
        for j, name in enumerate(("elevation", "azimuth")):
            if out.active[j] and not out.min_rad[j] < out.max_rad[j]:
                raise ConfigError(
                    f"plant.travel_limits.min_rad: {name} stop {out.min_rad[j]} must be below "
                    f"plant.travel_limits.max_rad {out.max_rad[j]}"
                )
        return out


def stop_state(limits: TravelLimits, joint_angles_rad: ArrayLike) -> tuple[BoolArray, BoolArray]:
    """``(at_upper, at_lower)``, each (N, 2): the joint is at or beyond an active stop."""
    q = np.asarray(joint_angles_rad, dtype=np.float64)
    act = limits.active
    return act & (q >= limits.max_rad), act & (q <= limits.min_rad)


def stop_torque(
    limits: TravelLimits, joint_angles_rad: ArrayLike, joint_rates_rad_s: ArrayLike
) -> FloatArray:
    """Torque of the mechanical stops on each joint [N m], shape (N, 2).

    Beyond a stop (penetration ``d = q - q_max > 0`` or ``q - q_min < 0``) a spring-damper
    ``-k d - c qd`` acts, limited to push the joint out only (``<= 0`` at the upper,
    ``>= 0`` at the lower stop) so that a joint leaving the stop is never held back.
    Zero inside the travel and on joints without stops.
    """
    q = np.asarray(joint_angles_rad, dtype=np.float64)
    qd = np.asarray(joint_rates_rad_s, dtype=np.float64)
    k, c = limits.stiffness_nm_rad, limits.damping_nm_s_rad
    act = limits.active
    upper = np.minimum(-k * (q - limits.max_rad) - c * qd, 0.0)
    lower = np.maximum(-k * (q - limits.min_rad) - c * qd, 0.0)
    return np.where(
        act & (q > limits.max_rad), upper, np.where(act & (q < limits.min_rad), lower, 0.0)
    )


class Perturbation(NamedTuple):
    """Per-member plant/nominal factors, each (N,) [-]."""

    inertia_factor: FloatArray
    friction_factor: FloatArray
    imbalance_factor: FloatArray


@dataclass(frozen=True)
class PlantParams:
    """Everything the plant needs, built from the merged flat parameters.

    Attributes
    ----------
    inertia : GimbalInertia
        Nominal tensors (``gimbal.*``).
    friction : FrictionParams
        Nominal friction (``friction.*``).
    motor : MotorParams
        Motor and drive (``motor.*``).
    imbalance : ImbalanceParams
        ``plant.imbalance.*``.
    timing : TimingParams
        ``timing.*``.
    friction_enabled : bool
    drive_limit_per_stage : bool
    initial_joint_rates_rad_s : ndarray, shape (2,)
    inertia_factor, friction_factor, imbalance_factor : float
        Default perturbation factors (every member).
    travel_limits : TravelLimits
        Mechanical stops (``plant.travel_limits.*``).
    """

    inertia: GimbalInertia
    friction: FrictionParams
    motor: MotorParams
    imbalance: ImbalanceParams
    timing: TimingParams
    friction_enabled: bool
    drive_limit_per_stage: bool
    initial_joint_rates_rad_s: FloatArray
    inertia_factor: float
    friction_factor: float
    imbalance_factor: float
    travel_limits: TravelLimits

    @classmethod
    def from_params(cls, flat: Mapping[str, Any]) -> PlantParams:
        """Build from ``load_node_params("isp_plant")`` (other owners' names are ignored).

        Raises
        ------
        ConfigError
            Any missing, unknown (within ``gimbal.``, ``friction.``, ``motor.``,
            ``timing.``, ``plant.``) or invalid parameter.
        """
        own = {k: v for k, v in flat.items() if k.startswith("plant.")}
        p = validate_params(
            own,
            OWN_PARAM_SPECS + imbalance.PARAM_SPECS,
            allow_unknown_prefixes=("plant.travel_limits.",),
        )
        return cls(
            inertia=GimbalInertia.from_params(flat),
            friction=FrictionParams.from_params(flat),
            motor=MotorParams.from_params(flat),
            imbalance=ImbalanceParams.from_params(flat),
            timing=TimingParams.from_params(flat),
            friction_enabled=p["plant.friction.enabled"],
            drive_limit_per_stage=p["plant.integration.drive_limit_per_stage"],
            initial_joint_rates_rad_s=np.array(p["plant.initial_joint_rates_rad_s"]),
            inertia_factor=p["plant.perturbation.inertia_factor"],
            friction_factor=p["plant.perturbation.friction_factor"],
            imbalance_factor=p["plant.perturbation.imbalance_factor"],
            travel_limits=TravelLimits.from_params(flat),
        )

    def perturbation(self, n_batch: int) -> Perturbation:
        """The configured factors for every one of ``n_batch`` members."""
        return Perturbation(
            np.full(n_batch, self.inertia_factor),
            np.full(n_batch, self.friction_factor),
            np.full(n_batch, self.imbalance_factor),
        )


@dataclass(frozen=True)
class PlantTruth:
    """Ground truth at ``t_s`` (torques: averages over the period that ended at ``t_s``).

    Attributes
    ----------
    t_s : float
    joint_angles_rad, joint_rates_rad_s : ndarray, shape (N, 2)
        ``[theta_p, theta_a]`` and their (relative) rates.
    omega_p_rad_s : ndarray, shape (N, 3)
        Inner-gimbal inertial rate in P (what an ideal gyro reads).
    los_angles_rad : ndarray, shape (N, 2)
        LOS ``[elevation, azimuth]`` in G.
    los_rates_rad_s : ndarray, shape (N, 2)
        Their time derivatives.
    applied_torque_nm : ndarray, shape (N, 2)
        Motor torque after the drive limits (RK4-weighted mean over the period).
    friction_torque_nm : ndarray, shape (N, 2)
        Friction torque acting on each joint (mean over the period).
    imbalance_torque_nm : ndarray, shape (N, 2)
        Mass-imbalance torque on each joint axis (mean over the period).
    saturated : ndarray of bool, shape (N, 2)
        A drive limit (torque or voltage) was active at a sub-step start in the period.
    voltage_limited : ndarray of bool, shape (N, 2)
        The voltage limit was the active one at a sub-step start in the period.
    stuck : ndarray of bool, shape (N, 2)
        The joint was stuck (stiction) in the last sub-step.
    at_stop : ndarray of bool, shape (N, 2)
        The joint was at or beyond a mechanical stop at a sub-step start in the period
        (the drive then cut any torque pushing further in).
    """

    t_s: float
    joint_angles_rad: FloatArray
    joint_rates_rad_s: FloatArray
    omega_p_rad_s: FloatArray
    los_angles_rad: FloatArray
    los_rates_rad_s: FloatArray
    applied_torque_nm: FloatArray
    friction_torque_nm: FloatArray
    imbalance_torque_nm: FloatArray
    saturated: BoolArray
    voltage_limited: BoolArray
    stuck: BoolArray
    at_stop: BoolArray


def _check_base(name: str, base: BaseMotionLike, n: int) -> None:
    for attr, width in (("quat_gb_xyzw", 4), ("omega_b_rad_s", 3), ("specific_force_b_m_s2", 3)):
        arr = np.asarray(getattr(base, attr))
        if arr.shape != (n, width):
            raise ValueError(f"{name}.{attr}: expected shape ({n}, {width}), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name}.{attr}: must be finite")
    quat = np.asarray(base.quat_gb_xyzw, dtype=np.float64)
    if np.any(np.sum(quat * quat, axis=1) < 1e-24):
        raise ValueError(f"{name}.quat_gb_xyzw: quaternion norm is zero")


def _base_arrays(
    name: str, base: BaseMotionLike, n: int
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The three arrays of a base sample as C-contiguous float64, shapes checked.

    (Finiteness is checked inside the kernel, which is cheaper than numpy at N = 1.)
    """
    quat = np.ascontiguousarray(base.quat_gb_xyzw, dtype=np.float64)
    omega = np.ascontiguousarray(base.omega_b_rad_s, dtype=np.float64)
    force = np.ascontiguousarray(base.specific_force_b_m_s2, dtype=np.float64)
    if quat.shape != (n, 4) or omega.shape != (n, 3) or force.shape != (n, 3):
        _check_base(name, base, n)  # raises with the field's name
    return quat, omega, force


def _cols(start: int, width: int) -> tuple[slice, slice]:
    return (slice(None), slice(start, start + width))


# column slices of the kernel's output buffers, one PlantTruth field each
_S_Q = _cols(_kern.O_Q, 2)
_S_QD = _cols(_kern.O_QD, 2)
_S_WP = _cols(_kern.O_WP, 3)
_S_LOS = _cols(_kern.O_LOS, 2)
_S_LOS_D = _cols(_kern.O_LOS_D, 2)
_S_TM = _cols(_kern.O_TM, 2)
_S_TF = _cols(_kern.O_TF, 2)
_S_TI = _cols(_kern.O_TI, 2)
_S_SAT = _cols(_kern.B_SAT, 2)
_S_VLIM = _cols(_kern.B_VLIM, 2)
_S_STUCK = _cols(_kern.B_STUCK, 2)
_S_AT_STOP = _cols(_kern.B_AT_STOP, 2)


class _Ctx(NamedTuple):
    """What the RK4 stages of one sub-step hold fixed."""

    w0: FloatArray
    dwb: tuple[FloatArray, FloatArray, FloatArray]
    f_piv: FloatArray
    cmd: FloatArray
    held_motor: FloatArray | None
    stuck: BoolArray
    fs: FloatArray
    free: FloatArray
    brk: BoolArray
    f_brk: FloatArray
    slide_sign: FloatArray
    sat: BoolArray
    vlim: BoolArray


class GimbalPlant:
    """Batched two-axis gimbal plant (``N`` independent members).

    Parameters
    ----------
    params : PlantParams
    n_batch : int
        Number of members N.
    perturbation : Perturbation, optional
        Per-member factors; default ``params.perturbation(n_batch)``.
    backend : {"kernel", "numpy"}, keyword-only
        ``"kernel"`` (default): the compiled step of :mod:`isp_core._plant_kernel`
        (one loop over the members, scalar math; ~100x faster at N = 1).
        ``"numpy"``: the vectorised reference implementation built from
        :mod:`isp_core.dynamics`, :mod:`isp_core.friction`, :mod:`isp_core.motor`,
        :mod:`isp_core.imbalance` and :mod:`isp_core.kinematics` (what
        ``docs/MODEL.md`` derives); both give the same truth to rounding.

    Notes
    -----
    With the kernel backend the arrays of a :class:`PlantTruth` are read-only views
    into one buffer per step (C-contiguous only for N = 1).
    """

    def __init__(
        self,
        params: PlantParams,
        n_batch: int,
        perturbation: Perturbation | None = None,
        *,
        backend: Backend = "kernel",
    ) -> None:
        if n_batch < 1:
            raise ValueError(f"n_batch must be >= 1, got {n_batch}")
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        self.params = params
        self.n_batch = n_batch
        self.backend: Backend = backend
        pert = perturbation if perturbation is not None else params.perturbation(n_batch)
        self._apply_perturbation(pert)
        mot = params.motor
        self._v_torque = mot.voltage_torque_nm
        self._emf_torque = mot.torque_constant_nm_a * mot.back_emf_v_s_rad / mot.resistance_ohm
        self._par = self._kernel_params()
        self._mem = self._kernel_members()
        # state: q, qd, previous sub-step start rate, winding current (see _plant_kernel)
        self._x = np.zeros((n_batch, _kern.X_SIZE))
        self._t = 0.0
        self._truth: PlantTruth | None = None
        # the kernel's output buffers behind the last truth (kernel backend)
        self._out: FloatArray = np.zeros((n_batch, _kern.O_SIZE))
        self._flags: BoolArray = np.zeros((n_batch, _kern.B_SIZE), dtype=np.bool_)

    def _apply_perturbation(self, pert: Perturbation) -> None:
        n_batch = self.n_batch
        for name, arr in zip(Perturbation._fields, pert, strict=True):
            if np.shape(arr) != (n_batch,):
                raise ValueError(f"perturbation.{name}: expected shape ({n_batch},)")
        imb_factor = np.asarray(pert.imbalance_factor, dtype=np.float64)
        if not np.all(np.isfinite(imb_factor)) or np.any(imb_factor < 0.0):
            raise ValueError("imbalance factor must be finite and >= 0")
        inertia = self.params.inertia.batch(n_batch, pert.inertia_factor)
        fric = self.params.friction.batch(n_batch, pert.friction_factor)
        self.perturbation = pert
        self.inertia = inertia
        self._k = dynamics._components(inertia)
        self.friction = fric
        self._imb_factor = imb_factor

    def set_perturbation(self, perturbation: Perturbation) -> None:
        """Change the per-member plant factors from the next :meth:`step` on (state kept).

        Used by :mod:`isp_core.faults` for plant-parameter drift during a run.

        Raises
        ------
        ValueError
            Mis-shaped or invalid factors (the plant is then unchanged).
        """
        self._apply_perturbation(perturbation)
        self._mem = self._kernel_members()

    def _kernel_params(self) -> FloatArray:
        p = self.params
        mot, imb = p.motor, p.imbalance
        par = np.zeros(_kern.P_SIZE)
        par[_kern.P_DT] = p.timing.dt_s
        par[_kern.P_SUBSTEPS] = p.timing.substeps
        par[_kern.P_FRICTION_ON] = float(p.friction_enabled)
        par[_kern.P_IMBALANCE_ON] = float(imb.enabled)
        par[_kern.P_PER_STAGE] = float(p.drive_limit_per_stage)
        par[_kern.P_USE_L] = float(mot.inductance_h > 0.0)
        par[_kern.P_BAND] = p.friction.stick_band_rad_s
        par[_kern.P_KT] = mot.torque_constant_nm_a
        par[_kern.P_KB] = mot.back_emf_v_s_rad
        par[_kern.P_V] = mot.peak_voltage_v
        par[_kern.P_R] = mot.resistance_ohm
        par[_kern.P_L] = mot.inductance_h
        par[_kern.P_TLIM] = mot.torque_limit_nm
        par[_kern.P_VTORQ] = self._v_torque
        par[_kern.P_EMFTORQ] = self._emf_torque
        par[_kern.P_M_IN] = imb.inner_mass_kg
        par[_kern.P_M_OUT] = imb.outer_mass_kg
        par[_kern.P_RP : _kern.P_RP + 3] = imb.inner_cg_offset_m
        par[_kern.P_RA : _kern.P_RA + 3] = imb.outer_cg_offset_m
        par[_kern.P_RHO : _kern.P_RHO + 3] = imb.pivot_offset_b_m
        tl = p.travel_limits
        act = tl.active
        par[_kern.P_TL_ON] = float(act.any())
        par[_kern.P_TL_ACT : _kern.P_TL_ACT + 2] = act
        par[_kern.P_TL_MIN : _kern.P_TL_MIN + 2] = tl.min_rad
        par[_kern.P_TL_MAX : _kern.P_TL_MAX + 2] = tl.max_rad
        par[_kern.P_TL_K : _kern.P_TL_K + 2] = tl.stiffness_nm_rad
        par[_kern.P_TL_C : _kern.P_TL_C + 2] = tl.damping_nm_s_rad
        return par

    def _kernel_members(self) -> FloatArray:
        fr = self.friction
        mem = np.empty((self.n_batch, _kern.M_SIZE))
        mem[:, _kern.M_IXX : _kern.M_OYZ + 1] = np.stack(self._k, axis=1)
        mem[:, _kern.M_MC] = fr.coulomb_nm[:, 0]
        mem[:, _kern.M_MS] = fr.static_nm[:, 0]
        mem[:, _kern.M_SIGMA] = fr.viscous_nm_s_rad[:, 0]
        mem[:, _kern.M_WS] = fr.stribeck_velocity_rad_s[:, 0]
        mem[:, _kern.M_IMB] = self._imb_factor
        return mem

    # ------------------------------------------------------------------ state
    @property
    def truth(self) -> PlantTruth:
        """Ground truth at the current time (after :meth:`reset` or :meth:`step`)."""
        if self._truth is None:
            raise RuntimeError("GimbalPlant: call reset() before reading truth")
        return self._truth

    def reset(
        self,
        joint_angles_rad: ArrayLike,
        joint_rates_rad_s: ArrayLike | None = None,
        base: BaseMotionLike | None = None,
    ) -> PlantTruth:
        """Set the state at ``base.t_s`` (default: level base at rest, t = 0).

        Parameters
        ----------
        joint_angles_rad : array_like, shape (N, 2)
            Initial joint angles (see :func:`kinematics.joint_angles_for_los`).
        joint_rates_rad_s : array_like, shape (N, 2), optional
            Default: ``plant.initial_joint_rates_rad_s`` for every member.
        base : BaseMotionLike, optional
            Base sample at the initial time (attitude and rate for the truth).
        """
        n = self.n_batch
        q = np.array(joint_angles_rad, dtype=np.float64)
        if joint_rates_rad_s is None:
            qd = np.tile(self.params.initial_joint_rates_rad_s, (n, 1))
        else:
            qd = np.array(joint_rates_rad_s, dtype=np.float64)
        for name, arr in (("joint_angles_rad", q), ("joint_rates_rad_s", qd)):
            if arr.shape != (n, 2):
                raise ValueError(f"{name}: expected shape ({n}, 2), got {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{name}: must be finite")
        base = base if base is not None else level_base(n)
        _check_base("base", base, n)
        x = np.zeros((n, _kern.X_SIZE))
        x[:, _kern.X_Q : _kern.X_Q + 2] = q
        x[:, _kern.X_QD : _kern.X_QD + 2] = qd
        x[:, _kern.X_QD_PREV : _kern.X_QD_PREV + 2] = qd
        self._x = x
        self._t = float(base.t_s)
        if self.backend == "kernel":
            out = np.empty((n, _kern.O_SIZE))
            flags = np.empty((n, _kern.B_SIZE), dtype=np.bool_)
            quat = np.ascontiguousarray(base.quat_gb_xyzw, dtype=np.float64)
            omega = np.ascontiguousarray(base.omega_b_rad_s, dtype=np.float64)
            if _kern.truth_kernel(x, quat, omega, out, flags) != 0:
                raise ValueError("base.quat_gb_xyzw: quaternion norm is zero")
            self._truth = self._wrap_truth(out, flags)
        else:
            zeros = np.zeros((n, 2))
            no = np.zeros((n, 2), dtype=bool)
            self._truth = self._make_truth(base, q, qd, zeros, zeros, zeros, no, no, no, no)
        return self._truth

    # ------------------------------------------------------------------ step
    def step(
        self, torque_cmd_nm: ArrayLike, base_k: BaseMotionLike, base_k1: BaseMotionLike
    ) -> PlantTruth:
        """Advance one control period from ``t_k`` to ``t_{k+1}``.

        Parameters
        ----------
        torque_cmd_nm : array_like, shape (N, 2)
            Commanded torque ``[elevation, azimuth]`` [N m], held over the period.
        base_k, base_k1 : BaseMotionLike
            Base samples at ``t_k`` and ``t_{k+1}``.

        Returns
        -------
        PlantTruth
            Truth at ``t_{k+1}`` (also :attr:`truth`).

        Raises
        ------
        ValueError
            Non-finite or mis-shaped command or base sample, zero quaternion (the
            state is then unchanged).
        """
        if self._truth is None:
            raise RuntimeError("GimbalPlant: call reset() before step()")
        n = self.n_batch
        cmd = np.ascontiguousarray(torque_cmd_nm, dtype=np.float64)
        if cmd.shape != (n, 2):
            raise ValueError(f"torque_cmd_nm: expected shape ({n}, 2), got {cmd.shape}")
        if self.backend == "numpy":
            return self._step_numpy(cmd, base_k, base_k1)
        qk, wk, fk = _base_arrays("base_k", base_k, n)
        qk1, wk1, fk1 = _base_arrays("base_k1", base_k1, n)
        out = np.empty((n, _kern.O_SIZE))
        flags = np.empty((n, _kern.B_SIZE), dtype=np.bool_)
        status = _kern.step_kernel(
            self._par, self._mem, self._x, cmd, qk, wk, fk, qk1, wk1, fk1, out, flags
        )
        if status:
            raise ValueError(_kern.STATUS_MESSAGES[status])
        self._t = float(base_k1.t_s)
        self._truth = self._wrap_truth(out, flags)
        return self._truth

    def kernel_arrays(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, BoolArray]:
        """``(par, mem, state, truth, flags)`` for a compiled loop that steps the plant itself.

        ``par``, ``mem``, ``state``: the live kernel arrays (``isp_core._plant_kernel``
        layouts; the loop advances ``state``). ``truth`` (N, O_SIZE), ``flags`` (N, B_SIZE):
        writable copies of the current truth in the kernel's output layout. The plant
        object's own :attr:`truth` is not updated by such a loop.
        """
        if self.backend != "kernel" or self._truth is None:
            raise RuntimeError("GimbalPlant.kernel_arrays: needs the kernel backend after reset()")
        return self._par, self._mem, self._x, self._out.copy(), self._flags.copy()

    def _wrap_truth(self, out: FloatArray, flags: BoolArray) -> PlantTruth:
        """A :class:`PlantTruth` of read-only views into the kernel's output buffers."""
        self._out, self._flags = out, flags
        out.setflags(write=False)
        flags.setflags(write=False)
        truth: PlantTruth = object.__new__(PlantTruth)
        # Filling __dict__ directly skips the frozen dataclass's per-field
        # object.__setattr__ (a large share of a step at N = 1); same object.
        truth.__dict__.update(
            t_s=self._t,
            joint_angles_rad=out[_S_Q],
            joint_rates_rad_s=out[_S_QD],
            omega_p_rad_s=out[_S_WP],
            los_angles_rad=out[_S_LOS],
            los_rates_rad_s=out[_S_LOS_D],
            applied_torque_nm=out[_S_TM],
            friction_torque_nm=out[_S_TF],
            imbalance_torque_nm=out[_S_TI],
            saturated=flags[_S_SAT],
            voltage_limited=flags[_S_VLIM],
            stuck=flags[_S_STUCK],
            at_stop=flags[_S_AT_STOP],
        )
        return truth

    def _step_numpy(
        self, cmd: FloatArray, base_k: BaseMotionLike, base_k1: BaseMotionLike
    ) -> PlantTruth:
        """Reference step (vectorised numpy over the batch); ``cmd`` is shape-checked."""
        n = self.n_batch
        if not np.all(np.isfinite(cmd)):
            raise ValueError("torque_cmd_nm: contains NaN or Inf")
        _check_base("base_k", base_k, n)
        _check_base("base_k1", base_k1, n)
        p = self.params
        dt = p.timing.dt_s
        m = p.timing.substeps
        h = dt / m
        w0 = np.asarray(base_k.omega_b_rad_s, dtype=np.float64)
        dw = (np.asarray(base_k1.omega_b_rad_s, dtype=np.float64) - w0) / dt
        dwb = (dw[:, 0], dw[:, 1], dw[:, 2])
        f_piv = imbalance.pivot_specific_force(
            base_k.specific_force_b_m_s2, w0, dw, p.imbalance.pivot_offset_b_m
        )
        fr_on = p.friction_enabled
        fr = self.friction
        mot = p.motor
        per_stage = p.drive_limit_per_stage
        use_l = mot.inductance_h > 0.0

        acc_tm = np.zeros((n, 2))
        acc_tf = np.zeros((n, 2))
        acc_ti = np.zeros((n, 2))
        sat = np.zeros((n, 2), dtype=bool)
        vlim = np.zeros((n, 2), dtype=bool)
        zero2 = np.zeros((n, 2))
        stuck = np.zeros((n, 2), dtype=bool)
        at_stop = np.zeros((n, 2), dtype=bool)
        tl_on = bool(p.travel_limits.active.any())
        cmd_in = cmd
        x = self._x
        q = x[:, _kern.X_Q : _kern.X_Q + 2].copy()
        qd = x[:, _kern.X_QD : _kern.X_QD + 2].copy()
        qd_prev = x[:, _kern.X_QD_PREV : _kern.X_QD_PREV + 2].copy()
        current = x[:, _kern.X_CURRENT : _kern.X_CURRENT + 2].copy()

        for j in range(m):
            t0 = j * h
            if tl_on:
                # limit switches at the sub-step start: no drive torque further into a stop
                up, lo = stop_state(p.travel_limits, q)
                at_stop |= up | lo
                cmd = motor.cut_at_stop(cmd_in, up, lo)
            # Motor torque: algebraic drive limit (per stage or per sub-step) or current state.
            held_motor: FloatArray | None = None
            if use_l:
                current, i_mean, vl = motor.current_step(mot, current, cmd, qd, h)
                held_motor = mot.torque_constant_nm_a * i_mean
                vlim |= vl
                sat |= vl | (np.abs(cmd) > mot.torque_limit_nm)
            else:
                # limit flags from the sub-step start rate (the stages re-evaluate the torque)
                d = motor.drive_torque(mot, cmd, qd)
                if not per_stage:
                    held_motor = d.torque_nm
                sat |= d.torque_limited | d.voltage_limited
                vlim |= d.voltage_limited

            # ---- stick/slip decision from the sub-step start state
            if fr_on:
                cand = (np.abs(qd) < fr.stick_band_rad_s) | (qd * qd_prev < 0.0)
                qd_prev = qd
                if cand.any():
                    stuck, brk, f_brk, qd = self._stick_slip(
                        cand, q, qd, cmd, w0, t0, dwb, f_piv, held_motor
                    )
                else:
                    stuck = brk = cand
                    f_brk = zero2
                slide_sign = np.sign(qd)
            else:
                brk = np.zeros((n, 2), dtype=bool)
                f_brk = zero2
                slide_sign = zero2
            fs = stuck.astype(np.float64)
            free = 1.0 - fs

            ctx = _Ctx(
                w0, dwb, f_piv, cmd, held_motor, stuck, fs, free, brk, f_brk, slide_sign, sat, vlim
            )
            rhs = self._rhs
            a1, v1, tm1, tf1, ti1 = rhs(ctx, t0, q, qd)
            a2, v2, tm2, tf2, ti2 = rhs(ctx, t0 + 0.5 * h, q + 0.5 * h * v1, qd + 0.5 * h * a1)
            a3, v3, tm3, tf3, ti3 = rhs(ctx, t0 + 0.5 * h, q + 0.5 * h * v2, qd + 0.5 * h * a2)
            a4, v4, tm4, tf4, ti4 = rhs(ctx, t0 + h, q + h * v3, qd + h * a3)
            q = q + (h / 6.0) * (v1 + 2.0 * (v2 + v3) + v4)
            qd = qd + (h / 6.0) * (a1 + 2.0 * (a2 + a3) + a4)
            acc_tm += tm1 + 2.0 * (tm2 + tm3) + tm4
            acc_tf += tf1 + 2.0 * (tf2 + tf3) + tf4
            acc_ti += ti1 + 2.0 * (ti2 + ti3) + ti4

        x_new = np.concatenate([q, qd, qd_prev, current], axis=1)
        self._x = x_new
        self._t = float(base_k1.t_s)
        scale = 1.0 / (6.0 * m)
        self._truth = self._make_truth(
            base_k1, q, qd, acc_tm * scale, acc_tf * scale, acc_ti * scale, sat, vlim, stuck,
            at_stop,
        )  # fmt: skip
        return self._truth

    def _rhs(
        self, ctx: _Ctx, t: float, qs: FloatArray, qds: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """One RK4 stage at ``t`` into the sub-step: ``(qdd, qd, motor, friction, imbalance)``."""
        n = self.n_batch
        p = self.params
        fr = self.friction
        s, c = np.sin(qs), np.cos(qs)
        w0, dwb = ctx.w0, ctx.dwb
        wb = (w0[:, 0] + dwb[0] * t, w0[:, 1] + dwb[1] * t, w0[:, 2] + dwb[2] * t)
        m00, m01, m11, c0, c1, *_ = dynamics._terms(
            self._k, s[:, 0], c[:, 0], s[:, 1], c[:, 1], qds[:, 0], qds[:, 1], wb, dwb
        )
        if ctx.held_motor is None:
            # drive limit at the stage rate (motor.drive_torque without the flags)
            mot = p.motor
            emf_t = self._emf_torque * qds
            tm = np.minimum(
                np.maximum(ctx.cmd, np.maximum(-self._v_torque - emf_t, -mot.torque_limit_nm)),
                np.minimum(self._v_torque - emf_t, mot.torque_limit_nm),
            )
        else:
            tm = ctx.held_motor
        if p.imbalance.enabled:
            ti = imbalance._imbalance(p.imbalance, s, c, ctx.f_piv, self._imb_factor)
        else:
            ti = np.zeros((n, 2))
        free = ctx.free
        if p.friction_enabled:
            x = qds / fr.stribeck_velocity_rad_s
            level = fr.coulomb_nm + (fr.static_nm - fr.coulomb_nm) * np.exp(-(x * x))
            slide = -(level * ctx.slide_sign + fr.viscous_nm_s_rad * qds)
            tf = np.where(ctx.brk, ctx.f_brk, slide) * free
        else:
            tf = np.zeros((n, 2))
        tot = tm + ti + tf
        tl_on = bool(p.travel_limits.active.any())
        if tl_on:
            ts = stop_torque(p.travel_limits, qs, qds)
            tot = tot + ts
        # M qdd = tau - c with qdd_i = 0 imposed on stuck joints (row/column i -> identity)
        fs = ctx.fs
        r0 = (tot[:, 0] - c0) * free[:, 0]
        r1 = (tot[:, 1] - c1) * free[:, 1]
        a00 = m00 * free[:, 0] + fs[:, 0]
        a11 = m11 * free[:, 1] + fs[:, 1]
        a01 = m01 * free[:, 0] * free[:, 1]
        det = a00 * a11 - a01 * a01
        qdd = np.empty((n, 2))
        qdd[:, 0] = (a11 * r0 - a01 * r1) / det
        qdd[:, 1] = (a00 * r1 - a01 * r0) / det
        if p.friction_enabled:
            # friction of a stuck joint = the holding torque, M qdd + c - motor - imbalance
            hold = np.empty((n, 2))
            hold[:, 0] = m00 * qdd[:, 0] + m01 * qdd[:, 1] + c0 - tm[:, 0] - ti[:, 0]
            hold[:, 1] = m01 * qdd[:, 0] + m11 * qdd[:, 1] + c1 - tm[:, 1] - ti[:, 1]
            if tl_on:
                hold = hold - ts
            tf = np.where(ctx.stuck, hold, tf)
        return qdd, qds, tm, tf, ti

    def _stick_slip(
        self,
        cand: BoolArray,
        q: FloatArray,
        qd: FloatArray,
        cmd: FloatArray,
        w0: FloatArray,
        t0: float,
        dwb: tuple[FloatArray, FloatArray, FloatArray],
        f_piv: FloatArray,
        held_motor: FloatArray | None,
    ) -> tuple[BoolArray, BoolArray, FloatArray, FloatArray]:
        """Karnopp decision for the candidates: ``(stuck, broke, breakaway torque, qd)``.

        Candidates (in the band, or reversed during the last sub-step) are first all
        assumed stuck; one whose holding torque exceeds ``M_s`` breaks away with
        friction ``M_s`` towards its holding torque, and the others' holding
        torques are recomputed (at most two rounds for two joints).
        """
        n = self.n_batch
        fr = self.friction
        qd0 = np.where(cand, 0.0, qd)
        s, c = np.sin(q), np.cos(q)
        wb = (w0[:, 0] + dwb[0] * t0, w0[:, 1] + dwb[1] * t0, w0[:, 2] + dwb[2] * t0)
        m00, m01, m11, c0, c1, *_ = dynamics._terms(
            self._k, s[:, 0], c[:, 0], s[:, 1], c[:, 1], qd0[:, 0], qd0[:, 1], wb, dwb
        )
        tm = (
            held_motor
            if held_motor is not None
            else motor.drive_torque(self.params.motor, cmd, qd0).torque_nm
        )
        if self.params.imbalance.enabled:
            ti = imbalance._imbalance(self.params.imbalance, s, c, f_piv, self._imb_factor)
        else:
            ti = np.zeros((n, 2))
        slide = -friction.stribeck_torque(fr, qd0)
        tl = self.params.travel_limits
        ts = stop_torque(tl, q, qd0) if tl.active.any() else None
        ms = np.broadcast_to(fr.static_nm, (n, 2))
        stuck = cand.copy()
        brk = np.zeros((n, 2), dtype=bool)
        f_brk = np.zeros((n, 2))
        for _ in range(2):
            tf = np.where(brk, f_brk, np.where(stuck, 0.0, slide))
            if ts is None:
                r = tm + ti + tf - np.stack([c0, c1], axis=1)
            else:
                r = tm + ti + tf + ts - np.stack([c0, c1], axis=1)
            free = ~stuck
            # constrained accelerations, then the holding torque each stuck joint needs
            a0 = np.where(
                free[:, 0] & free[:, 1],
                (m11 * r[:, 0] - m01 * r[:, 1]) / (m00 * m11 - m01 * m01),
                r[:, 0] / m00,
            )
            a1 = np.where(
                free[:, 0] & free[:, 1],
                (m00 * r[:, 1] - m01 * r[:, 0]) / (m00 * m11 - m01 * m01),
                r[:, 1] / m11,
            )
            a0 = np.where(free[:, 0], a0, 0.0)
            a1 = np.where(free[:, 1], a1, 0.0)
            hold = np.stack([m01 * a1 - r[:, 0], m01 * a0 - r[:, 1]], axis=1)
            breaks = stuck & (np.abs(hold) > ms)
            if not breaks.any():
                break
            f_brk = np.where(breaks, np.sign(hold) * ms, f_brk)
            brk |= breaks
            stuck &= ~breaks
        qd_out = np.where(stuck, 0.0, qd)
        return stuck, brk, f_brk, qd_out

    def _make_truth(
        self,
        base: BaseMotionLike,
        q: FloatArray,
        qd: FloatArray,
        tm: FloatArray,
        tf: FloatArray,
        ti: FloatArray,
        sat: BoolArray,
        vlim: BoolArray,
        stuck: BoolArray,
        at_stop: BoolArray,
    ) -> PlantTruth:
        q, qd = q.copy(), qd.copy()
        w_p = kinematics.inner_gimbal_rate(base.omega_b_rad_s, q, qd)
        quat = np.asarray(base.quat_gb_xyzw, dtype=np.float64)
        quat = quat / np.sqrt(np.sum(quat * quat, axis=1, keepdims=True))
        los, los_d = kinematics.los_state(quat, q, w_p)
        truth = PlantTruth(
            t_s=self._t,
            joint_angles_rad=q,
            joint_rates_rad_s=qd,
            omega_p_rad_s=w_p,
            los_angles_rad=los,
            los_rates_rad_s=los_d,
            applied_torque_nm=tm,
            friction_torque_nm=tf,
            imbalance_torque_nm=ti,
            saturated=sat.copy(),
            voltage_limited=vlim.copy(),
            stuck=stuck.copy(),
            at_stop=at_stop.copy(),
        )
        for field in (
            truth.joint_angles_rad,
            truth.joint_rates_rad_s,
            truth.omega_p_rad_s,
            truth.los_angles_rad,
            truth.los_rates_rad_s,
            truth.applied_torque_nm,
            truth.friction_torque_nm,
            truth.imbalance_torque_nm,
            truth.saturated,
            truth.voltage_limited,
            truth.stuck,
            truth.at_stop,
        ):
            field.setflags(write=False)
        return truth
