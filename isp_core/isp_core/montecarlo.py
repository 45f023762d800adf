"""Monte Carlo over plant parameters: seeded per-member factors and metric percentiles.

A Monte Carlo run is one batched :func:`isp_core.simulation.simulate` call: member ``i``
of the batch gets its own plant/nominal factors (inertia, friction, imbalance), drawn
from ``member_rng(scenario.seed, STREAM_MONTE_CARLO, i)``, so member ``i`` alone
(``simulate(..., n_batch=1, members=[i], perturbation=draw_perturbation(..., [i]))``)
reproduces row ``i`` of the batch exactly. Sensor noise is seeded per member the same
way by the sensor models.

Parameters (``config/monte_carlo.yaml``, section ``isp_plant``)::

    monte_carlo.members                  default member count
    monte_carlo.distribution             uniform | normal
    monte_carlo.<factor>_range           [low, high] of each factor

``uniform``: ``x = low + (high - low) u``; ``normal``: a normal of mean
``(low + high) / 2`` and standard deviation ``(high - low) / 4`` truncated at
``low`` and ``high`` (+-2 sigma), drawn by inverting its CDF at the same uniform ``u``.
The drawn factors replace the scenario's single ``plant.perturbation.*`` values.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from scipy.special import ndtr, ndtri

from .config import ConfigError, ParamSpec, validate_params
from .plant import Perturbation
from .sensors import member_rng

__all__ = [
    "FACTOR_NAMES",
    "PARAM_SPECS",
    "STREAM_MONTE_CARLO",
    "MonteCarloParams",
    "draw_perturbation",
]

FloatArray = NDArray[np.float64]

#: Random stream of the Monte Carlo factors (sensors use 1-3: gyro, encoder, road).
STREAM_MONTE_CARLO = 4

#: Perturbed factors, in draw order (the fields of :class:`Perturbation`).
FACTOR_NAMES: tuple[str, ...] = Perturbation._fields

#: Truncation of the normal distribution, in standard deviations each side.
_NORMAL_HALF_WIDTH_SIGMA = 2.0

# Spec ranges of the factors follow plant.OWN_PARAM_SPECS (plant.perturbation.*).
_FACTOR_LIMITS: dict[str, tuple[float, float]] = {
    "inertia_factor": (0.1, 10.0),
    "friction_factor": (0.0, 10.0),
    "imbalance_factor": (0.0, 10.0),
}

PARAM_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "monte_carlo.members",
        "integer",
        "members of a Monte Carlo run when --monte-carlo has no number [-]",
        min_value=1,
        max_value=1_000_000,
    ),
    ParamSpec(
        "monte_carlo.distribution",
        "string",
        "distribution of each factor between its low and high value",
        choices=("uniform", "normal"),
    ),
    *(
        ParamSpec(
            f"monte_carlo.{name}_range",
            "double_array",
            f"[low, high] of plant.perturbation.{name} over the members [-]",
            min_value=lo,
            max_value=hi,
            length=2,
        )
        for name, (lo, hi) in _FACTOR_LIMITS.items()
    ),
)


@dataclass(frozen=True)
class MonteCarloParams:
    """Monte Carlo spreads.

    Attributes
    ----------
    members : int
        Default member count.
    distribution : {"uniform", "normal"}
    ranges : dict of str to (float, float)
        ``[low, high]`` per factor name (:data:`FACTOR_NAMES`).
    """

    members: int
    distribution: Literal["uniform", "normal"]
    ranges: dict[str, tuple[float, float]]

    @classmethod
    def from_params(cls, flat: Mapping[str, Any]) -> MonteCarloParams:
        """Build from the ``monte_carlo.*`` entries of ``flat`` (others are ignored).

        Raises
        ------
        ConfigError
            Missing, unknown or invalid ``monte_carlo.*`` names, or ``low > high``.
        """
        own = {k: v for k, v in flat.items() if k.startswith("monte_carlo.")}
        p = validate_params(own, PARAM_SPECS)
        ranges: dict[str, tuple[float, float]] = {}
        for name in FACTOR_NAMES:
            lo, hi = p[f"monte_carlo.{name}_range"]
            if lo > hi:
                raise ConfigError(f"monte_carlo.{name}_range: low {lo} exceeds high {hi}")
            ranges[name] = (float(lo), float(hi))
        dist: Literal["uniform", "normal"] = (
            "normal" if p["monte_carlo.distribution"] == "normal" else "uniform"
        )
        return cls(int(p["monte_carlo.members"]), dist, ranges)

    def quantile(self, name: str, u: FloatArray) -> FloatArray:
        """Factor ``name`` at uniform variates ``u`` in [0, 1) (the inverse CDF)."""
        lo, hi = self.ranges[name]
        if self.distribution == "uniform":
            return np.asarray(lo + (hi - lo) * u, dtype=np.float64)
        k = _NORMAL_HALF_WIDTH_SIGMA
        mean, sigma = 0.5 * (lo + hi), 0.25 * (hi - lo)
        c_lo, c_hi = ndtr(-k), ndtr(k)
        x = mean + sigma * ndtri(c_lo + (c_hi - c_lo) * u)
        # ndtri rounding can step a hair outside the cut at u = 0
        return np.asarray(np.clip(x, lo, hi), dtype=np.float64)


def draw_perturbation(params: MonteCarloParams, seed: int, members: Sequence[int]) -> Perturbation:
    """Per-member plant factors of the given members (reproducible per member).

    Parameters
    ----------
    params : MonteCarloParams
    seed : int
        ``scenario.seed``.
    members : sequence of int
        Member indices; row ``j`` of the result belongs to ``members[j]``.

    Returns
    -------
    Perturbation
        Each field shape (len(members),).
    """
    if len(members) < 1:
        raise ValueError("draw_perturbation needs at least one member")
    u = np.empty((len(members), len(FACTOR_NAMES)))
    for j, m in enumerate(members):
        if m < 0:
            raise ValueError(f"member indices must be >= 0, got {m}")
        # one draw of all factors per member, in a fixed order: member i's factors do
        # not depend on which other members run with it
        u[j] = member_rng(seed, STREAM_MONTE_CARLO, int(m)).uniform(size=len(FACTOR_NAMES))
    return Perturbation(*(params.quantile(name, u[:, i]) for i, name in enumerate(FACTOR_NAMES)))
