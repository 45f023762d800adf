"""Paper-style figures of ``isp-sim`` runs (Figs. 5-8 of the paper), matplotlib Agg.

One PNG per quantity and axis, controllers overlaid: LOS angle against the reference,
LOS rate, tracking error, rate error (LOS rate minus reference rate), motor torque
(applied, with the drive limit). Sweep runs add the isolation curve; Monte Carlo runs
plot the p5-p95 band and the median over the members.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only, never a display (before pyplot is imported)

import matplotlib.pyplot as plt
import numpy as np
from numpy.typing import NDArray

from ..metrics import IsolationCurve
from ..simulation import AXES, SimResult

__all__ = [
    "CONTROLLER_LABELS",
    "QUANTITIES",
    "plot_axis",
    "plot_isolation",
    "plot_monte_carlo",
]

FloatArray = NDArray[np.float64]

#: Legend label of each controller type.
CONTROLLER_LABELS: dict[str, str] = {
    "bsmc_nn": "BSMC-NN",
    "bsmc": "BSMC",
    "smc": "SMC",
    "pid": "PID",
    "adrc": "ADRC",
}

#: File suffix -> (title, y label, scale to the plotted unit).
QUANTITIES: dict[str, tuple[str, str, float]] = {
    "angle": ("LOS angle", "angle (mrad)", 1e3),
    "rate": ("LOS angular rate", "rate (mrad/s)", 1e3),
    "tracking_error": ("Tracking error", "error (mrad)", 1e3),
    "rate_error": ("Rate error", "rate error (mrad/s)", 1e3),
    "torque": ("Motor torque (applied)", "torque (N m)", 1.0),
}

_FIGSIZE = (8.0, 3.6)
_DPI = 110


def _label(controller: str) -> str:
    return CONTROLLER_LABELS.get(controller, controller)


def _series(result: SimResult, quantity: str, axis: int, member: int) -> FloatArray:
    if quantity == "angle":
        return result.los_angle_rad[member, :, axis]
    if quantity == "rate":
        return result.los_rate_rad_s[member, :, axis]
    if quantity == "tracking_error":
        return result.los_angle_rad[member, :, axis] - result.reference_rad[member, :, axis]
    if quantity == "rate_error":
        return result.los_rate_rad_s[member, :, axis] - result.reference_rate_rad_s[member, :, axis]
    if quantity == "torque":
        return result.torque_applied_nm[member, :, axis]
    raise ValueError(f"unknown quantity {quantity!r}")


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=_DPI)
    plt.close(fig)
    return path


def plot_axis(
    results: Mapping[str, SimResult], axis: int, out_dir: Path, member: int = 0
) -> list[Path]:
    """Figures of one axis (0 elevation, 1 azimuth), every controller overlaid.

    Writes ``<axis>_<quantity>.png`` for each of :data:`QUANTITIES`; returns the paths.
    """
    if not results:
        raise ValueError("plot_axis needs at least one result")
    name = AXES[axis]
    first = next(iter(results.values()))
    paths = []
    for quantity, (title, ylabel, scale) in QUANTITIES.items():
        fig, ax = plt.subplots(figsize=_FIGSIZE)
        if quantity == "angle":
            ref = first.reference_rad[member, :, axis] * scale
            ax.plot(first.t_s, ref, "k--", lw=1.0, label="reference")
        for ctrl, res in results.items():
            ax.plot(
                res.t_s, _series(res, quantity, axis, member) * scale, lw=0.9, label=_label(ctrl)
            )
        if quantity == "torque":
            for sign in (1.0, -1.0):
                ax.axhline(sign * first.torque_limit_nm, color="0.5", lw=0.8, ls=":")
        ax.set_title(f"{title}, {name} ({first.scenario})")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
        paths.append(_save(fig, out_dir / f"{name}_{quantity}.png"))
    return paths


def plot_isolation(
    curves: Mapping[str, IsolationCurve], axis: int, out_dir: Path, scenario: str
) -> Path:
    """Isolation (dB) against frequency per controller (member 0): ``<axis>_isolation.png``."""
    fig, ax = plt.subplots(figsize=_FIGSIZE)
    for ctrl, curve in curves.items():
        ax.semilogx(curve.frequency_hz, curve.isolation_db[0], "o-", ms=3, label=_label(ctrl))
    ax.set_title(f"Disturbance isolation, {AXES[axis]} ({scenario})")
    ax.set_xlabel("base frequency (Hz)")
    ax.set_ylabel("|LOS rate| / |base rate| (dB)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return _save(fig, out_dir / f"{AXES[axis]}_isolation.png")


def plot_monte_carlo(
    results: Mapping[str, SimResult],
    axis: int,
    out_dir: Path,
    quantities: Sequence[str] = ("tracking_error", "rate"),
) -> list[Path]:
    """Median and p5-p95 band over the members: ``<axis>_mc_<quantity>.png``."""
    name = AXES[axis]
    paths = []
    for quantity in quantities:
        title, ylabel, scale = QUANTITIES[quantity]
        fig, ax = plt.subplots(figsize=_FIGSIZE)
        for ctrl, res in results.items():
            x = np.stack([_series(res, quantity, axis, m) for m in range(res.n_batch)]) * scale
            lo, med, hi = np.percentile(x, [5.0, 50.0, 95.0], axis=0)
            (line,) = ax.plot(res.t_s, med, lw=0.9, label=f"{_label(ctrl)} median")
            ax.fill_between(res.t_s, lo, hi, color=line.get_color(), alpha=0.25, lw=0)
        first = next(iter(results.values()))
        ax.set_title(f"{title}, {name}: p5-p95 of {first.n_batch} members ({first.scenario})")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
        paths.append(_save(fig, out_dir / f"{name}_mc_{quantity}.png"))
    return paths
