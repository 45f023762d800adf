"""Control timing (``timing.*``, ``config/gimbal.yaml``), shared by plant and controller.

The control period ``dt = 1 / timing.control_rate_hz`` and the encoder decimation are
read by the plant (sub-steps per period), the controller (its nominal period) and the
offline loop; this module depends on nothing but :mod:`isp_core.config`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from .config import ConfigError, ParamSpec, validate_params

__all__ = ["DELAY_MARGIN_PERIODS", "TIMING_PARAM_SPECS", "TimingParams"]

#: The command delay every controller's default gains are designed to stay bounded
#: through (docs/TUNING.md "Delay margin"): (fixed periods, uniform jitter periods).
#: A drive that applies commands this many periods after their sample, or more, runs
#: the loop beyond its design (every tuned controller limit-cycles there); the plant
#: counts such steps (``steps_beyond_delay_margin`` on /diagnostics).
DELAY_MARGIN_PERIODS: tuple[int, int] = (3, 1)

#: Timing (``config/gimbal.yaml``, section ``/**``), shared by plant and controller.
TIMING_PARAM_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "timing.control_rate_hz",
        "double",
        "control (and gyro) rate; dt = 1 / rate [Hz]",
        1.0,
        1e5,
        read_only=True,
    ),
    ParamSpec(
        "timing.encoder_rate_hz",
        "double",
        "encoder sample rate; must divide the control rate [Hz]",
        1.0,
        1e5,
        read_only=True,
    ),
    ParamSpec(
        "timing.substeps",
        "integer",
        "RK4 sub-steps of the plant per control period [-]",
        1,
        1000,
        read_only=True,
    ),
)


@dataclass(frozen=True)
class TimingParams:
    """Control timing.

    Attributes
    ----------
    control_rate_hz : float
    encoder_rate_hz : float
    substeps : int
    """

    control_rate_hz: float
    encoder_rate_hz: float
    substeps: int

    @property
    def dt_s(self) -> float:
        """Control period [s]."""
        return 1.0 / self.control_rate_hz

    @property
    def encoder_decimation(self) -> int:
        """Control steps per encoder sample."""
        return round(self.control_rate_hz / self.encoder_rate_hz)

    @classmethod
    def from_params(cls, flat: Mapping[str, Any]) -> TimingParams:
        """Build from ``timing.*``; the encoder rate must divide the control rate."""
        own = {k: v for k, v in flat.items() if k.startswith("timing.")}
        p = validate_params(own, TIMING_PARAM_SPECS)
        out = cls(p["timing.control_rate_hz"], p["timing.encoder_rate_hz"], p["timing.substeps"])
        ratio = out.control_rate_hz / out.encoder_rate_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ConfigError(
                f"timing.encoder_rate_hz: {out.encoder_rate_hz} does not divide "
                f"timing.control_rate_hz {out.control_rate_hz}"
            )
        return out
