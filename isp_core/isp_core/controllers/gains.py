"""Controller parameters: specs, dataclasses, and the stability conditions on the gains.

Every number lives in ``config/controller.yaml`` (section ``isp_controller``); the
nominal model (``gimbal.*``), the torque limit (``motor.torque_limit_nm``) and the
control rate (``timing.control_rate_hz``) come from ``config/gimbal.yaml`` and are
declared by their owners (``isp_core.dynamics``, ``isp_core.motor``).

:func:`validate_gains` refuses a gain set that violates the paper's stability
conditions (after Eq. 51: ``K1 > 0, phi >= 0, c1 >= 0, h >= 0.5,
K_lambda >= 0.5 h^2 + 0.5``, and ``gamma1, gamma2 > 0`` of Eqs. 48-49) or basic
sanity, with a :class:`~isp_core.config.ConfigError` naming the condition.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..config import ConfigError, ParamSpec, validate_params
from ..dynamics import GimbalInertia
from ..motor import MotorParams
from ..timing import TimingParams
from .estimator import NominalModel

__all__ = [
    "CONTROLLER_TYPES",
    "PARAM_SPECS",
    "AdrcGains",
    "BacksteppingGains",
    "BsmcGains",
    "BsmcNnGains",
    "ControllerParams",
    "PidGains",
    "SmcGains",
    "validate_gains",
]

FloatArray = NDArray[np.float64]

#: Values of the ``type`` parameter.
CONTROLLER_TYPES: tuple[str, ...] = ("smc", "bsmc", "bsmc_nn", "pid", "adrc")
_SWITCHING = ("sign", "saturation")
_BIG = 1e9


def _d(name: str, desc: str, lo: float | None = 0.0, hi: float | None = _BIG) -> ParamSpec:
    return ParamSpec(name, "double", desc, lo, hi)


def _a2(name: str, desc: str, lo: float | None = 0.0, hi: float | None = _BIG) -> ParamSpec:
    return ParamSpec(name, "double_array", desc, lo, hi, length=2)


def _s(name: str, desc: str, choices: tuple[str, ...], read_only: bool = False) -> ParamSpec:
    return ParamSpec(name, "string", desc, choices=choices, read_only=read_only)


#: Parameters of ``isp_controller`` (``config/controller.yaml``).
PARAM_SPECS: tuple[ParamSpec, ...] = (
    _s("type", "active controller", CONTROLLER_TYPES, read_only=True),
    # Estimator and nominal model
    _s(
        "estimator.joint_propagation",
        "joint angles between encoder samples: hold the last sample, or extrapolate "
        "with the rate of the last two samples",
        ("hold", "extrapolate"),
    ),
    ParamSpec(
        "nominal.coupling_terms",
        "bool",
        "use the rigid-body coupling terms f(t) of Eq. 25 (false: f = 0)",
    ),
    _s(
        "nominal.azimuth_gain",
        "azimuth input gain b2: 'paper' = cos(theta_p)/I_A (Eq. 25), 'rigid_body' = 1/I_A",
        ("paper", "rigid_body"),
    ),
    _d(
        "nominal.min_cos_elevation",
        "lower bound on |cos(theta_p)| in b2 (b2 -> 0 at theta_p = 90 deg) [-]",
        1e-3,
        1.0,
    ),
    # Backstepping, shared by BSMC and BSMC-NN
    _d("backstepping.k1", "K1, virtual-control gain of Eq. 31 [1/s]", -_BIG),
    _d("backstepping.c1", "c1, sliding-surface slope of Eq. 35 [1/s]", -_BIG),
    _d("backstepping.h", "h, reaching gain of Eqs. 42/46 [1/s]", -_BIG),
    _d("backstepping.k_lambda", "K_lambda, auxiliary-system decay rate of Eq. 37 [1/s]", -_BIG),
    _d("backstepping.mu", "mu, dead zone |zeta| < mu of Eq. 37 [rad/s]", 1e-12, _BIG),
    _d("backstepping.zeta0", "initial auxiliary state zeta(0) (Sec. IV-A: 0.01) [rad/s]", -_BIG),
    # BSMC (Eq. 42)
    _d("bsmc.f_bar", "F_bar, bound of the lumped disturbance F (Assumption 1) [rad/s^2]"),
    _d("bsmc.phi", "phi, extra switching margin in h*phi*sgn(s) of Eq. 42 [rad/s]", -_BIG),
    _s("bsmc.switching", "switching function: sign (paper) or saturation s/Phi", _SWITCHING),
    _d("bsmc.boundary_layer", "Phi, boundary-layer width for 'saturation' [rad/s]", 1e-9),
    # BSMC-NN (Eqs. 30, 46, 48-49)
    ParamSpec(
        "bsmc_nn.n_neurons",
        "integer",
        "number of RBF neurons (Sec. IV-A: 50)",
        2,
        10000,
        read_only=True,
    ),
    _a2(
        "bsmc_nn.centre_range",
        "[lo, hi] over which the RBF centres are evenly spread (Sec. IV-A: [-1, 1]) [-]",
        -_BIG,
    ),
    _d("bsmc_nn.width", "eta, Gaussian width of Eq. 30 (Sec. IV-A: 8) [-]", 1e-9),
    _d("bsmc_nn.initial_weight", "initial value of every W_hat entry (Sec. IV-A: 0.1)", -_BIG),
    _d("bsmc_nn.initial_eps_hat", "initial eps_hat of Eq. 49 [rad/s^2]", -_BIG),
    _a2(
        "bsmc_nn.input_scale",
        "network input z = [z1 / scale[0], s / scale[1]], scales [rad, rad/s]",
        1e-12,
    ),
    _d("bsmc_nn.gamma1", "gamma1, weight adaptation rate of Eq. 48", -_BIG),
    _d("bsmc_nn.gamma2", "gamma2, eps_hat adaptation rate of Eq. 49", -_BIG),
    _s(
        "bsmc_nn.robust",
        "robust modification of Eqs. 48-49 (beyond the paper): none, sigma, e, projection",
        ("none", "sigma", "e", "projection"),
    ),
    _d("bsmc_nn.sigma", "leakage gain for robust = sigma [1/s] or e [s/rad]"),
    _d("bsmc_nn.max_weight_norm", "||W_hat|| bound for robust = projection", 1e-12),
    _d("bsmc_nn.max_eps_hat", "|eps_hat| bound for robust = projection [rad/s^2]", 1e-12),
    _d(
        "bsmc_nn.max_adapt_step_s",
        "longest interval one adaptation step integrates over; a longer one (a gap in the"
        " samples, a late start) skips the update [s]",
        1e-6,
    ),
    ParamSpec(
        "bsmc_nn.saturation_freeze",
        "bool",
        "hold the adaptation of an axis while its drive saturates and the update would"
        " drive it further into saturation (s * delta_tau * b > 0)",
    ),
    # Classic SMC
    _d("smc.c", "sliding-surface slope, s = c e + e_dot [1/s]"),
    _d("smc.k", "proportional reaching gain, s_dot = -k s - eta sw(s) [1/s]"),
    _d("smc.eta", "switching gain [rad/s^2]"),
    _s("smc.switching", "switching function: sign or saturation s/Phi", _SWITCHING),
    _d("smc.boundary_layer", "Phi, boundary-layer width for 'saturation' [rad/s]", 1e-9),
    # Cascaded PID
    _a2("pid.angle_kp", "angle-loop gain per axis: rate command per angle error [1/s]"),
    _a2("pid.angle_ki", "angle-loop integral gain per axis [1/s^2]"),
    _a2("pid.rate_kp", "rate-loop proportional gain per axis [N m s/rad]"),
    _a2("pid.rate_ki", "rate-loop integral gain per axis [N m/rad]"),
    _a2("pid.rate_kd", "rate-loop derivative gain per axis (on the gyro) [N m s^2/rad]"),
    _d("pid.derivative_filter_tau_s", "derivative first-order filter time constant [s]", 1e-6),
    _s(
        "pid.anti_windup",
        "rate-integrator anti-windup: none, clamping (conditional integration), back_calculation",
        ("none", "clamping", "back_calculation"),
    ),
    _d("pid.back_calculation_gain", "back-calculation tracking gain k_b [1/s]"),
    ParamSpec(
        "pid.accel_feedforward", "bool", "add J_nominal * reference acceleration to the torque"
    ),
    # ADRC (linear ESO, bandwidth parametrisation)
    _d("adrc.omega_o", "ESO bandwidth omega_o (poles at -omega_o) [rad/s]", 1e-6),
    _d("adrc.omega_c", "controller bandwidth w_c (kp = w_c^2, kd = 2 w_c) [rad/s]", 1e-6),
    _d("adrc.b0_scale", "b0 = b0_scale * nominal b (1/J) [-]", 1e-3, 1e3),
)

_OWN_PREFIXES = (
    "estimator.",
    "nominal.",
    "backstepping.",
    "bsmc.",
    "bsmc_nn.",
    "smc.",
    "pid.",
    "adrc.",
)


@dataclass(frozen=True)
class BacksteppingGains:
    """Shared by BSMC and BSMC-NN (fairness): Eqs. 31, 35, 37, 42/46."""

    k1: float
    c1: float
    h: float
    k_lambda: float
    mu: float
    zeta0: float


@dataclass(frozen=True)
class BsmcGains:
    """Eq. 42's switching part: ``(F_bar + h phi) sw(s)``."""

    f_bar: float
    phi: float
    switching: str
    boundary_layer: float


