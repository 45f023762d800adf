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
    "CONTROLLER_STYLES",
    "LOG_PANEL",
    "MC_BINS",
    "PAPER_CONTROLLER",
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
_FIGSIZE_TWO = (8.0, 5.6)
_DPI = 110

#: The paper's controller, drawn last (on top) in every figure.
PAPER_CONTROLLER = "bsmc_nn"

#: Colour and dashes of each controller. The widths come from the drawing order
#: (:func:`_draw_order`): the first drawn is the widest, each next one narrower, the
#: paper's controller last, narrowest and solid, so that where curves coincide each one
#: still shows beside the one above it.
CONTROLLER_STYLES: dict[str, dict[str, Any]] = {
    "bsmc_nn": {"color": "tab:red", "ls": "-"},
    "bsmc": {"color": "tab:blue", "ls": "--"},
    "smc": {"color": "tab:green", "ls": "-."},
    "pid": {"color": "tab:orange", "ls": (0, (3, 1.5))},
    "adrc": {"color": "tab:purple", "ls": (0, (6, 2, 1, 2))},
}
#: Width of the top curve [pt] and what each curve below it adds.
_LW_TOP = 1.0
_LW_STEP = 0.8

#: Quantities whose magnitudes differ by decades between controllers: a second panel shows
#: their absolute value on a log scale.
LOG_PANEL: tuple[str, ...] = ("tracking_error", "rate_error")


def _label(controller: str) -> str:
    return CONTROLLER_LABELS.get(controller, controller)


def _draw_order(controllers: Sequence[str]) -> list[tuple[int, str, dict[str, Any]]]:
    """(z order, controller, line style): the others first, the paper's controller last
    (on top); widths narrow towards the top."""
    rest = [c for c in controllers if c != PAPER_CONTROLLER]
    ordered = rest + [c for c in controllers if c == PAPER_CONTROLLER]
    n = len(ordered)
    out = []
    for i, ctrl in enumerate(ordered):
        style = dict(CONTROLLER_STYLES.get(ctrl, {}))
        style["lw"] = _LW_TOP + _LW_STEP * (n - 1 - i)
        out.append((3 + i, ctrl, style))
    return out


def _legend(ax: Any, controllers: Sequence[str], extra: Sequence[Any] = ()) -> None:
    """Legend in the order the controllers were given (the paper's first), not drawn."""
    handles, labels = ax.get_legend_handles_labels()
    by_label = dict(zip(labels, handles, strict=True))
    names = [*extra, *(_label(c) for c in controllers)]
    keep = [n for n in names if n in by_label]
    ax.legend([by_label[n] for n in keep], keep, loc="best", fontsize="small")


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
    Each controller has its own colour and dashes (:data:`CONTROLLER_STYLES`), the paper's
    controller is drawn on top; the error figures (:data:`LOG_PANEL`) add a panel with the
    absolute error on a log scale, where a controller decades better than the others is
    not a flat line at zero.
    """
    if not results:
        raise ValueError("plot_axis needs at least one result")
    name = AXES[axis]
    first = next(iter(results.values()))
    controllers = list(results)
    paths = []
    for quantity, (title, ylabel, scale) in QUANTITIES.items():
        two = quantity in LOG_PANEL
        if two:
            fig, (ax, ax_log) = plt.subplots(
                2, 1, figsize=_FIGSIZE_TWO, sharex=True, height_ratios=(3, 2)
            )
        else:
            fig, ax = plt.subplots(figsize=_FIGSIZE)
        if quantity == "angle":
            ref = first.reference_rad[member, :, axis] * scale
            ax.plot(first.t_s, ref, "k--", lw=1.0, label="reference", zorder=2)
        for z, ctrl, style in _draw_order(controllers):
            res = results[ctrl]
            y = _series(res, quantity, axis, member) * scale
            ax.plot(res.t_s, y, label=_label(ctrl), zorder=z, **style)
            if two:
                ax_log.semilogy(res.t_s, np.maximum(np.abs(y), 1e-9), zorder=z, **style)
        if quantity == "torque":
            for sign in (1.0, -1.0):
                ax.axhline(sign * first.torque_limit_nm, color="0.5", lw=0.8, ls=":")
        ax.set_title(f"{title}, {name} ({first.scenario})")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        _legend(ax, controllers, extra=["reference"])
        bottom = ax
        if two:
            ax_log.set_ylabel(f"|{ylabel.split(' (')[0]}| (log)")
            ax_log.grid(True, which="both", alpha=0.3)
            _log_limits(
                ax_log, [_series(r, quantity, axis, member) * scale for r in results.values()]
            )
            bottom = ax_log
        bottom.set_xlabel("time (s)")
        paths.append(_save(fig, out_dir / f"{name}_{quantity}.png"))
    return paths


def _log_limits(ax: Any, series: Sequence[FloatArray]) -> None:
    """Log axis from a little below the smallest controller's typical level to the top."""
    mags = [np.abs(y[np.isfinite(y)]) for y in series]
    top = max((float(m.max()) for m in mags if m.size), default=1.0)
    floors = [float(np.percentile(m, 10.0)) for m in mags if m.size]
    floor = min((f for f in floors if f > 0.0), default=top * 1e-6)
    ax.set_ylim(max(floor / 10.0, top * 1e-8), top * 2.0)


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


