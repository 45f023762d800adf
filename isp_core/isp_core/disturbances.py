"""Base-motion disturbances: what a vehicle IMU on the base would report, per step.

Every profile is defined by the base Euler angles ``[roll, pitch, yaw]`` (Z-Y-X
sequence: ``R_B^G = Rz(yaw) Ry(pitch) Rx(roll)``, active matrices, ``R_B^G`` maps B
coordinates into G) as smooth functions of time with analytic first derivatives,
plus the vertical (G ``z``) acceleration of the base. From them::

    omega_B = E(roll, pitch) @ [droll, dpitch, dyaw]          (exact, in B)
    E = [[1, 0, -sin(pitch)],
         [0, cos(roll), sin(roll) cos(pitch)],
         [0, -sin(roll), cos(roll) cos(pitch)]]
    f_B = R_G^B (a_G - g_G),   a_G = [0, 0, a_z],   g_G = [0, 0, -9.80665]

so the attitude quaternion and the rate are consistent to rounding. A single-axis
profile puts its angle on the base axis ``profile.axis`` (x -> roll, y -> pitch,
z -> yaw); for one elementary rotation ``omega_B = angle_rate * e_axis`` exactly. The
equations, the interpretation of the paper's Eqs. 52-53 and the road model are in
``docs/DISTURBANCES.md``. Parameters: ``config/swing_table.yaml`` (``profile.*``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicSpline

from isp_core.config import ConfigError, ParamSpec, validate_params
from isp_core.metrics import IsolationSpec
from isp_core.sensors import STREAM_ROAD, member_rng

from .base_motion import (
    GRAVITY_M_S2,
    BaseMotionProfile,
    BaseSample,
    BaseSeries,
    euler_rates_to_body,
    euler_to_quat,
    read_csv_columns,
)
from .recorded_motion import PARAM_SPECS as RECORDED_PARAM_SPECS
from .recorded_motion import make_recorded_profile

__all__ = [
    "GRAVITY_M_S2",
    "ISO8608_GD_N0_M3",
    "PARAM_SPECS",
    "BaseMotionProfile",
    "BaseSample",
    "BaseSeries",
    "Case1Profile",
    "Case2Profile",
    "CsvProfile",
    "RoadProfile",
    "RoadVehicle",
    "StillProfile",
    "SweepProfile",
    "SweepSegment",
    "SwingTableProfile",
    "euler_rates_to_body",
    "euler_to_quat",
    "isolation_specs",
    "make_profile",
]

FloatArray = NDArray[np.float64]

#: ISO 8608 road classes: displacement PSD Gd(n0) at n0 = 0.1 cycle/m [m^3]
#: (geometric mean of each class band; waviness w = 2).
ISO8608_GD_N0_M3: dict[str, float] = {c: 16e-6 * 4.0**i for i, c in enumerate("ABCDEFGH")}

_AXIS_INDEX = {"x": 0, "y": 1, "z": 2}
_DEG = math.pi / 180.0

# ----------------------------------------------------------------------------- parameters

PARAM_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("scenario.seed", "integer", "master seed (road realisation) [-]", min_value=0),
    ParamSpec(
        "profile.type",
        "string",
        "base-motion profile",
        choices=(
            "still",
            "case1",
            "case2",
            "swing_table",
            "sweep",
            "road",
            "csv",
            "bag",
            "csv_rates",
        ),
        read_only=True,
    ),
    ParamSpec(
        "profile.axis",
        "string",
        "base axis of the single-axis (paper 'pitch') disturbance; x disturbs elevation",
        choices=("x", "y", "z"),
        read_only=True,
    ),
    ParamSpec(
        "profile.heave.amplitude_m_s2",
        "double",
        "sinusoidal vertical base acceleration amplitude [m/s^2] (not used by road)",
        min_value=0.0,
    ),
    ParamSpec(
        "profile.heave.frequency_hz",
        "double",
        "vertical acceleration frequency [Hz]",
        min_value=0.0,
    ),
    ParamSpec(
        "profile.case1.interpretation",
        "string",
        "unit of Eq. 52's 1.5: base angle [deg], base rate [deg/s] or base rate [rad/s]",
        choices=("angle_deg", "rate_deg_s", "rate_rad_s"),
        read_only=True,
    ),
    ParamSpec(
        "profile.case1.amplitude",
        "double",
        "Eq. 52 amplitude, in the unit named by profile.case1.interpretation",
        min_value=0.0,
    ),
    ParamSpec("profile.case1.frequency_hz", "double", "Eq. 52 frequency [Hz]", min_value=1e-6),
    ParamSpec(
        "profile.case2.interpretation",
        "string",
        "unit of Eq. 53's h: base angle in deg, mrad or rad",
        choices=("angle_deg", "angle_mrad", "angle_rad"),
        read_only=True,
    ),
    ParamSpec(
        "profile.case2.height",
        "double",
        "Eq. 53 bump height h (peak = 2 h), in the unit named by profile.case2.interpretation",
        min_value=0.0,
    ),
    ParamSpec("profile.case2.period_s", "double", "Eq. 53 bump period T_b [s]", min_value=1e-6),
    ParamSpec("profile.case2.start_time_s", "double", "Eq. 53 bump start t_l [s]", min_value=0.0),
    ParamSpec(
        "profile.case2.n_periods",
        "integer",
        "bump length in periods: t_h = t_l + n_periods * T_b [-]",
        min_value=1,
    ),
    ParamSpec(
        "profile.case2.phase",
        "string",
        "continuous: h[1 - cos(2 pi (t - t_l)/T_b)]; as_written: h[1 + sin(2 pi t/T_b)]",
        choices=("continuous", "as_written"),
    ),
    ParamSpec(
        "profile.swing_table.pitch_amplitude_deg",
        "double",
        "swing-table pitch amplitude on profile.axis [deg] (paper: 1.5)",
        min_value=0.0,
    ),
    ParamSpec(
        "profile.swing_table.pitch_frequency_hz",
        "double",
        "swing-table pitch frequency [Hz] (paper: 1)",
        min_value=0.0,
    ),
    ParamSpec(
        "profile.swing_table.yaw_amplitude_deg",
        "double",
        "swing-table azimuth (yaw, base z) amplitude [deg]",
        min_value=0.0,
    ),
    ParamSpec(
        "profile.swing_table.yaw_frequency_hz",
        "double",
        "swing-table yaw frequency [Hz]",
        min_value=0.0,
    ),
    ParamSpec("profile.swing_table.yaw_phase_deg", "double", "yaw phase relative to pitch [deg]"),
    ParamSpec(
        "profile.sweep.kind",
        "string",
        "log or linear chirp, or stepped sine",
        choices=("log", "linear", "stepped"),
        read_only=True,
    ),
    ParamSpec("profile.sweep.start_time_s", "double", "sweep start time [s]", min_value=0.0),
    ParamSpec(
        "profile.sweep.start_frequency_hz", "double", "chirp start frequency [Hz]", min_value=1e-6
    ),
    ParamSpec(
        "profile.sweep.end_frequency_hz", "double", "chirp end frequency [Hz]", min_value=1e-6
    ),
    ParamSpec("profile.sweep.duration_s", "double", "chirp duration [s]", min_value=1e-6),
    ParamSpec(
        "profile.sweep.angle_amplitude_deg",
        "double",
        "angle amplitude [deg] (constant_rate: at the start / lowest step frequency)",
        min_value=0.0,
    ),
    ParamSpec(
        "profile.sweep.amplitude_law",
        "string",
        "constant_angle, or constant_rate (angle amplitude scaled by f_ref / f)",
        choices=("constant_angle", "constant_rate"),
    ),
    ParamSpec(
        "profile.sweep.ramp_s",
        "double",
        "chirp fade-in / fade-out time (sin^2 taper) [s]",
        min_value=0.0,
    ),
    ParamSpec(
        "profile.sweep.step_frequencies_hz",
        "double_array",
        "stepped-sine frequencies in order [Hz]",
        min_value=1e-6,
    ),
    ParamSpec(
        "profile.sweep.step_cycles", "integer", "periods per stepped-sine step [-]", min_value=1
    ),
    ParamSpec(
        "profile.sweep.step_ramp_cycles",
        "integer",
        "periods of sin^2 fade-in and of fade-out inside each step [-]",
        min_value=0,
    ),
    ParamSpec(
        "profile.road.iso_class",
        "string",
        "ISO 8608 road class",
        choices=tuple("ABCDEFGH"),
        read_only=True,
    ),
    ParamSpec("profile.road.speed_m_s", "double", "vehicle speed [m/s]", min_value=0.1),
    ParamSpec(
        "profile.road.spatial_frequency_min_cyc_m",
        "double",
        "lowest road wavenumber [cycle/m]",
        min_value=1e-4,
    ),
    ParamSpec(
        "profile.road.spatial_frequency_max_cyc_m",
        "double",
        "highest road wavenumber [cycle/m]",
        min_value=1e-4,
    ),
    ParamSpec("profile.road.n_waves", "integer", "cosines per track (log-spaced) [-]", min_value=2),
    ParamSpec(
        "profile.road.two_tracks",
        "bool",
        "independent left/right tracks (body roll); false: same track, no roll",
    ),
    ParamSpec("profile.road.mass_kg", "double", "sprung (body) mass [kg]", min_value=1e-3),
    ParamSpec(
        "profile.road.pitch_inertia_kg_m2", "double", "body pitch inertia [kg m^2]", min_value=1e-6
    ),
    ParamSpec(
        "profile.road.roll_inertia_kg_m2", "double", "body roll inertia [kg m^2]", min_value=1e-6
    ),
    ParamSpec(
        "profile.road.cg_to_front_axle_m", "double", "CG to front axle a [m]", min_value=1e-3
    ),
    ParamSpec("profile.road.cg_to_rear_axle_m", "double", "CG to rear axle b [m]", min_value=1e-3),
    ParamSpec("profile.road.track_width_m", "double", "track width [m]", min_value=1e-3),
    ParamSpec(
        "profile.road.front_stiffness_n_m",
        "double",
        "front axle suspension stiffness (both wheels) [N/m]",
        min_value=1.0,
    ),
    ParamSpec(
        "profile.road.rear_stiffness_n_m",
        "double",
        "rear axle suspension stiffness (both wheels) [N/m]",
        min_value=1.0,
    ),
    ParamSpec(
        "profile.road.front_damping_n_s_m",
        "double",
        "front axle damping (both wheels) [N s/m]",
        min_value=0.0,
    ),
    ParamSpec(
        "profile.road.rear_damping_n_s_m",
        "double",
        "rear axle damping (both wheels) [N s/m]",
        min_value=0.0,
    ),
    ParamSpec(
        "profile.csv.path",
        "string",
        "CSV file (t_s, roll/pitch/yaw in _rad or _deg, optional accel_z_m_s2); relative to cwd",
    ),
    # recorded profiles (isp_core.recorded_motion, docs/DISTURBANCES.md)
    *RECORDED_PARAM_SPECS,
)


def _single_axis(
    axis: str, angle: FloatArray, rate: FloatArray, n_batch: int
) -> tuple[FloatArray, FloatArray]:
    """Put a (K,) angle/rate on one Euler slot, broadcast to (K, N, 3)."""
    k = angle.shape[0]
    ang = np.zeros((k, n_batch, 3))
    rat = np.zeros((k, n_batch, 3))
    i = _AXIS_INDEX[axis]
    ang[:, :, i] = angle[:, None]
    rat[:, :, i] = rate[:, None]
    return ang, rat


class StillProfile(BaseMotionProfile):
    """Level base at rest (plus the optional heave)."""

    def euler(self, t_s: FloatArray, n_batch: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        z = np.zeros((t_s.shape[0], n_batch, 3))
        return z, z.copy(), np.repeat(self._heave(t_s)[:, None], n_batch, axis=1)


class Case1Profile(BaseMotionProfile):
    """Paper Eq. 52, ``1.5 sin(2 pi t)`` on base axis ``axis``.

    ``interpretation``: ``angle_deg`` -> angle ``A sin(w t)`` [deg]; ``rate_deg_s`` /
    ``rate_rad_s`` -> rate ``A sin(w t)`` and angle ``(A / w)(1 - cos w t)`` (level at 0).
    """

    def __init__(
        self,
        interpretation: str,
        amplitude: float,
        frequency_hz: float,
        axis: str,
        heave_amplitude_m_s2: float = 0.0,
        heave_frequency_hz: float = 0.0,
    ) -> None:
        super().__init__(heave_amplitude_m_s2, heave_frequency_hz)
        scale = {"angle_deg": _DEG, "rate_deg_s": _DEG, "rate_rad_s": 1.0}
        if interpretation not in scale or axis not in _AXIS_INDEX:
            raise ValueError(f"bad interpretation/axis {interpretation!r}, {axis!r}")
        self.interpretation = interpretation
        self.amplitude_si = amplitude * scale[interpretation]
        self.frequency_hz = frequency_hz
        self.axis = axis

    def euler(self, t_s: FloatArray, n_batch: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        w = 2.0 * math.pi * self.frequency_hz
        a = self.amplitude_si
        if self.interpretation == "angle_deg":
            angle, rate = a * np.sin(w * t_s), a * w * np.cos(w * t_s)
        else:
            angle, rate = (a / w) * (1.0 - np.cos(w * t_s)), a * np.sin(w * t_s)
        ang, rat = _single_axis(self.axis, angle, rate, n_batch)
        return ang, rat, np.repeat(self._heave(t_s)[:, None], n_batch, axis=1)


class Case2Profile(BaseMotionProfile):
    """Paper Eq. 53, sinusoidal bump ``h [1 + sin(2 pi t / T_b)]`` for ``t_l <= t <= t_h``.

    ``phase="continuous"`` uses ``h [1 - cos(2 pi (t - t_l) / T_b)]``, identical to the
    formula as written when ``t_l`` is at a sine trough (``t_l = T_b (k - 1/4)``) and
    continuous (C1) for any ``t_l``; ``"as_written"`` uses the literal formula.
    """

    def __init__(
        self,
        interpretation: str,
        height: float,
        period_s: float,
        start_time_s: float,
        n_periods: int,
        phase: str,
        axis: str,
        heave_amplitude_m_s2: float = 0.0,
        heave_frequency_hz: float = 0.0,
    ) -> None:
        super().__init__(heave_amplitude_m_s2, heave_frequency_hz)
        scale = {"angle_deg": _DEG, "angle_mrad": 1e-3, "angle_rad": 1.0}
        if interpretation not in scale or phase not in ("continuous", "as_written"):
            raise ValueError(f"bad interpretation/phase {interpretation!r}, {phase!r}")
        self.height_rad = height * scale[interpretation]
        self.period_s = period_s
        self.t_l = start_time_s
        self.t_h = start_time_s + n_periods * period_s
        self.phase = phase
        self.axis = axis

    def euler(self, t_s: FloatArray, n_batch: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        w = 2.0 * math.pi / self.period_s
        h = self.height_rad
        inside = (t_s >= self.t_l) & (t_s <= self.t_h)
        if self.phase == "continuous":
            x = w * (t_s - self.t_l)
            angle, rate = h * (1.0 - np.cos(x)), h * w * np.sin(x)
        else:
            angle, rate = h * (1.0 + np.sin(w * t_s)), h * w * np.cos(w * t_s)
        angle = np.where(inside, angle, 0.0)
        rate = np.where(inside, rate, 0.0)
        ang, rat = _single_axis(self.axis, angle, rate, n_batch)
        return ang, rat, np.repeat(self._heave(t_s)[:, None], n_batch, axis=1)


class SwingTableProfile(BaseMotionProfile):
    """Paper Sec. IV-C: pitch ``A_p sin(2 pi f_p t)`` on ``axis`` (x or y) plus yaw
    ``A_y sin(2 pi f_y t + phi)`` about base z, simultaneously (Z-Y-X Euler angles)."""

    def __init__(
        self,
        pitch_amplitude_deg: float,
        pitch_frequency_hz: float,
        yaw_amplitude_deg: float,
        yaw_frequency_hz: float,
        yaw_phase_deg: float,
        axis: str,
        heave_amplitude_m_s2: float = 0.0,
        heave_frequency_hz: float = 0.0,
    ) -> None:
        super().__init__(heave_amplitude_m_s2, heave_frequency_hz)
        if axis not in ("x", "y"):
            raise ValueError(
                f"swing_table: profile.axis must be x or y (z is the yaw motion), got {axis!r}"
            )
        self.ap = pitch_amplitude_deg * _DEG
        self.wp = 2.0 * math.pi * pitch_frequency_hz
        self.ay = yaw_amplitude_deg * _DEG
        self.wy = 2.0 * math.pi * yaw_frequency_hz
        self.phy = yaw_phase_deg * _DEG
        self.axis = axis

    def euler(self, t_s: FloatArray, n_batch: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        ang, rat = _single_axis(
            self.axis,
            self.ap * np.sin(self.wp * t_s),
            self.ap * self.wp * np.cos(self.wp * t_s),
            n_batch,
        )
        ang[:, :, 2] = (self.ay * np.sin(self.wy * t_s + self.phy))[:, None]
        rat[:, :, 2] = (self.ay * self.wy * np.cos(self.wy * t_s + self.phy))[:, None]
        return ang, rat, np.repeat(self._heave(t_s)[:, None], n_batch, axis=1)


@dataclass(frozen=True)
class SweepSegment:
    """One stepped-sine step: frequency and its steady window (after the fade-in)."""

    frequency_hz: float
    t_start_s: float
    t_end_s: float


def _taper(tau: FloatArray, length: float, ramp: float) -> tuple[FloatArray, FloatArray]:
    """sin^2 fade-in over ``[0, ramp]`` and fade-out over ``[length - ramp, length]``; 0 outside.

    Returns the window and its derivative w.r.t. ``tau``.
    """
    win = np.where((tau >= 0.0) & (tau <= length), 1.0, 0.0)
    dwin = np.zeros_like(tau)
    if ramp > 0.0:
        k = math.pi / (2.0 * ramp)
        for x, sign in ((tau, 1.0), (length - tau, -1.0)):
            m = (x >= 0.0) & (x < ramp) & (tau >= 0.0) & (tau <= length)
            win = np.where(m, win * np.sin(k * x) ** 2, win)
            dwin = np.where(m, sign * k * np.sin(2.0 * k * x), dwin)
    return win, dwin


class SweepProfile(BaseMotionProfile):
    """Frequency sweep on base axis ``axis`` for isolation curves.

    ``kind="log"|"linear"``: chirp ``A(t) W(t) sin(phi(t))`` from ``f0`` to ``f1`` over
    ``duration_s`` with a sin^2 taper ``W`` of ``ramp_s``; ``kind="stepped"``: one sine of
    ``step_cycles`` whole periods per frequency, each with its own taper of
    ``step_ramp_cycles`` periods. ``amplitude_law="constant_rate"`` scales the angle
    amplitude by ``f_ref / f`` (``f_ref`` = start / first step frequency).
    """

    def __init__(
        self,
        kind: str,
        start_time_s: float,
        start_frequency_hz: float,
        end_frequency_hz: float,
        duration_s: float,
        angle_amplitude_deg: float,
        amplitude_law: str,
        ramp_s: float,
        step_frequencies_hz: Sequence[float],
        step_cycles: int,
        step_ramp_cycles: int,
        axis: str,
        heave_amplitude_m_s2: float = 0.0,
        heave_frequency_hz: float = 0.0,
    ) -> None:
        super().__init__(heave_amplitude_m_s2, heave_frequency_hz)
        self.kind = kind
        self.t0 = start_time_s
        self.f0 = start_frequency_hz
        self.f1 = end_frequency_hz
        self.duration_s = duration_s
        self.a0 = angle_amplitude_deg * _DEG
        self.constant_rate = amplitude_law == "constant_rate"
        self.ramp_s = ramp_s
        self.axis = axis
        self.step_frequencies_hz = [float(f) for f in step_frequencies_hz]
        self.step_cycles = step_cycles
        self.step_ramp_cycles = step_ramp_cycles
        if kind == "stepped":
            if not self.step_frequencies_hz:
                raise ValueError("sweep: stepped sine needs profile.sweep.step_frequencies_hz")
            if 2 * step_ramp_cycles >= step_cycles:
                raise ValueError("sweep: step_cycles must exceed 2 * step_ramp_cycles")
        elif 2.0 * ramp_s > duration_s:
            raise ValueError("sweep: 2 * ramp_s must not exceed duration_s")

    def segments(self) -> list[SweepSegment]:
        """Stepped sine: each step's steady window (between its fade-in and fade-out)."""
        if self.kind != "stepped":
            raise ValueError("segments() exists for the stepped sweep only")
        out: list[SweepSegment] = []
        t = self.t0
        for f in self.step_frequencies_hz:
            length = self.step_cycles / f
            ramp = self.step_ramp_cycles / f
            out.append(SweepSegment(f, t + ramp, t + length - ramp))
            t += length
        return out

    @property
    def total_duration_s(self) -> float:
        """End time of the sweep [s]."""
        if self.kind == "stepped":
            return self.t0 + sum(self.step_cycles / f for f in self.step_frequencies_hz)
        return self.t0 + self.duration_s

    def instantaneous_frequency_hz(self, t_s: ArrayLike) -> FloatArray:
        """Chirp frequency ``f(t)`` [Hz] (chirps only)."""
        tau = np.clip(np.asarray(t_s, dtype=np.float64) - self.t0, 0.0, self.duration_s)
        if self.kind == "linear":
            return self.f0 + (self.f1 - self.f0) * tau / self.duration_s
        return self.f0 * (self.f1 / self.f0) ** (tau / self.duration_s)

    def _chirp(self, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        T = self.duration_s
        tau = t - self.t0
        tc = np.clip(tau, 0.0, T)
        f = self.instantaneous_frequency_hz(t)
        if self.kind == "linear":
            phi = 2.0 * math.pi * (self.f0 * tc + 0.5 * (self.f1 - self.f0) * tc**2 / T)
            dfdt = (self.f1 - self.f0) / T * np.ones_like(tc)
        else:
            r = math.log(self.f1 / self.f0)
            if abs(r) < 1e-12:
                phi = 2.0 * math.pi * self.f0 * tc
                dfdt = np.zeros_like(tc)
            else:
                phi = 2.0 * math.pi * self.f0 * T / r * ((self.f1 / self.f0) ** (tc / T) - 1.0)
                dfdt = f * r / T
        if self.constant_rate:
            amp, damp = self.a0 * self.f0 / f, -self.a0 * self.f0 * dfdt / f**2
        else:
            amp, damp = self.a0 * np.ones_like(f), np.zeros_like(f)
        win, dwin = _taper(tau, T, self.ramp_s)
        s, c = np.sin(phi), np.cos(phi)
        angle = amp * win * s
        rate = (damp * win + amp * dwin) * s + amp * win * 2.0 * math.pi * f * c
        return angle, rate

    def _stepped(self, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        angle = np.zeros_like(t)
        rate = np.zeros_like(t)
        start = self.t0
        fref = self.step_frequencies_hz[0]
        for f in self.step_frequencies_hz:
            length = self.step_cycles / f
            tau = t - start
            amp = self.a0 * (fref / f if self.constant_rate else 1.0)
            win, dwin = _taper(tau, length, self.step_ramp_cycles / f)
            w = 2.0 * math.pi * f
            inside = (tau >= 0.0) & (tau < length)
            angle = np.where(inside, amp * win * np.sin(w * tau), angle)
            rate = np.where(
                inside, amp * (dwin * np.sin(w * tau) + win * w * np.cos(w * tau)), rate
            )
            start += length
        return angle, rate

    def euler(self, t_s: FloatArray, n_batch: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        angle, rate = self._stepped(t_s) if self.kind == "stepped" else self._chirp(t_s)
        ang, rat = _single_axis(self.axis, angle, rate, n_batch)
        return ang, rat, np.repeat(self._heave(t_s)[:, None], n_batch, axis=1)


@dataclass(frozen=True)
class RoadVehicle:
    """Linear half-car (pitch plane, heave + pitch) and roll-plane model, rigid tyres."""

    mass_kg: float
    pitch_inertia_kg_m2: float
    roll_inertia_kg_m2: float
    cg_to_front_axle_m: float
    cg_to_rear_axle_m: float
    track_width_m: float
    front_stiffness_n_m: float
    rear_stiffness_n_m: float
    front_damping_n_s_m: float
    rear_damping_n_s_m: float

    def responses(
        self, omega_rad_s: FloatArray, speed_m_s: float
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Complex gains per unit road input at the front axle (rear delayed by (a+b)/v).

        Returns ``(Hz, Htheta, Hphi)``: heave [m/m] and pitch, nose-up [rad/m], from the
        mean track; roll, left side up [rad/m], from the left-minus-right track difference.
        """
        w = omega_rad_s
        a, b = self.cg_to_front_axle_m, self.cg_to_rear_axle_m
        sf = self.front_stiffness_n_m + 1j * w * self.front_damping_n_s_m
        sr = self.rear_stiffness_n_m + 1j * w * self.rear_damping_n_s_m
        delay = np.exp(-1j * w * (a + b) / speed_m_s)
        m11 = -(w**2) * self.mass_kg + sf + sr
        m12 = a * sf - b * sr
        m22 = -(w**2) * self.pitch_inertia_kg_m2 + a**2 * sf + b**2 * sr
        r1 = sf + sr * delay
        r2 = a * sf - b * sr * delay
        det = m11 * m22 - m12 * m12
        hz = (r1 * m22 - m12 * r2) / det
        hth = (m11 * r2 - m12 * r1) / det
        tw = self.track_width_m
        hphi = (
            (tw / 4.0)
            * (sf + sr * delay)
            / (-(w**2) * self.roll_inertia_kg_m2 + (tw**2 / 4.0) * (sf + sr))
        )
        return hz, hth, hphi


class RoadProfile(BaseMotionProfile):
    """ISO 8608 random road driven at constant speed through :class:`RoadVehicle`.

    Each track is ``sum_i A_i cos(2 pi n_i x + phase_i)`` with ``A_i = sqrt(2 Gd(n_i)
    dn_i)``, ``Gd(n) = Gd(n0) (n / n0)^-2`` and log-spaced ``n_i`` (jittered inside their
    bins from the master seed, shared by all members); phases are drawn per member from
    ``member_rng(seed, STREAM_ROAD, member)``. The body response is the exact steady-state
    of the linear vehicle to that sum, so angles, rates and the heave acceleration are
    analytic functions of time. Vehicle pitch goes on base axis ``axis`` (x: the vehicle's
    forward axis is base y, so vehicle pitch disturbs elevation; y: the base is the
    vehicle), vehicle roll on the other horizontal axis.
    """

    def __init__(
        self,
        vehicle: RoadVehicle,
        iso_class: str,
        speed_m_s: float,
        n_min_cyc_m: float,
        n_max_cyc_m: float,
        n_waves: int,
        two_tracks: bool,
        axis: str,
        seed: int,
        first_member: int = 0,
    ) -> None:
        super().__init__()
        if axis not in ("x", "y"):
            raise ValueError(f"road: profile.axis must be x or y, got {axis!r}")
        if not n_max_cyc_m > n_min_cyc_m:
            raise ValueError("road: spatial_frequency_max_cyc_m must exceed the minimum")
        self.vehicle = vehicle
        self.speed_m_s = speed_m_s
        self.two_tracks = two_tracks
        self.axis = axis
        self.seed = seed
        self.first_member = first_member
        self.n_waves = n_waves
        edges = np.geomspace(n_min_cyc_m, n_max_cyc_m, n_waves + 1)
        jitter = member_rng(seed, STREAM_ROAD, 2**31).uniform(size=n_waves)
        n = edges[:-1] * (edges[1:] / edges[:-1]) ** jitter
        dn = np.diff(edges)
        gd = ISO8608_GD_N0_M3[iso_class] * (n / 0.1) ** -2.0
        self.spatial_frequency_cyc_m: FloatArray = n
        self.wave_amplitude_m: FloatArray = np.sqrt(2.0 * gd * dn)
        self.omega_rad_s: FloatArray = 2.0 * math.pi * n * speed_m_s
        self._gains = vehicle.responses(self.omega_rad_s, speed_m_s)
        self._coef: tuple[FloatArray, FloatArray] | None = None

    def track_phases(self, n_batch: int) -> FloatArray:
        """Phases (N, 2, W) [rad] of the left/right tracks of members ``first_member + j``."""
        out = np.empty((n_batch, 2, self.n_waves))
        for j in range(n_batch):
            g = member_rng(self.seed, STREAM_ROAD, self.first_member + j)
            out[j] = g.uniform(0.0, 2.0 * math.pi, size=(2, self.n_waves))
        if not self.two_tracks:
            out[:, 1] = out[:, 0]
        return out

    def _coefficients(self, n_batch: int) -> tuple[FloatArray, FloatArray]:
        """Real and imaginary parts (5 N, W) of the complex output coefficients.

        Rows ``5 j + r`` hold member ``j``'s output ``r``: nose-up pitch, its rate, roll
        (left up), its rate, heave acceleration; output = Re[C e^{i w t}].
        """
        if self._coef is None or self._coef[0].shape[0] != 5 * n_batch:
            ph = self.track_phases(n_batch)
            ul = self.wave_amplitude_m * np.exp(1j * ph[:, 0])
            ur = self.wave_amplitude_m * np.exp(1j * ph[:, 1])
            hz, hth, hphi = self._gains
            w = self.omega_rad_s
            mean, diff = 0.5 * (ul + ur), ul - ur
            th, rl = hth * mean, hphi * diff
            c = np.stack([th, 1j * w * th, rl, 1j * w * rl, -(w**2) * hz * mean], axis=1)
            c = c.reshape(5 * n_batch, self.n_waves)
            self._coef = (np.ascontiguousarray(c.real), np.ascontiguousarray(c.imag))
        return self._coef

    def euler(self, t_s: FloatArray, n_batch: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        cr, ci = self._coefficients(n_batch)
        wt = np.outer(self.omega_rad_s, t_s)  # (W, K)
        # Re[(a + ib)(cos + i sin)] = a cos - b sin, as two real matrix products.
        vals = (cr @ np.cos(wt) - ci @ np.sin(wt)).reshape(n_batch, 5, -1).transpose(2, 0, 1)
        theta, dtheta, phi, dphi, az = (vals[..., i] for i in range(5))
        k = t_s.shape[0]
        ang = np.zeros((k, n_batch, 3))
        rat = np.zeros((k, n_batch, 3))
        if self.axis == "x":  # vehicle forward = base y: nose-up pitch about +x_B, roll about +y_B
            ang[..., 0], rat[..., 0], ang[..., 1], rat[..., 1] = theta, dtheta, phi, dphi
        else:  # base = vehicle (REP 103): roll about x, pitch (nose down positive) about y
            ang[..., 0], rat[..., 0], ang[..., 1], rat[..., 1] = phi, dphi, -theta, -dtheta
        return ang, rat, az


class CsvProfile(BaseMotionProfile):
    """Base attitude from a CSV file, interpolated by a cubic spline (rates = its derivative).

    Columns (header row required, comma separated): ``t_s``; ``roll_rad``, ``pitch_rad``,
    ``yaw_rad`` or the same with ``_deg``; optional ``accel_z_m_s2`` (vertical acceleration,
    linear interpolation). Times strictly increasing, at least 4 rows, all values finite.
    Sampling outside ``[t_0, t_end]`` is an error (``t_0`` must be 0 or less).
    """

    def __init__(self, path: str | Path) -> None:
        super().__init__()
        self.path = Path(path)
        cols = read_csv_columns(self.path)
        t = cols["t_s"]
        angles = []
        for name in ("roll", "pitch", "yaw"):
            if f"{name}_rad" in cols:
                angles.append(cols[f"{name}_rad"])
            elif f"{name}_deg" in cols:
                angles.append(cols[f"{name}_deg"] * _DEG)
            else:
                raise ValueError(f"{self.path}: missing column {name}_rad (or {name}_deg)")
        if t[0] > 0.0:
            raise ValueError(f"{self.path}: first time {t[0]} s must be <= 0")
        self._t = t
        self._spline = CubicSpline(t, np.stack(angles, axis=1), axis=0, bc_type="not-a-knot")
        self._dspline = self._spline.derivative()
        self._az = cols.get("accel_z_m_s2", np.zeros_like(t))
        self.start_time_s = float(t[0])
        self.end_time_s = float(t[-1])

    def euler(self, t_s: FloatArray, n_batch: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        ang = np.asarray(self._spline(t_s), dtype=np.float64)
        rat = np.asarray(self._dspline(t_s), dtype=np.float64)
        az = np.interp(t_s, self._t, self._az)
        return (
            np.repeat(ang[:, None, :], n_batch, axis=1),
            np.repeat(rat[:, None, :], n_batch, axis=1),
            np.repeat(az[:, None], n_batch, axis=1),
        )


# ----------------------------------------------------------------------------- factory


def _validated(flat: Mapping[str, Any]) -> dict[str, Any]:
    sub = {k: v for k, v in flat.items() if k.startswith("profile.")}
    if "scenario.seed" in flat:
        sub["scenario.seed"] = flat["scenario.seed"]
    return validate_params(sub, PARAM_SPECS)


def make_profile(flat: Mapping[str, Any], first_member: int = 0) -> BaseMotionProfile:
    """Base-motion profile from the ``isp_swing_table`` parameters (``profile.*``).

    Parameters
    ----------
    flat : mapping
        Flat parameters (``profile.*`` checked strictly, plus ``scenario.seed``).
    first_member : int
        Batch member index of row 0 (seeded profiles: a single run of member i).

    Raises
    ------
    ConfigError
        Invalid parameters, or a combination the chosen profile cannot use.
    """
    p = _validated(flat)
    kind = p["profile.type"]
    axis = p["profile.axis"]
    heave = (p["profile.heave.amplitude_m_s2"], p["profile.heave.frequency_hz"])

    def g(name: str) -> Any:
        return p[f"profile.{kind}.{name}"]

    try:
        if kind == "still":
            return StillProfile(*heave)
        if kind == "case1":
            return Case1Profile(
                g("interpretation"), g("amplitude"), g("frequency_hz"), axis, *heave
            )
        if kind == "case2":
            return Case2Profile(
                g("interpretation"),
                g("height"),
                g("period_s"),
                g("start_time_s"),
                g("n_periods"),
                g("phase"),
                axis,
                *heave,
            )
        if kind == "swing_table":
            return SwingTableProfile(
                g("pitch_amplitude_deg"),
                g("pitch_frequency_hz"),
                g("yaw_amplitude_deg"),
                g("yaw_frequency_hz"),
                g("yaw_phase_deg"),
                axis,
                *heave,
            )
        if kind == "sweep":
            return SweepProfile(
                g("kind"),
                g("start_time_s"),
                g("start_frequency_hz"),
                g("end_frequency_hz"),
                g("duration_s"),
                g("angle_amplitude_deg"),
                g("amplitude_law"),
                g("ramp_s"),
                g("step_frequencies_hz"),
                g("step_cycles"),
                g("step_ramp_cycles"),
                axis,
                *heave,
            )
        if kind == "road":
            vehicle = RoadVehicle(
                *(
                    g(n)
                    for n in (
                        "mass_kg",
                        "pitch_inertia_kg_m2",
                        "roll_inertia_kg_m2",
                        "cg_to_front_axle_m",
                        "cg_to_rear_axle_m",
                        "track_width_m",
                        "front_stiffness_n_m",
                        "rear_stiffness_n_m",
                        "front_damping_n_s_m",
                        "rear_damping_n_s_m",
                    )
                )
            )
            return RoadProfile(
                vehicle,
                g("iso_class"),
                g("speed_m_s"),
                g("spatial_frequency_min_cyc_m"),
                g("spatial_frequency_max_cyc_m"),
                g("n_waves"),
                g("two_tracks"),
                axis,
                p["scenario.seed"],
                first_member,
            )
        if kind in ("bag", "csv_rates"):
            return make_recorded_profile(kind, p, flat.get("scenario.duration_s"))
        return CsvProfile(g("path"))
    except ValueError as exc:
        raise ConfigError(f"profile.{kind}: {exc}") from exc


# ----------------------------------------------------------------------------- isolation


def isolation_specs(swing_table: Mapping[str, Any]) -> tuple[dict[int, IsolationSpec], list[str]]:
    """Isolation measurement per LOS axis from the base-motion profile, and notes.

    The single-axis profiles disturb the elevation loop when on base ``x`` or ``y`` and
    the azimuth loop when on ``z`` (``docs/DESIGN.md``: the elevation axis is ``x_A``);
    the swing table's yaw motion (base ``z``) disturbs azimuth. Profiles without a
    defined frequency (still, case2, road, csv, chirps) give no isolation.

    Parameters
    ----------
    swing_table : mapping
        The swing table's flat parameters (``profile.*``, ``scenario.seed``).

    Returns
    -------
    specs : dict of int to isp_core.metrics.IsolationSpec
        Per LOS axis (0 elevation, 1 azimuth) that has an isolation.
    notes : list of str
        What was left out and why.
    """
    flat = {k: v for k, v in swing_table.items() if k.startswith("profile.")}
    flat["scenario.seed"] = swing_table.get("scenario.seed")
    p = validate_params(flat, PARAM_SPECS)
    kind = p["profile.type"]
    axis_name = p["profile.axis"]
    base_axis = _AXIS_INDEX[axis_name]
    los_axis = 1 if axis_name == "z" else 0
    specs: dict[int, IsolationSpec] = {}
    notes: list[str] = []
    if kind == "case1":
        if p["profile.case1.amplitude"] > 0.0:
            specs[los_axis] = IsolationSpec(base_axis, p["profile.case1.frequency_hz"])
    elif kind == "swing_table":
        if p["profile.swing_table.pitch_amplitude_deg"] > 0.0 and axis_name != "z":
            f = p["profile.swing_table.pitch_frequency_hz"]
            if f > 0.0:
                specs[0] = IsolationSpec(base_axis, f)
        fy = p["profile.swing_table.yaw_frequency_hz"]
        if p["profile.swing_table.yaw_amplitude_deg"] > 0.0 and fy > 0.0:
            specs[1] = IsolationSpec(2, fy)
    elif kind == "sweep":
        if p["profile.sweep.kind"] == "stepped":
            profile = make_profile(swing_table)
            assert isinstance(profile, SweepProfile)
            segs = tuple((s.frequency_hz, s.t_start_s, s.t_end_s) for s in profile.segments())
            specs[los_axis] = IsolationSpec(base_axis, segments=segs)
        else:
            notes.append("chirp sweep: no isolation curve (use profile.sweep.kind stepped)")
    return specs, notes