@dataclass(frozen=True)
class BsmcNnGains:
    """RBF network and its update laws (Eqs. 30, 48-49)."""

    n_neurons: int
    centre_range: tuple[float, float]
    width: float
    initial_weight: float
    initial_eps_hat: float
    input_scale: tuple[float, float]
    gamma1: float
    gamma2: float
    robust: str
    sigma: float
    max_weight_norm: float
    max_eps_hat: float
    max_adapt_step_s: float
    saturation_freeze: bool


@dataclass(frozen=True)
class SmcGains:
    """Classic SMC: ``s = c e + e_dot``, ``s_dot = -k s - eta sw(s)``."""

    c: float
    k: float
    eta: float
    switching: str
    boundary_layer: float


@dataclass(frozen=True)
class PidGains:
    """Cascaded PID, per-axis arrays of shape (2,)."""

    angle_kp: FloatArray
    angle_ki: FloatArray
    rate_kp: FloatArray
    rate_ki: FloatArray
    rate_kd: FloatArray
    derivative_filter_tau_s: float
    anti_windup: str
    back_calculation_gain: float
    accel_feedforward: bool


@dataclass(frozen=True)
class AdrcGains:
    """Linear ADRC, bandwidth parametrisation."""

    omega_o: float
    omega_c: float
    b0_scale: float


