"""Performance metrics of one LOS axis, one code path for every data source.

Every metric is defined once in ``docs/METRICS.md`` (formula, unit, window). Inputs are
sampled time series, one axis (elevation or azimuth), shape (T,) for one run or (N, T)
for a batch; samples are taken as uniformly spaced (sample means), bag data is resampled
onto a uniform grid before it gets here. "Window" means ``t >= t_0 + transient_s`` (the
paper reports RMS values "after 1 s"); effort and saturation use the whole run, with
each sample held for its interval (zero-order hold, as the drive holds the command).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from typing import Any, NamedTuple, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .kinematics import JOINT_NAMES

__all__ = [
    "TABLE2_ROWS",
    "IsolationCurve",
    "IsolationSpec",
    "Metrics",
    "RunSeries",
    "axis_metrics",
    "compute_metrics",
    "compute_metrics_batch",
    "default_transient_s",
    "format_table",
    "isolation_curve",
    "percentiles",
    "sine_amplitude",
    "window_start_s",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Metrics:
    """Metrics of one run and one axis (see ``docs/METRICS.md``); None = not computable."""

    duration_s: float
    window_start_s: float
    tracking_error_peak_total_mrad: float
    tracking_error_peak_mrad: float
    tracking_error_rms_mrad: float
    los_angle_rms_mrad: float
    los_angle_ptp_mrad: float
    los_rate_peak_mrad_s: float
    los_rate_rms_mrad_s: float
    los_rate_ptp_mrad_s: float
    saturation_time_s: float | None
    saturation_pct: float | None
    torque_rms_nm: float | None
    torque_peak_nm: float | None
    torque_sq_integral_nm2_s: float | None
    torque_abs_integral_nm_s: float | None
    disturbance_hz: float | None
    los_rate_amplitude_mrad_s: float | None
    base_rate_amplitude_mrad_s: float | None
    isolation_db: float | None
    isolation_broadband_db: float | None = None

    def to_dict(self) -> dict[str, float | None]:
        """Field name -> value."""
        return asdict(self)


#: Rows of the paper's Table 2 (tracking error and angle velocity, max and RMS), labels.
TABLE2_ROWS: tuple[tuple[str, str], ...] = (
    ("tracking_error_peak_mrad", "Tracking angle error, absolute maximum (mrad)"),
    ("tracking_error_rms_mrad", "Tracking angle error, RMS (mrad)"),
    ("los_rate_peak_mrad_s", "Angle velocity, absolute maximum (mrad/s)"),
    ("los_rate_rms_mrad_s", "Angle velocity, RMS (mrad/s)"),
)

_EXTRA_ROWS: tuple[tuple[str, str], ...] = (
    ("tracking_error_peak_total_mrad", "Tracking angle error, max incl. transient (mrad)"),
    ("los_angle_rms_mrad", "LOS angle, RMS (mrad)"),
    ("los_angle_ptp_mrad", "LOS angle, peak-to-peak (mrad)"),
    ("los_rate_ptp_mrad_s", "Angle velocity, peak-to-peak (mrad/s)"),
    ("saturation_time_s", "Time in saturation (s)"),
    ("saturation_pct", "Time in saturation (%)"),
    ("torque_rms_nm", "Torque, RMS (N m)"),
    ("torque_sq_integral_nm2_s", "Integral of torque^2 (N^2 m^2 s)"),
    ("isolation_db", "Isolation at the disturbance frequency (dB)"),
    ("isolation_broadband_db", "Isolation, broadband RMS LOS rate / RMS base rate (dB)"),
)


def _as_2d(x: ArrayLike, name: str, n: int | None, t_len: int) -> FloatArray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != t_len:
        raise ValueError(f"{name} must have shape (T,) or (N, T) with T = {t_len}, got {a.shape}")
    if n is not None and a.shape[0] not in (1, n):
        raise ValueError(f"{name} has batch size {a.shape[0]}, expected 1 or {n}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains non-finite values")
    if n is not None and a.shape[0] == 1 and n > 1:
        a = np.repeat(a, n, axis=0)
    return a


def _check_time(t_s: ArrayLike) -> FloatArray:
    t = np.asarray(t_s, dtype=np.float64)
    if t.ndim != 1 or t.shape[0] < 2:
        raise ValueError(f"t_s must have shape (T,) with T >= 2, got {t.shape}")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0.0):
        raise ValueError("t_s must be finite and strictly increasing")
    return t


def _hold_durations(t: FloatArray) -> FloatArray:
    """Interval each sample is held: ``t_{k+1} - t_k``; the last one gets the median step."""
    d = np.diff(t)
    return np.append(d, np.median(d))


def sine_amplitude(
    t_s: ArrayLike, x: ArrayLike, frequency_hz: float, t_start_s: float, t_end_s: float
) -> FloatArray:
    """Amplitude of the ``frequency_hz`` component by a least-squares sine fit.

    Fits ``x = a cos(w t) + b sin(w t) + c`` to the samples in the longest span of whole
    periods starting at ``t_start_s`` and ending no later than ``t_end_s`` nor the end
    of the last sample's interval; returns
    ``hypot(a, b)``. Over whole periods of uniform samples this equals the single-bin DFT.

    Parameters
    ----------
    t_s : array_like, shape (T,)
    x : array_like, shape (T,) or (N, T)
    frequency_hz, t_start_s, t_end_s : float

    Returns
    -------
    ndarray, shape (N,)
        Amplitude in the unit of ``x``.

    Raises
    ------
    ValueError
        If the span holds less than one whole period or too few samples.
    """
    t = _check_time(t_s)
    xs = _as_2d(x, "x", None, t.shape[0])
    if not frequency_hz > 0.0:
        raise ValueError(f"frequency_hz must be > 0, got {frequency_hz}")
    step = float(np.median(np.diff(t)))
    # The last sample covers [t_last, t_last + step): a 1 kHz run to 5.999 s holds 5 s.
    t_last = float(t[-1]) + step
    n_periods = math.floor((min(t_end_s, t_last) - t_start_s) * frequency_hz + 1e-9)
    if n_periods < 1:
        raise ValueError(
            f"sine fit at {frequency_hz} Hz needs one whole period in [{t_start_s}, {t_end_s}] s"
        )
    t_stop = t_start_s + n_periods / frequency_hz
    m = (t >= t_start_s - 1e-9 * step) & (t < t_stop - 0.5 * step)
    if np.count_nonzero(m) < 4:
        raise ValueError(f"sine fit at {frequency_hz} Hz: fewer than 4 samples in the window")
    w = 2.0 * math.pi * frequency_hz
    tw = t[m]
    design = np.stack([np.cos(w * tw), np.sin(w * tw), np.ones_like(tw)], axis=1)
    coef, *_ = np.linalg.lstsq(design, xs[:, m].T, rcond=None)
    return np.asarray(np.hypot(coef[0], coef[1]), dtype=np.float64)


def _metric_arrays(
    t_s: ArrayLike,
    los_angle_rad: ArrayLike,
    reference_rad: ArrayLike,
    los_rate_rad_s: ArrayLike,
    torque_cmd_nm: ArrayLike | None,
    torque_applied_nm: ArrayLike | None,
    torque_limit_nm: float | None,
    base_rate_rad_s: ArrayLike | None,
    transient_s: float,
    disturbance_hz: float | None,
) -> tuple[int, dict[str, Any]]:
    t = _check_time(t_s)
    T = t.shape[0]
    ang = _as_2d(los_angle_rad, "los_angle_rad", None, T)
    n = ang.shape[0]
    ref = _as_2d(reference_rad, "reference_rad", n, T)
    rate = _as_2d(los_rate_rad_s, "los_rate_rad_s", n, T)
    if not transient_s >= 0.0:
        raise ValueError(f"transient_s must be >= 0, got {transient_s}")
    t_a = float(t[0]) + transient_s
    win = t >= t_a - 1e-12
    if np.count_nonzero(win) < 2:
        raise ValueError(f"no samples after the {transient_s} s transient (run ends {t[-1]} s)")
    hold = _hold_durations(t)
    duration = float(hold.sum())
    err = ang - ref
    out: dict[str, Any] = {
        "duration_s": np.full(n, duration),
        "window_start_s": np.full(n, t_a),
        "tracking_error_peak_total_mrad": 1e3 * np.max(np.abs(err), axis=1),
        "tracking_error_peak_mrad": 1e3 * np.max(np.abs(err[:, win]), axis=1),
        "tracking_error_rms_mrad": 1e3 * np.sqrt(np.mean(err[:, win] ** 2, axis=1)),
        "los_angle_rms_mrad": 1e3 * np.sqrt(np.mean(ang[:, win] ** 2, axis=1)),
        "los_angle_ptp_mrad": 1e3 * np.ptp(ang[:, win], axis=1),
        "los_rate_peak_mrad_s": 1e3 * np.max(np.abs(rate[:, win]), axis=1),
        "los_rate_rms_mrad_s": 1e3 * np.sqrt(np.mean(rate[:, win] ** 2, axis=1)),
        "los_rate_ptp_mrad_s": 1e3 * np.ptp(rate[:, win], axis=1),
    }
    cmd = None if torque_cmd_nm is None else _as_2d(torque_cmd_nm, "torque_cmd_nm", n, T)
    app = (
        None if torque_applied_nm is None else _as_2d(torque_applied_nm, "torque_applied_nm", n, T)
    )
    if torque_limit_nm is not None and (cmd is not None or app is not None):
        if not torque_limit_nm > 0.0:
            raise ValueError(f"torque_limit_nm must be > 0, got {torque_limit_nm}")
        # Saturated: the command exceeds the drive limit (or, without it, the applied
        # torque sits on the limit).
        if cmd is not None:
            sat = np.abs(cmd) > torque_limit_nm
        else:
            assert app is not None
            sat = np.abs(app) >= torque_limit_nm * (1.0 - 1e-9)
        out["saturation_time_s"] = sat @ hold
        out["saturation_pct"] = 100.0 * out["saturation_time_s"] / duration
    else:
        out["saturation_time_s"] = out["saturation_pct"] = None
    tq = app if app is not None else cmd
    if tq is not None:
        out["torque_rms_nm"] = np.sqrt((tq**2) @ hold / duration)
        out["torque_peak_nm"] = np.max(np.abs(tq), axis=1)
        out["torque_sq_integral_nm2_s"] = (tq**2) @ hold
        out["torque_abs_integral_nm_s"] = np.abs(tq) @ hold
    else:
        for k in ("torque_rms_nm", "torque_peak_nm", "torque_sq_integral_nm2_s"):
            out[k] = None
        out["torque_abs_integral_nm_s"] = None
    out["disturbance_hz"] = None if disturbance_hz is None else np.full(n, float(disturbance_hz))
    out["los_rate_amplitude_mrad_s"] = None
    out["base_rate_amplitude_mrad_s"] = None
    out["isolation_db"] = None
    out["isolation_broadband_db"] = None
    if base_rate_rad_s is not None:
        # every frequency at once: what reaches the LOS of all the base motion does
        base_all = _as_2d(base_rate_rad_s, "base_rate_rad_s", n, T)
        rms_base = np.sqrt(np.mean(base_all[:, win] ** 2, axis=1))
        if np.all(rms_base > 0.0):
            rms_los = np.sqrt(np.mean(rate[:, win] ** 2, axis=1))
            out["isolation_broadband_db"] = 20.0 * np.log10(np.maximum(rms_los, 1e-300) / rms_base)
    if disturbance_hz is not None:
        t_end = float(t[-1]) + float(hold[-1])
        a_los = sine_amplitude(t, rate, disturbance_hz, t_a, t_end)
        out["los_rate_amplitude_mrad_s"] = 1e3 * a_los
        if base_rate_rad_s is not None:
            base = _as_2d(base_rate_rad_s, "base_rate_rad_s", n, T)
            a_base = sine_amplitude(t, base, disturbance_hz, t_a, t_end)
            if np.any(a_base <= 0.0):
                raise ValueError(f"base rate has no component at {disturbance_hz} Hz")
            out["base_rate_amplitude_mrad_s"] = 1e3 * a_base
            out["isolation_db"] = 20.0 * np.log10(np.maximum(a_los, 1e-300) / a_base)
    return n, out


def _runs(n: int, arrays: Mapping[str, Any]) -> list[Metrics]:
    out = []
    for i in range(n):
        values: dict[str, Any] = {
            k: (None if v is None else float(v[i])) for k, v in arrays.items()
        }
        out.append(Metrics(**values))
    return out


def compute_metrics(
    t_s: ArrayLike,
    los_angle_rad: ArrayLike,
    reference_rad: ArrayLike,
    los_rate_rad_s: ArrayLike,
    torque_cmd_nm: ArrayLike | None = None,
    torque_applied_nm: ArrayLike | None = None,
    torque_limit_nm: float | None = None,
    base_rate_rad_s: ArrayLike | None = None,
    transient_s: float = 1.0,
    disturbance_hz: float | None = None,
) -> Metrics:
    """Metrics of one run, one axis (definitions in ``docs/METRICS.md``).

    Parameters
    ----------
    t_s : array_like, shape (T,)
        Sample times [s], strictly increasing (uniform spacing assumed for means).
    los_angle_rad : array_like, shape (T,) or (1, T)
        LOS angle in G [rad].
    reference_rad : array_like, shape (T,) or (1, T)
        Reference angle [rad].
    los_rate_rad_s : array_like, shape (T,) or (1, T)
        LOS inertial rate [rad/s] (the gyro axis of this loop).
    torque_cmd_nm, torque_applied_nm : array_like, optional
        Commanded and applied (drive-limited) torque [N m].
    torque_limit_nm : float, optional
        Drive limit [N m] (saturation metrics need it).
    base_rate_rad_s : array_like, optional
        Base rate about the disturbance axis [rad/s] (isolation needs it).
    transient_s : float
        Window start after the first sample [s].
    disturbance_hz : float, optional
        Frequency of the isolation metric [Hz].

    Returns
    -------
    Metrics
    """
    n, arrays = _metric_arrays(
        t_s,
        los_angle_rad,
        reference_rad,
        los_rate_rad_s,
        torque_cmd_nm,
        torque_applied_nm,
        torque_limit_nm,
        base_rate_rad_s,
        transient_s,
        disturbance_hz,
    )
    if n != 1:
        raise ValueError(f"compute_metrics takes one run, got N = {n}; use compute_metrics_batch")
    return _runs(1, arrays)[0]


def compute_metrics_batch(
    t_s: ArrayLike,
    los_angle_rad: ArrayLike,
    reference_rad: ArrayLike,
    los_rate_rad_s: ArrayLike,
    torque_cmd_nm: ArrayLike | None = None,
    torque_applied_nm: ArrayLike | None = None,
    torque_limit_nm: float | None = None,
    base_rate_rad_s: ArrayLike | None = None,
    transient_s: float = 1.0,
    disturbance_hz: float | None = None,
) -> list[Metrics]:
    """Per-run metrics of a batch; signals (N, T) (or (T,) shared by all runs).

    Same arguments and definitions as :func:`compute_metrics`, computed vectorised.
    """
    n, arrays = _metric_arrays(
        t_s,
        los_angle_rad,
        reference_rad,
        los_rate_rad_s,
        torque_cmd_nm,
        torque_applied_nm,
        torque_limit_nm,
        base_rate_rad_s,
        transient_s,
        disturbance_hz,
    )
    return _runs(n, arrays)


class IsolationCurve(NamedTuple):
    """Stepped-sine isolation: per frequency F and run N."""

    frequency_hz: FloatArray  # (F,)
    los_rate_amplitude_rad_s: FloatArray  # (N, F)
    base_rate_amplitude_rad_s: FloatArray  # (N, F)
    isolation_db: FloatArray  # (N, F)


def isolation_curve(
    t_s: ArrayLike,
    los_rate_rad_s: ArrayLike,
    base_rate_rad_s: ArrayLike,
    segments: Sequence[Any],
) -> IsolationCurve:
    """Isolation ``20 log10(|LOS rate| / |base rate|)`` per stepped-sine segment.

    Parameters
    ----------
    t_s : array_like, shape (T,)
    los_rate_rad_s, base_rate_rad_s : array_like, shape (T,) or (N, T)
    segments : sequence
        ``(frequency_hz, t_start_s, t_end_s)`` tuples or objects with those attributes
        (``SweepProfile.segments()``); the fit uses whole periods inside each window.
    """
    t = _check_time(t_s)
    los = _as_2d(los_rate_rad_s, "los_rate_rad_s", None, t.shape[0])
    base = _as_2d(base_rate_rad_s, "base_rate_rad_s", los.shape[0], t.shape[0])
    if not segments:
        raise ValueError("isolation_curve needs at least one segment")
    freqs, a_los, a_base = [], [], []
    for seg in segments:
        if hasattr(seg, "frequency_hz"):
            f, t0, t1 = seg.frequency_hz, seg.t_start_s, seg.t_end_s
        else:
            f, t0, t1 = seg
        freqs.append(float(f))
        a_los.append(sine_amplitude(t, los, f, t0, t1))
        ab = sine_amplitude(t, base, f, t0, t1)
        if np.any(ab <= 0.0):
            raise ValueError(f"base rate has no component at {f} Hz")
        a_base.append(ab)
    al = np.stack(a_los, axis=1)
    ab_ = np.stack(a_base, axis=1)
    return IsolationCurve(np.asarray(freqs), al, ab_, 20.0 * np.log10(np.maximum(al, 1e-300) / ab_))


def percentiles(
    runs: Sequence[Metrics], q: Sequence[float] = (5.0, 50.0, 95.0)
) -> dict[str, dict[str, float]]:
    """Percentiles over runs of every metric: ``{name: {"p5": .., "p50": .., "p95": ..}}``.

    Metrics that are None in every run are left out; None in only some runs is an error.
    """
    if not runs:
        raise ValueError("percentiles needs at least one Metrics")
    out: dict[str, dict[str, float]] = {}
    for f in fields(Metrics):
        vals = [getattr(r, f.name) for r in runs]
        if all(v is None for v in vals):
            continue
        if any(v is None for v in vals):
            raise ValueError(f"{f.name}: missing in some runs, cannot take percentiles")
        arr = np.asarray(vals, dtype=np.float64)
        out[f.name] = {f"p{p:g}": float(np.percentile(arr, p)) for p in q}
    return out


def format_table(
    named: Mapping[str, Metrics],
    rows: Sequence[str] | None = None,
    style: str = "markdown",
    digits: int = 3,
) -> str:
    """Side-by-side table in the form of the paper's Table 2 (rows metrics, columns runs).

    Parameters
    ----------
    named : mapping
        Column name (e.g. the controller) -> Metrics.
    rows : sequence of str, optional
        Metric field names; default :data:`TABLE2_ROWS` followed by the other metrics.
    style : {"markdown", "text"}
    digits : int
        Significant digits.
    """
    if not named:
        raise ValueError("format_table needs at least one column")
    labels = dict(TABLE2_ROWS + _EXTRA_ROWS)
    names = [f.name for f in fields(Metrics)]
    keys = list(rows) if rows is not None else [k for k, _ in TABLE2_ROWS + _EXTRA_ROWS]
    for k in keys:
        if k not in names:
            raise ValueError(f"unknown metric {k!r}")
    cols = list(named)
    body = []
    for k in keys:
        vals = [getattr(named[c], k) for c in cols]
        body.append([labels.get(k, k)] + ["-" if v is None else f"{v:.{digits}g}" for v in vals])
    head = ["Metric", *cols]
    if style == "markdown":
        lines = [
            "| " + " | ".join(head) + " |",
            "|" + "|".join(["---"] + ["---:"] * len(cols)) + "|",
        ]
        lines += ["| " + " | ".join(r) + " |" for r in body]
        return "\n".join(lines) + "\n"
    if style != "text":
        raise ValueError(f"style must be 'markdown' or 'text', got {style!r}")
    widths = [max(len(r[i]) for r in [head, *body]) for i in range(len(head))]

    def fmt_row(r: Sequence[str]) -> str:
        return "  ".join(
            (c.ljust(w) if i == 0 else c.rjust(w))
            for i, (c, w) in enumerate(zip(r, widths, strict=True))
        )

    lines = [fmt_row(head), "  ".join("-" * w for w in widths)] + [fmt_row(r) for r in body]
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- runs
def default_transient_s(params: Mapping[str, Any], duration_s: float) -> float:
    """Start of the metrics window when none is given [s]: the one rule of every tool.

    The end of the reference's transition, ``reference.rise_time_s`` (the paper's
    "after 1 s"); a run no longer than twice that (a quick check) is judged on its
    second half, ``0.5 * duration_s``.

    Parameters
    ----------
    params : mapping
        Flat parameters holding ``reference.rise_time_s`` (the swing table's).
    duration_s : float
        Length of the run [s].

    Raises
    ------
    ValueError
        ``reference.rise_time_s`` missing or not a number.
    """
    rise = params.get("reference.rise_time_s")
    if not isinstance(rise, int | float) or isinstance(rise, bool):
        raise ValueError("reference.rise_time_s: missing or not a number")
    return min(float(rise), 0.5 * float(duration_s))


def window_start_s(
    params: Mapping[str, Any], duration_s: float, transient_s: float | None = None
) -> float:
    """The metrics window start of a run [s]: ``transient_s`` if given, else the rule.

    Parameters
    ----------
    params : mapping
        Flat parameters (``reference.rise_time_s``), see :func:`default_transient_s`.
    duration_s : float
        Length of the run [s].
    transient_s : float, optional
        An explicit start (``--transient``).

    Raises
    ------
    ValueError
        ``transient_s`` negative or not finite, no rise time, or a window that starts
        at or after the end of the run.
    """
    if transient_s is None:
        start = default_transient_s(params, duration_s)
    elif math.isfinite(transient_s) and transient_s >= 0.0:
        start = float(transient_s)
    else:
        raise ValueError(f"--transient must be >= 0, got {transient_s}")
    if start >= duration_s:
        raise ValueError(
            f"the metrics window starts at {start:g} s, after the run ends ({duration_s:g} s)"
        )
    return start


@dataclass(frozen=True)
class IsolationSpec:
    """How isolation is measured on one LOS axis.

    Attributes
    ----------
    base_axis : int
        Component of the base rate in B (0 x, 1 y, 2 z) that disturbs this axis.
    frequency_hz : float or None
        Single disturbance frequency (case1, swing_table).
    segments : tuple or None
        Stepped-sine segments ``(frequency_hz, t_start_s, t_end_s)`` (sweep).
    """

    base_axis: int
    frequency_hz: float | None = None
    segments: tuple[tuple[float, float, float], ...] | None = None


#: Axis names by index (0 elevation, 1 azimuth), for the notes.
_AXIS_NAMES = tuple(name.removesuffix("_joint") for name in JOINT_NAMES)


class RunSeries(Protocol):
    """What :func:`axis_metrics` reads of a run (``isp_core.simulation.SimResult``)."""

    @property
    def t_s(self) -> FloatArray:
        """Sample times (T,) [s]."""

    @property
    def los_rate_rad_s(self) -> FloatArray:
        """LOS rates (N, T, 2) [rad/s]."""

    @property
    def base_rate_rad_s(self) -> FloatArray:
        """Base rates in B (N, T, 3) [rad/s]."""

    def metrics(
        self, *, axis: int, transient_s: float, disturbance_hz: float | None, base_axis: int
    ) -> list[Metrics]:
        """Metrics per member of one axis (keywords as :func:`axis_metrics` passes them)."""


def axis_metrics(
    result: RunSeries, axis: int, transient_s: float, spec: IsolationSpec | None
) -> tuple[list[Metrics], IsolationCurve | None, list[str]]:
    """Metrics per member of one axis of a run, the isolation curve (sweep) and notes.

    The one path from a run (offline, or a bag read by ``isp_core.cli.report``) to its
    figures. A single-frequency isolation needs one whole period in the window; a
    stepped-sine segment counts if it ends inside the run. Otherwise the isolation is
    left out (None) with a note saying why.

    Parameters
    ----------
    result : RunSeries
        An ``isp_core.simulation.SimResult``.
    axis : int
        0 elevation, 1 azimuth.
    transient_s : float
        Start of the metrics window [s].
    spec : IsolationSpec or None
        From ``isp_core.disturbances.isolation_specs``; None: no isolation on this axis.
    """
    AXES = _AXIS_NAMES
    notes: list[str] = []
    hz: float | None = None
    base_axis = 0
    curve: IsolationCurve | None = None
    t_end = float(result.t_s[-1]) + float(result.t_s[1] - result.t_s[0])
    if spec is not None:
        base_axis = spec.base_axis
        if spec.frequency_hz is not None:
            if (t_end - transient_s) * spec.frequency_hz >= 1.0 - 1e-9:
                hz = spec.frequency_hz
            else:
                notes.append(
                    f"{AXES[axis]}: isolation at {spec.frequency_hz:g} Hz needs one period "
                    f"after the {transient_s:g} s transient; left out"
                )
        if spec.segments is not None:
            segs = [s for s in spec.segments if s[2] <= t_end + 1e-9]
            if len(segs) < len(spec.segments):
                notes.append(
                    f"{AXES[axis]}: {len(spec.segments) - len(segs)} of {len(spec.segments)} "
                    "sweep steps lie beyond the run end; left out of the isolation curve"
                )
            if segs:
                curve = isolation_curve(
                    result.t_s,
                    result.los_rate_rad_s[:, :, axis],
                    result.base_rate_rad_s[:, :, base_axis],
                    segs,
                )
    runs = result.metrics(
        axis=axis, transient_s=transient_s, disturbance_hz=hz, base_axis=base_axis
    )
    return runs, curve, notes
