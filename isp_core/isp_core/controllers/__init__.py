"""Controllers of the two-axis ISP: BSMC-NN (the paper's), BSMC, SMC, cascaded PID, ADRC.

Every controller follows the :class:`~isp_core.controllers.base.Controller`
protocol and sees only the gyro, the encoders and the reference. Laws and their
derivation: ``docs/CONTROLLERS.md``; gains: ``config/controller.yaml``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .adrc import AdrcController
from .base import (
    BACKENDS,
    SIGNAL_NAMES,
    Backend,
    Controller,
    ControllerBase,
    ControlOutput,
    Reference,
)
from .bsmc import BsmcController
from .bsmc_nn import BsmcNnController
from .gains import CONTROLLER_TYPES, PARAM_SPECS, ControllerParams, validate_gains
from .pid import CascadedPidController
from .smc import SmcController

__all__ = [
    "BACKENDS",
    "CONTROLLER_TYPES",
    "PARAM_SPECS",
    "SIGNAL_NAMES",
    "AdrcController",
    "Backend",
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


def make_controller(
    flat_params: Mapping[str, Any], n_batch: int, *, backend: Backend = "kernel"
) -> ControllerBase:
    """Build the controller selected by ``type`` from the merged ``isp_controller`` params.

    Parameters
    ----------
    flat_params : mapping
        ``isp_core.config.load_node_params("isp_controller")``.
    n_batch : int
        Batch size N.
    backend : {"kernel", "numpy"}, keyword-only
        Compiled step (default) or the numpy reference implementation
        (see :class:`~isp_core.controllers.base.ControllerBase`).

    Raises
    ------
    ConfigError
        Invalid parameters or gains violating a stability condition.
    """
    params = ControllerParams.from_params(flat_params, check_stability=True)
    return _CLASSES[params.type](params, n_batch, backend=backend)
