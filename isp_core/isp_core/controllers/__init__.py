"""Controllers of the two-axis ISP: BSMC-NN (the paper's), BSMC, SMC, cascaded PID, ADRC.

Every controller follows the :class:`~isp_core.controllers.base.Controller`
protocol and sees only the gyro, the encoders and the reference. A module per law
(:mod:`.smc`, :mod:`.bsmc`, :mod:`.bsmc_nn` with :mod:`.rbf`, :mod:`.pid`, :mod:`.adrc`)
owns its gains, their specs and packing, and its compiled step; :mod:`.kernel` runs the
estimator and dispatches over the law; :mod:`.controller` holds the classes. Laws and their
derivation: ``docs/CONTROLLERS.md``; gains: ``config/controller.yaml``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .base import SIGNAL_NAMES, Controller, ControlOutput, Reference
from .controller import (
    AdrcController,
    BsmcController,
    BsmcNnController,
    CascadedPidController,
    ControllerBase,
    SmcController,
)
from .gains import CONTROLLER_TYPES, PARAM_SPECS, ControllerParams, validate_gains

__all__ = [
    "CONTROLLER_TYPES",
    "PARAM_SPECS",
    "SIGNAL_NAMES",
    "AdrcController",
    "BsmcController",
    "BsmcNnController",
    "CascadedPidController",
    "ControlOutput",
    "Controller",
    "ControllerBase",
    "ControllerParams",
    "Reference",
    "SmcController",
    "make_controller",
    "validate_gains",
]

_CLASSES: dict[str, type[ControllerBase]] = {
    "smc": SmcController,
    "bsmc": BsmcController,
    "bsmc_nn": BsmcNnController,
    "pid": CascadedPidController,
    "adrc": AdrcController,
}


def make_controller(flat_params: Mapping[str, Any], n_batch: int) -> ControllerBase:
    """Build the controller selected by ``type`` from the merged ``isp_controller`` params.

    Parameters
    ----------
    flat_params : mapping
        ``isp_core.config.load_node_params("isp_controller")``.
    n_batch : int
        Batch size N.

    Raises
    ------
    ConfigError
        Invalid parameters or gains violating a stability condition.
    """
    params = ControllerParams.from_params(flat_params, check_stability=True)
    return _CLASSES[params.type](params, n_batch)