#: Monte Carlo figures draw at most about this many time bins (a figure is ~800 px wide).
MC_BINS = 500


def _binned(
    t_s: FloatArray, lo: FloatArray, med: FloatArray, hi: FloatArray, n_bins: int
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, float]:
    """Envelope per time bin (p5 minimum, median mean, p95 maximum) and the bin width [s].

    A 1 kHz band over many seconds is drawn as its envelope at the figure's resolution
    anyway; binning draws that envelope without the aliasing flicker that hides medians.
    """
    k = max(1, len(t_s) // max(n_bins, 1))
    if k == 1:
        dt = float(t_s[1] - t_s[0]) if len(t_s) > 1 else 0.0
        return t_s, lo, med, hi, dt
    m = (len(t_s) // k) * k

    def bins(x: FloatArray) -> FloatArray:
        return x[:m].reshape(-1, k)

    t_b = bins(t_s).mean(axis=1)
    return (
        t_b,
        bins(lo).min(axis=1),
        bins(med).mean(axis=1),
        bins(hi).max(axis=1),
        float(t_s[k] - t_s[0]),
    )


def plot_monte_carlo(
    results: Mapping[str, SimResult],
    axis: int,
    out_dir: Path,
    quantities: Sequence[str] = ("tracking_error", "rate"),
    steady_from_s: float = 0.0,
) -> list[Path]:
    """Median and p5-p95 band over the members: ``<axis>_mc_<quantity>.png``.

    The y axis is scaled on the steady part ``t >= steady_from_s`` (the metrics window:
    the acquisition transient before it would otherwise set the scale and flatten the
    bands being compared); the transient runs off the axis, the window start is marked.
    Bands are drawn first (each outlined), the medians over all of them, the paper's
    controller on top of each. Long runs are drawn per time bin (:data:`MC_BINS`
    bins: the band's envelope and the median's mean in each), said in the title.
    """
    name = AXES[axis]
    controllers = list(results)
    paths = []
    for quantity in quantities:
        title, ylabel, scale = QUANTITIES[quantity]
        fig, ax = plt.subplots(figsize=_FIGSIZE)
        lows: list[float] = []
        highs: list[float] = []
        bin_s = 0.0
        order = _draw_order(controllers)
        top = 3 + len(order)
        for z, ctrl, style in order:
            res = results[ctrl]
            x = np.stack([_series(res, quantity, axis, m) for m in range(res.n_batch)]) * scale
            lo, med, hi = np.percentile(x, [5.0, 50.0, 95.0], axis=0)
            t_b, lo, med, hi, bin_s = _binned(res.t_s, lo, med, hi, MC_BINS)
            paper = ctrl == PAPER_CONTROLLER
            (line,) = ax.plot(t_b, med, label=_label(ctrl), zorder=top + z, **style)
            color = line.get_color()
            ax.fill_between(t_b, lo, hi, color=color, alpha=0.25 if paper else 0.15, lw=0, zorder=z)
            # every band outlined: one under another still shows its extent
            for edge in (lo, hi):
                ax.plot(t_b, edge, color=color, lw=0.9 if paper else 0.7, zorder=z + 0.5)
            steady = t_b >= steady_from_s
            if np.any(steady):
                lows.append(float(np.min(lo[steady])))
                highs.append(float(np.max(hi[steady])))
        first = next(iter(results.values()))
        head = f"{title}, {name}: median and p5-p95 of {first.n_batch} members ({first.scenario})"
        notes = []
        if lows and steady_from_s > 0.0:
            lo_all, hi_all = min(lows), max(highs)
            pad = 0.08 * (hi_all - lo_all) or 1e-9
            ax.set_ylim(lo_all - pad, hi_all + pad)
            ax.axvline(steady_from_s, color="0.4", lw=0.8, ls=":")
            notes.append(f"y scaled on t >= {steady_from_s:g} s")
        if len(first.t_s) > 2 * MC_BINS:
            notes.append(f"per {bin_s * 1e3:.0f} ms bin")
        ax.set_title(head + ("\n" + ", ".join(notes) if notes else ""), fontsize="medium")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        _legend(ax, controllers)
        paths.append(_save(fig, out_dir / f"{name}_mc_{quantity}.png"))
    return paths
