"""Reference LOS trajectory: the quartic of paper Eq. 54, or a constant hold.

Eq. 54 is a quartic ``theta(t) = a0 + a1 t + a2 t^2 + a3 t^3 + a4 t^4`` on
``0 <= t <= T_r`` and constant afterwards, with the five boundary conditions

    theta(0) = theta0,  dtheta(0) = omega0,
    theta(T_r) = theta_f,  dtheta(T_r) = 0,  ddtheta(T_r) = 0.

So ``a0 = theta0``, ``a1 = omega0`` and ``a2..a4`` solve (with ``T = T_r``,
``D = theta_f - theta0 - omega0 T``)::

    a2 T^2 + a3 T^3 + a4 T^4   = D
    2 a2 T + 3 a3 T^2 + 4 a4 T^3 = -omega0
    2 a2 + 6 a3 T + 12 a4 T^2   = 0

whose solution is ``a2 = (6 D + 3 omega0 T) / T^2``, ``a3 = -(8 D + 5 omega0 T) / T^3``,
``a4 = (3 D + 2 omega0 T) / T^4`` (for ``omega0 = 0``: ``theta0 + (theta_f - theta0)
(6 s^2 - 8 s^3 + 3 s^4)``, ``s = t / T``). The paper writes ``theta(T_r) = 0``; the final
angle is the parameter ``reference.final_rad`` (0 in the defaults). The initial angle is
``scenario.initial_los_rad`` (the plant starts there too). Angle, rate and acceleration
are continuous at ``T_r``; the acceleration steps at ``t = 0`` (``12 D / T^2``), as
Eq. 54 implies. Before ``t = 0`` the reference holds ``theta0``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from isp_core.config import ParamSpec, validate_params

__all__ = [
    "PARAM_SPECS",
    "QuarticReference",
    "ReferenceParams",
    "ReferenceSample",
    "make_reference",
]

FloatArray = NDArray[np.float64]

PARAM_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "scenario.initial_los_rad",
        "double_array",
        "initial LOS angles in G [rad], [elevation, azimuth] (shared with the plant)",
        length=2,
        read_only=True,
    ),
    ParamSpec(
        "reference.type",
        "string",
        "reference trajectory: quartic (paper Eq. 54) or hold (constant final_rad)",
        choices=("quartic", "hold"),
        read_only=True,
    ),
    ParamSpec(
        "reference.rise_time_s",
        "double",
        "quartic transition time T_r [s] (paper: 1 s)",
        min_value=1e-6,
        read_only=True,
    ),
    ParamSpec(
        "reference.final_rad",
        "double_array",
        "final LOS angles [rad], [elevation, azimuth] (paper: 0)",
        length=2,
        read_only=True,
    ),
    ParamSpec(
        "reference.initial_rate_rad_s",
        "double_array",
        "quartic initial rate dtheta(0) [rad/s], [elevation, azimuth] (paper: 0)",
        length=2,
        read_only=True,
    ),
)


class ReferenceSample(NamedTuple):
    """Reference at one or more times; each field (N, 2), [elevation, azimuth]."""

    angle_rad: FloatArray
    rate_rad_s: FloatArray
    accel_rad_s2: FloatArray


@dataclass(frozen=True)
class ReferenceParams:
    """Reference trajectory parameters (``reference.*`` and ``scenario.initial_los_rad``)."""

    type: str
    rise_time_s: float
    initial_rad: tuple[float, float]
    final_rad: tuple[float, float]
    initial_rate_rad_s: tuple[float, float]

    @classmethod
    def from_params(cls, flat: Mapping[str, Any]) -> ReferenceParams:
        """Build from flat parameters (``reference.*`` checked strictly, others ignored).

        Raises
        ------
        ConfigError
            A parameter is missing, unknown under ``reference.`` or invalid.
        """
        sub = {k: v for k, v in flat.items() if k.startswith("reference.")}
        if "scenario.initial_los_rad" in flat:
            sub["scenario.initial_los_rad"] = flat["scenario.initial_los_rad"]
        p = validate_params(sub, PARAM_SPECS)
        i, f, r = (
            p["scenario.initial_los_rad"],
            p["reference.final_rad"],
            p["reference.initial_rate_rad_s"],
        )
        return cls(
            type=p["reference.type"],
            rise_time_s=p["reference.rise_time_s"],
            initial_rad=(i[0], i[1]),
            final_rad=(f[0], f[1]),
            initial_rate_rad_s=(r[0], r[1]),
        )


def _times(t_s: ArrayLike, n_batch: int | None) -> FloatArray:
    t = np.asarray(t_s, dtype=np.float64)
    if t.ndim == 0:
        t = np.full(1 if n_batch is None else n_batch, float(t))
    elif t.ndim != 1:
        raise ValueError(f"t_s must be a scalar or shape (N,), got shape {t.shape}")
    elif n_batch is not None and t.shape[0] != n_batch:
        raise ValueError(f"t_s has {t.shape[0]} entries, n_batch is {n_batch}")
    if not np.all(np.isfinite(t)):
        raise ValueError("t_s contains non-finite values")
    return t


class QuarticReference:
    """Eq. 54 reference (or a constant hold), evaluated per axis.

    Parameters
    ----------
    params : ReferenceParams
        With ``type == "hold"`` the reference is ``final_rad`` at all times.
    """

    def __init__(self, params: ReferenceParams) -> None:
        self.params = params
        T = params.rise_time_s
        th0 = np.asarray(params.initial_rad, dtype=np.float64)
        w0 = np.asarray(params.initial_rate_rad_s, dtype=np.float64)
        thf = np.asarray(params.final_rad, dtype=np.float64)
        d = thf - th0 - w0 * T
        # coefficients (5, 2): rows a0..a4, columns [elevation, azimuth]
        self.coefficients: FloatArray = np.stack(
            [
                th0,
                w0,
                (6.0 * d + 3.0 * w0 * T) / T**2,
                -(8.0 * d + 5.0 * w0 * T) / T**3,
                (3.0 * d + 2.0 * w0 * T) / T**4,
            ]
        )
        self._final = thf

    @classmethod
    def from_params(cls, flat: Mapping[str, Any]) -> QuarticReference:
        """Build from the ``isp_swing_table`` parameters."""
        return cls(ReferenceParams.from_params(flat))

    def evaluate(self, t_s: ArrayLike, n_batch: int | None = None) -> ReferenceSample:
        """Reference angle, rate and acceleration.

        Parameters
        ----------
        t_s : float or array_like, shape (N,)
            Time(s) [s]; a scalar gives one row (or ``n_batch`` equal rows).
        n_batch : int, optional
            Rows to return for a scalar ``t_s``.

        Returns
        -------
        ReferenceSample
            ``angle_rad``, ``rate_rad_s``, ``accel_rad_s2``, each (N, 2).
        """
        t = _times(t_s, n_batch)
        n = t.shape[0]
        if self.params.type == "hold":
            return ReferenceSample(np.tile(self._final, (n, 1)), np.zeros((n, 2)), np.zeros((n, 2)))
        T = self.params.rise_time_s
        a = self.coefficients
        tc = np.clip(t, 0.0, T)[:, None]
        angle = a[0] + tc * (a[1] + tc * (a[2] + tc * (a[3] + tc * a[4])))
        rate = a[1] + tc * (2.0 * a[2] + tc * (3.0 * a[3] + tc * 4.0 * a[4]))
        accel = 2.0 * a[2] + tc * (6.0 * a[3] + tc * 12.0 * a[4])
        after = (t > T)[:, None]
        before = (t < 0.0)[:, None]
        angle = np.where(after, self._final, angle)
        rate = np.where(after | before, 0.0, rate)
        accel = np.where(after | before, 0.0, accel)
        return ReferenceSample(angle, rate, accel)


def make_reference(flat: Mapping[str, Any]) -> QuarticReference:
    """Reference trajectory from the ``isp_swing_table`` parameters."""
    return QuarticReference.from_params(flat)