@dataclass(frozen=True)
class ControllerParams:
    """Everything a controller needs, validated.

    Attributes
    ----------
    type : str
        One of :data:`CONTROLLER_TYPES`.
    nominal : NominalModel
    torque_limit_nm : float
        ``T_max`` of Eq. 28 (``motor.torque_limit_nm``) [N m].
    dt_s : float
        Nominal control period ``1 / timing.control_rate_hz`` [s].
    extrapolate_joints : bool
    backstepping, bsmc, bsmc_nn, smc, pid, adrc
        Each controller's gains.
    values : dict
        The validated flat ``isp_controller``-owned values (for read-only checks).
    """

    type: str
    nominal: NominalModel
    torque_limit_nm: float
    dt_s: float
    extrapolate_joints: bool
    backstepping: BacksteppingGains
    bsmc: BsmcGains
    bsmc_nn: BsmcNnGains
    smc: SmcGains
    pid: PidGains
    adrc: AdrcGains
    values: dict[str, Any]

    @classmethod
    def from_params(cls, flat: Mapping[str, Any], check_stability: bool = True) -> ControllerParams:
        """Validate the merged ``isp_controller`` parameters and build the gains.

        Parameters
        ----------
        flat : mapping
            As from ``load_node_params("isp_controller")`` (``gimbal.*``, ``motor.*``,
            ``timing.*`` and ``isp_controller`` entries).
        check_stability : bool
            Also apply the stability conditions of the selected ``type``.

        Raises
        ------
        ConfigError
            Naming every missing/unknown/out-of-range parameter, or the violated
            stability condition.
        """
        own = {k: v for k, v in flat.items() if k == "type" or k.startswith(_OWN_PREFIXES)}
        p = validate_params(own, PARAM_SPECS)
        inertia = GimbalInertia.from_params(flat)
        motor = MotorParams.from_params(flat)
        timing = TimingParams.from_params(flat)

        def sub(prefix: str) -> dict[str, Any]:
            head = prefix + "."
            return {k[len(head) :]: v for k, v in p.items() if k.startswith(head)}

        bn = sub("bsmc_nn")
        bn["centre_range"] = tuple(bn["centre_range"])
        bn["input_scale"] = tuple(bn["input_scale"])
        pid = sub("pid")
        for key in ("angle_kp", "angle_ki", "rate_kp", "rate_ki", "rate_kd"):
            pid[key] = np.asarray(pid[key], dtype=np.float64)
        out = cls(
            type=p["type"],
            nominal=NominalModel(
                inertia=inertia,
                coupling_terms=p["nominal.coupling_terms"],
                azimuth_gain=p["nominal.azimuth_gain"],
                min_cos_elevation=p["nominal.min_cos_elevation"],
            ),
            torque_limit_nm=motor.torque_limit_nm,
            dt_s=timing.dt_s,
            extrapolate_joints=p["estimator.joint_propagation"] == "extrapolate",
            backstepping=BacksteppingGains(**sub("backstepping")),
            bsmc=BsmcGains(**sub("bsmc")),
            bsmc_nn=BsmcNnGains(**bn),
            smc=SmcGains(**sub("smc")),
            pid=PidGains(**pid),
            adrc=AdrcGains(**sub("adrc")),
            values=p,
        )
        if check_stability:
            _check_conditions(out)
        return out


