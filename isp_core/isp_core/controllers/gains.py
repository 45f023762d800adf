"""Controller parameters: the specs of ``isp_controller``, and the stability conditions.

Every number lives in ``config/controller.yaml`` (section ``isp_controller``); the
nominal model (``gimbal.*``), the torque limit (``motor.torque_limit_nm``) and the
control rate (``timing.control_rate_hz``) come from ``config/gimbal.yaml`` and are
declared by their owners (``isp_core.dynamics``, ``isp_core.motor``).

:func:`validate_gains` refuses a gain set that violates the paper's stability
conditions (after Eq. 51: ``K1 > 0, phi >= 0, c1 >= 0, h >= 0.5,
K_lambda >= 0.5 h^2 + 0.5``, and ``gamma1, gamma2 > 0`` of Eqs. 48-49) or basic
sanity, with a :class:`~isp_core.config.ConfigError` naming the condition. Each law's
module owns its gains dataclass, its specs and its conditions (:mod:`.bsmc`,
:mod:`.bsmc_nn`, :mod:`.smc`, :mod:`.pid`, :mod:`.adrc`); this module puts them together
with the estimator and nominal-model parameters.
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
from . import adrc, bsmc, bsmc_nn, pid, smc
from .adrc import AdrcGains
from .bsmc import BacksteppingGains, BsmcGains
from .bsmc_nn import BsmcNnGains
from .estimator import NominalModel
from .law import choice_spec, double_spec
from .pid import PidGains
from .smc import SmcGains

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
#: Parameters of ``isp_controller`` (``config/controller.yaml``).
PARAM_SPECS: tuple[ParamSpec, ...] = (
    choice_spec("type", "active controller", CONTROLLER_TYPES, read_only=True),
    # Estimator and nominal model
    choice_spec(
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
    choice_spec(
        "nominal.azimuth_gain",
        "azimuth input gain b2: 'paper' = cos(theta_p)/I_A (Eq. 25), 'rigid_body' = 1/I_A",
        ("paper", "rigid_body"),
    ),
    double_spec(
        "nominal.min_cos_elevation",
        "lower bound on |cos(theta_p)| in b2 (b2 -> 0 at theta_p = 90 deg) [-]",
        1e-3,
        1.0,
    ),
    *bsmc.BACKSTEPPING_PARAM_SPECS,
    *bsmc.PARAM_SPECS,
    *bsmc_nn.PARAM_SPECS,
    *smc.PARAM_SPECS,
    *pid.PARAM_SPECS,
    *adrc.PARAM_SPECS,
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
            bsmc_nn=BsmcNnGains.from_values(sub("bsmc_nn")),
            smc=SmcGains(**sub("smc")),
            pid=PidGains.from_values(sub("pid")),
            adrc=AdrcGains(**sub("adrc")),
            values=p,
        )
        if check_stability:
            out.check_conditions()
        return out

    def check_conditions(self) -> None:
        """Apply the stability conditions and sanity checks of the selected ``type``.

        Raises
        ------
        ConfigError
            Naming the violated condition.
        """
        _check_conditions(self)


def _check_conditions(p: ControllerParams) -> None:
    """Stability conditions and sanity of the selected controller's gains (its law's)."""
    kind = p.type
    if kind in ("bsmc", "bsmc_nn"):
        p.backstepping.check()
    if kind == "bsmc":
        p.bsmc.check()
    elif kind == "bsmc_nn":
        p.bsmc_nn.check()
    elif kind == "smc":
        p.smc.check()
    elif kind == "pid":
        p.pid.check()
    elif kind == "adrc":
        p.adrc.check(p.dt_s)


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