def _fail(condition: str, detail: str) -> ConfigError:
    return ConfigError(f"gain refused: {condition} violated ({detail})")


def _check_backstepping(g: BacksteppingGains) -> None:
    if not g.k1 > 0.0:
        raise _fail("K1 > 0 (backstepping.k1)", f"K1 = {g.k1!r}")
    if not g.c1 >= 0.0:
        raise _fail("c1 >= 0 (backstepping.c1)", f"c1 = {g.c1!r}")
    if not g.h >= 0.5:
        raise _fail("h >= 0.5 (backstepping.h)", f"h = {g.h!r}")
    bound = 0.5 * g.h * g.h + 0.5
    if not g.k_lambda >= bound:
        raise _fail(
            "K_lambda >= 0.5 h^2 + 0.5 (backstepping.k_lambda)",
            f"K_lambda = {g.k_lambda!r} < {bound!r} for h = {g.h!r}",
        )


def _check_conditions(p: ControllerParams) -> None:
    """Stability conditions and sanity of the selected controller's gains."""
    kind = p.type
    if kind in ("bsmc", "bsmc_nn"):
        _check_backstepping(p.backstepping)
    if kind == "bsmc":
        if not p.bsmc.phi >= 0.0:
            raise _fail("phi >= 0 (bsmc.phi)", f"phi = {p.bsmc.phi!r}")
    if kind == "bsmc_nn":
        g = p.bsmc_nn
        if not g.gamma1 > 0.0:
            raise _fail("gamma1 > 0 (bsmc_nn.gamma1)", f"gamma1 = {g.gamma1!r}")
        if not g.gamma2 > 0.0:
            raise _fail("gamma2 > 0 (bsmc_nn.gamma2)", f"gamma2 = {g.gamma2!r}")
        lo, hi = g.centre_range
        if not hi > lo:
            raise _fail("centre_range hi > lo (bsmc_nn.centre_range)", f"{g.centre_range!r}")
    if kind == "smc" and not p.smc.c > 0.0:
        raise _fail("c > 0 (smc.c)", f"c = {p.smc.c!r}")
    if kind == "pid":
        if not np.all(p.pid.rate_kp > 0.0):
            raise _fail("rate_kp > 0 (pid.rate_kp)", f"{p.pid.rate_kp.tolist()!r}")
        if not np.all(p.pid.angle_kp > 0.0):
            raise _fail("angle_kp > 0 (pid.angle_kp)", f"{p.pid.angle_kp.tolist()!r}")
    if kind == "adrc":
        a = p.adrc
        if not a.omega_o * p.dt_s < 1.0:
            raise _fail(
                "omega_o * dt < 1 (adrc.omega_o; explicit ESO update stays stable)",
                f"omega_o = {a.omega_o!r}, dt = {p.dt_s!r}",
            )
        if not a.omega_c < a.omega_o:
            raise _fail(
                "omega_c < omega_o (adrc.omega_c: the observer must be faster)",
                f"omega_c = {a.omega_c!r}, omega_o = {a.omega_o!r}",
            )


def validate_gains(controller_type: str, flat_params: Mapping[str, Any]) -> None:
    """Refuse a candidate full parameter set the controller must not run with.

    For the ROS node's on-set-parameters callback: pass the complete candidate set
    (current values with the proposed changes applied).

    Parameters
    ----------
    controller_type : str
        The active controller (``type``), one of :data:`CONTROLLER_TYPES`.
    flat_params : mapping
        Merged ``isp_controller`` parameters.

    Raises
    ------
    ConfigError
        Naming the violated condition or parameter.
    """
    if controller_type not in CONTROLLER_TYPES:
        raise ConfigError(f"type: '{controller_type}' is not one of {', '.join(CONTROLLER_TYPES)}")
    candidate = dict(flat_params)
    candidate["type"] = controller_type
    ControllerParams.from_params(candidate, check_stability=True)
