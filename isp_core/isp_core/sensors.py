"""Inner-gimbal rate gyro and joint encoders, seeded per batch member.

The gyro measures the inertial rate of the inner gimbal in P (``omega_P``, (N, 3)) at
the control rate; the encoders measure both joint angles ``[theta_p, theta_a]``
((N, 2)) on encoder steps (the caller decimates: :meth:`Encoder.sample` is called on
encoder steps only). Parameter values live in ``config/sensors.yaml`` (section
``isp_plant``, names ``sensors.gyro.*`` and ``sensors.encoder.*``); the error model and
the reasoning behind the default numbers are in ``docs/DISTURBANCES.md`` (sensor
section) and the YAML comments.

Gyro model, per axis and sample ``k`` (period ``dt``)::

    y_k = Q( sat( (1 + s) * omega_k + b_0 + r_k + w_k ) )
    w_k ~ N(0, (N_arw / sqrt(dt))^2)          # angle random walk, white rate noise
    r_{k+1} = r_k + K_rrw * sqrt(dt) * v_k    # rate random walk (bias drift), r_0 = 0

with ``N_arw`` the rate-noise density [rad/s/sqrt(Hz)] (= ARW [rad/sqrt(s)]; the
per-sample sigma follows from the Allan variance ``sigma^2(tau) = N^2 / tau`` at
``tau = dt``), ``K_rrw`` [rad/s^2/sqrt(Hz)], ``b_0`` the fixed bias plus a seeded
turn-on bias, ``s`` the scale-factor error, ``sat`` the range limit and ``Q`` the
output quantiser (round to the nearest LSB).

Seeding: batch member ``i`` draws from its own ``numpy.random.Generator`` built by
:func:`member_rng` from ``(seed, stream, i)``, so a batch of N equals N single runs
with members ``0 .. N-1`` (``members=[i]``). Noise is drawn in blocks of many steps per
member (the block length changes speed only, never the numbers).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numba import types as nt
from numpy.typing import ArrayLike, NDArray

from isp_core._jit import F2, RO1, RO2, RO3, all_finite, compiled, jit
from isp_core.config import ParamSpec, validate_params

__all__ = [
    "ENCODER_PARAM_SPECS",
    "GYRO_PARAM_SPECS",
    "PARAM_SPECS",
    "STREAM_ENCODER",
    "STREAM_GYRO",
    "STREAM_ROAD",
    "Encoder",
    "EncoderParams",
    "GyroParams",
    "RateGyro",
    "gyro_axis",
    "gyro_kernel",
    "member_rng",
]

FloatArray = NDArray[np.float64]

#: Random-stream identifiers: independent streams per consumer for one (seed, member).
STREAM_GYRO = 1
STREAM_ENCODER = 2
STREAM_ROAD = 3

_DEFAULT_BLOCK_STEPS = 1024
# Encoder samples come every few control steps: 128 samples cover about as many steps as
# the gyro's block (1024 at 1 kHz / 125 Hz) in an eighth of the memory.
_DEFAULT_ENCODER_BLOCK_SAMPLES = 128


def member_rng(seed: int, stream: int, member: int) -> np.random.Generator:
    """Generator of batch member ``member`` for one random ``stream`` of a run.

    Built from ``SeedSequence(seed, spawn_key=(stream, member))`` so streams and members
    are statistically independent and a member's numbers do not depend on the batch size.
    """
    if seed < 0 or member < 0 or stream < 0:
        raise ValueError(f"seed, stream and member must be >= 0, got {seed}, {stream}, {member}")
    return np.random.Generator(
        np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(stream, member)))
    )


def _members(n_batch: int, members: Sequence[int] | None) -> list[int]:
    if n_batch < 1:
        raise ValueError(f"n_batch must be >= 1, got {n_batch}")
    if members is None:
        return list(range(n_batch))
    out = [int(m) for m in members]
    if len(out) != n_batch:
        raise ValueError(f"members has {len(out)} entries, expected n_batch = {n_batch}")
    return out


GYRO_PARAM_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "sensors.gyro.ideal", "bool", "true: the gyro returns the true rate (no errors at all)"
    ),
    ParamSpec(
        "sensors.gyro.noise_density_rad_s_sqrt_hz",
        "double",
        "white rate noise density (angle random walk) [rad/s/sqrt(Hz)]; 0 disables",
        min_value=0.0,
    ),
    ParamSpec(
        "sensors.gyro.bias_rad_s",
        "double_array",
        "fixed bias per axis [rad/s], added to the seeded turn-on bias",
        length=3,
    ),
    ParamSpec(
        "sensors.gyro.turn_on_bias_sigma_rad_s",
        "double",
        "standard deviation of the seeded turn-on (run-to-run) bias per axis [rad/s]; 0 disables",
        min_value=0.0,
    ),
    ParamSpec(
        "sensors.gyro.bias_random_walk_rad_s2_sqrt_hz",
        "double",
        "rate random walk (bias drift) density [rad/s^2/sqrt(Hz)]; 0 disables",
        min_value=0.0,
    ),
    ParamSpec(
        "sensors.gyro.scale_factor_error_ppm",
        "double_array",
        "scale-factor error per axis [ppm]",
        length=3,
        min_value=-1.0e5,
        max_value=1.0e5,
    ),
    ParamSpec(
        "sensors.gyro.resolution_rad_s",
        "double",
        "output quantisation step (LSB) [rad/s]; 0 disables",
        min_value=0.0,
    ),
    ParamSpec(
        "sensors.gyro.range_rad_s",
        "double",
        "measurement range, output clipped to +-range [rad/s]; 0 disables",
        min_value=0.0,
    ),
)

ENCODER_PARAM_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("sensors.encoder.ideal", "bool", "true: encoders return the true joint angles"),
    ParamSpec(
        "sensors.encoder.bits_per_rev",
        "integer",
        "encoder resolution [bits per revolution]; LSB = 2 pi / 2^bits rad",
        min_value=1,
        max_value=32,
    ),
    ParamSpec(
        "sensors.encoder.noise_sigma_rad",
        "double",
        "white noise added before quantisation, per joint [rad]; 0 disables",
        min_value=0.0,
    ),
    ParamSpec(
        "sensors.encoder.offset_rad",
        "double_array",
        "zero offset per joint [rad], [elevation, azimuth]",
        length=2,
    ),
)

PARAM_SPECS: tuple[ParamSpec, ...] = GYRO_PARAM_SPECS + ENCODER_PARAM_SPECS


def _select(flat: Mapping[str, Any], prefix: str) -> dict[str, Any]:
    return {k: v for k, v in flat.items() if k.startswith(prefix)}


@dataclass(frozen=True)
class GyroParams:
    """Rate-gyro error model (see the module docstring for the equations)."""

    ideal: bool
    noise_density_rad_s_sqrt_hz: float
    bias_rad_s: tuple[float, float, float]
    turn_on_bias_sigma_rad_s: float
    bias_random_walk_rad_s2_sqrt_hz: float
    scale_factor_error_ppm: tuple[float, float, float]
    resolution_rad_s: float
    range_rad_s: float

    @classmethod
    def from_params(cls, flat: Mapping[str, Any]) -> GyroParams:
        """Build from flat parameters (``sensors.gyro.*``; other names are ignored).

        Raises
        ------
        ConfigError
            A parameter is missing, unknown under ``sensors.gyro.`` or invalid.
        """
        p = validate_params(_select(flat, "sensors.gyro."), GYRO_PARAM_SPECS)
        b = p["sensors.gyro.bias_rad_s"]
        s = p["sensors.gyro.scale_factor_error_ppm"]
        return cls(
            ideal=p["sensors.gyro.ideal"],
            noise_density_rad_s_sqrt_hz=p["sensors.gyro.noise_density_rad_s_sqrt_hz"],
            bias_rad_s=(b[0], b[1], b[2]),
            turn_on_bias_sigma_rad_s=p["sensors.gyro.turn_on_bias_sigma_rad_s"],
            bias_random_walk_rad_s2_sqrt_hz=p["sensors.gyro.bias_random_walk_rad_s2_sqrt_hz"],
            scale_factor_error_ppm=(s[0], s[1], s[2]),
            resolution_rad_s=p["sensors.gyro.resolution_rad_s"],
            range_rad_s=p["sensors.gyro.range_rad_s"],
        )


@dataclass(frozen=True)
class EncoderParams:
    """Joint-encoder model: offset, optional white noise, rounding to the LSB."""

    ideal: bool
    bits_per_rev: int
    noise_sigma_rad: float
    offset_rad: tuple[float, float]

    @property
    def lsb_rad(self) -> float:
        """Quantisation step ``2 pi / 2^bits`` [rad]."""
        return 2.0 * np.pi / float(2**self.bits_per_rev)

    @classmethod
    def from_params(cls, flat: Mapping[str, Any]) -> EncoderParams:
        """Build from flat parameters (``sensors.encoder.*``; other names are ignored).

        Raises
        ------
        ConfigError
            A parameter is missing, unknown under ``sensors.encoder.`` or invalid.
        """
        p = validate_params(_select(flat, "sensors.encoder."), ENCODER_PARAM_SPECS)
        o = p["sensors.encoder.offset_rad"]
        return cls(
            ideal=p["sensors.encoder.ideal"],
            bits_per_rev=p["sensors.encoder.bits_per_rev"],
            noise_sigma_rad=p["sensors.encoder.noise_sigma_rad"],
            offset_rad=(o[0], o[1]),
        )


class _BlockNoise:
    """Standard-normal draws of shape (N, width) per step, refilled in blocks per member."""

    def __init__(self, rngs: list[np.random.Generator], width: int, block_steps: int) -> None:
        if block_steps < 1:
            raise ValueError(f"block_steps must be >= 1, got {block_steps}")
        self._rngs = rngs
        self._width = width
        self._block_steps = block_steps
        self._buf: FloatArray = np.empty((len(rngs), 0, width))
        self._pos = 0

    @property
    def block_steps(self) -> int:
        """Steps per block."""
        return self._block_steps

    def take(self) -> FloatArray:
        """Next step's draws, shape (N, width)."""
        buf, pos = self.peek()
        self._pos = pos + 1
        return buf[:, pos, :]

    def peek(self) -> tuple[FloatArray, int]:
        """``(block, index)`` of the next step's draws (N, B, width), not consumed.

        Refilling early (when the block is used up) draws the same numbers a later
        :meth:`take` would: the stream does not depend on when it is read.
        """
        if self._pos >= self._buf.shape[1]:
            # a new array each block: views handed out by take() keep their numbers
            buf = np.empty((len(self._rngs), self._block_steps, self._width))
            self.fill_rows(buf, 0, len(self._rngs))
            self._buf = buf
            self._pos = 0
        return self._buf, self._pos

    def position(self) -> tuple[FloatArray, int]:
        """``(block, index)`` as they stand (index == block length: used up, no refill)."""
        return self._buf, self._pos

    def fill_rows(self, buf: FloatArray, lo: int, hi: int) -> None:
        """Draw the next block of members ``lo .. hi-1`` into ``buf[lo:hi]`` (N, B, width).

        Member ``m``'s numbers are those :meth:`peek` would draw next for it (the same
        generator call, ``out=`` instead of a new array); the stream position of the
        other members is untouched. Releases the GIL while drawing (numpy does), so
        disjoint row ranges can be filled from parallel threads.
        """
        for m in range(lo, hi):
            self._rngs[m].standard_normal(out=buf[m])

    def skip(self) -> None:
        """Consume the draws :meth:`peek` returned."""
        self._pos += 1


class RateGyro:
    """Three-axis rate gyro on the inner gimbal, measuring ``omega_P`` (N, 3).

    Parameters
    ----------
    params : GyroParams
        Error model.
    n_batch : int
        Number of independent runs N.
    dt_s : float
        Sample period [s] (the control period, ``1 / timing.control_rate_hz``).
    seed : int
        Master seed (``scenario.seed``).
    members : sequence of int, optional
        Member index of each batch row (default ``0 .. N-1``); row ``j`` uses
        :func:`member_rng` ``(seed, STREAM_GYRO, members[j])``.
    block_steps : int
        Steps of noise drawn at once per member (speed only; results do not depend on it).
    backend : {"kernel", "numpy"}, keyword-only
        ``"kernel"`` (default): the arithmetic of :meth:`sample` in a compiled loop
        (:func:`gyro_kernel`); ``"numpy"``: the vectorised
        reference. The random draws are numpy's in both (bit-identical streams).
    """

    def __init__(
        self,
        params: GyroParams,
        n_batch: int,
        dt_s: float,
        seed: int,
        members: Sequence[int] | None = None,
        block_steps: int = _DEFAULT_BLOCK_STEPS,
        *,
        backend: Literal["kernel", "numpy"] = "kernel",
    ) -> None:
        if not (dt_s > 0.0 and np.isfinite(dt_s)):
            raise ValueError(f"dt_s must be a positive finite period, got {dt_s!r}")
        if backend not in ("kernel", "numpy"):
            raise ValueError(f"backend must be 'kernel' or 'numpy', got {backend!r}")
        self.backend = backend
        self.params = params
        self.n_batch = n_batch
        self.dt_s = float(dt_s)
        self._member_ids = _members(n_batch, members)
        rngs = [member_rng(seed, STREAM_GYRO, m) for m in self._member_ids]
        # Turn-on bias first, always drawn, so enabling other terms keeps it unchanged.
        turn_on = np.stack([g.standard_normal(3) for g in rngs])
        self.bias_rad_s: FloatArray = (
            np.asarray(params.bias_rad_s, dtype=np.float64)[None, :]
            + params.turn_on_bias_sigma_rad_s * turn_on
        )
        self._scale: FloatArray = 1.0 + 1e-6 * np.asarray(
            params.scale_factor_error_ppm, dtype=np.float64
        )
        self._white_sigma = params.noise_density_rad_s_sqrt_hz / np.sqrt(self.dt_s)
        self._rrw_step = params.bias_random_walk_rad_s2_sqrt_hz * np.sqrt(self.dt_s)
        self._noise = _BlockNoise(rngs, 6, block_steps)
        self._drift: FloatArray = np.zeros((n_batch, 3))
        self._kernel = gyro_kernel() if backend == "kernel" else None
        self._kpar: FloatArray = np.array(
            [self._white_sigma, self._rrw_step, params.range_rad_s, params.resolution_rad_s],
            dtype=np.float64,
        )

    @property
    def noise(self) -> _BlockNoise:
        """The noise stream: 6 draws per sample (3 white, 3 random walk), if not ideal."""
        return self._noise

    def kernel_arrays(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(scale (3,), bias (N, 3), drift (N, 3), par (4,))`` of the compiled sample.

        The arrays themselves (``drift`` is the live state): for a compiled loop that
        samples in place of :meth:`sample` (``isp_core._loop_kernel``).
        """
        return self._scale, self.bias_rad_s, self._drift, self._kpar

    @property
    def white_noise_sigma_rad_s(self) -> float:
        """Per-sample standard deviation of the white rate noise, ``N / sqrt(dt)`` [rad/s]."""
        return 0.0 if self.params.ideal else float(self._white_sigma)

    @property
    def drift_rad_s(self) -> FloatArray:
        """Current rate-random-walk bias component (N, 3) [rad/s] (the next sample's)."""
        return self._drift.copy()

    def angular_velocity_variance(self) -> FloatArray:
        """Per-axis variance of one sample's white noise [(rad/s)^2], shape (3,).

        The diagonal of ``sensor_msgs/Imu.angular_velocity_covariance``; bias terms are
        not noise in that sense and are excluded. Quantisation adds ``LSB^2 / 12``.
        """
        if self.params.ideal:
            return np.zeros(3)
        var = self._white_sigma**2 + self.params.resolution_rad_s**2 / 12.0
        return np.full(3, var)

    def sample(self, omega_p_rad_s: ArrayLike) -> FloatArray:
        """Measure one sample of the true inner-gimbal rate.

        Parameters
        ----------
        omega_p_rad_s : array_like, shape (N, 3)
            True inertial angular rate of P, in P [rad/s].

        Returns
        -------
        ndarray, shape (N, 3)
            Gyro reading [rad/s].
        """
        omega = np.asarray(omega_p_rad_s, dtype=np.float64)
        if omega.shape != (self.n_batch, 3):
            raise ValueError(
                f"omega_p_rad_s must have shape ({self.n_batch}, 3), got {omega.shape}"
            )
        if self._kernel is not None and not self.params.ideal:
            buf, pos = self._noise.peek()
            out = np.empty((self.n_batch, 3))
            if self._kernel(
                omega, buf, pos, self._scale, self.bias_rad_s, self._drift, self._kpar, out
            ):
                raise ValueError("omega_p_rad_s contains non-finite values")
            self._noise.skip()
            return out
        if not np.all(np.isfinite(omega)):
            raise ValueError("omega_p_rad_s contains non-finite values")
        if self.params.ideal:
            return omega.copy()
        draws = self._noise.take()
        y = self._scale * omega + self.bias_rad_s + self._drift + self._white_sigma * draws[:, :3]
        self._drift = self._drift + self._rrw_step * draws[:, 3:]
        p = self.params
        if p.range_rad_s > 0.0:
            y = np.clip(y, -p.range_rad_s, p.range_rad_s)
        if p.resolution_rad_s > 0.0:
            y = np.round(y / p.resolution_rad_s) * p.resolution_rad_s
        return np.asarray(y, dtype=np.float64)


class Encoder:
    """Absolute encoders on both joints, ``[theta_p, theta_a]`` (N, 2).

    Reading: ``round((theta + offset + noise) / LSB) * LSB`` (multi-turn, not wrapped).

    Parameters
    ----------
    params : EncoderParams
        Encoder model.
    n_batch : int
        Number of independent runs N.
    seed : int
        Master seed (``scenario.seed``).
    members : sequence of int, optional
        Member index per batch row (default ``0 .. N-1``), stream ``STREAM_ENCODER``.
    block_steps : int
        Samples of noise drawn at once per member (speed only).
    """

    def __init__(
        self,
        params: EncoderParams,
        n_batch: int,
        seed: int,
        members: Sequence[int] | None = None,
        block_steps: int = _DEFAULT_ENCODER_BLOCK_SAMPLES,
    ) -> None:
        self.params = params
        self.n_batch = n_batch
        ids = _members(n_batch, members)
        self._noise = _BlockNoise(
            [member_rng(seed, STREAM_ENCODER, m) for m in ids], 2, block_steps
        )
        self._offset: FloatArray = np.asarray(params.offset_rad, dtype=np.float64)

    @property
    def noise(self) -> _BlockNoise:
        """The noise stream: 2 draws per sample, consumed only with ``noise_sigma_rad > 0``."""
        return self._noise

    @property
    def offset_rad(self) -> FloatArray:
        """Zero offset per joint [rad], shape (2,)."""
        return self._offset

    def angle_variance(self) -> FloatArray:
        """Per-joint variance of one reading's error [rad^2]: noise^2 + LSB^2 / 12, shape (2,)."""
        if self.params.ideal:
            return np.zeros(2)
        return np.full(2, self.params.noise_sigma_rad**2 + self.params.lsb_rad**2 / 12.0)

    def sample(self, joint_angles_rad: ArrayLike) -> FloatArray:
        """Read both encoders.

        Parameters
        ----------
        joint_angles_rad : array_like, shape (N, 2)
            True joint angles ``[theta_p, theta_a]`` [rad].

        Returns
        -------
        ndarray, shape (N, 2)
            Encoder readings [rad].
        """
        q = np.asarray(joint_angles_rad, dtype=np.float64)
        if q.shape != (self.n_batch, 2):
            raise ValueError(f"joint_angles_rad must have shape ({self.n_batch}, 2), got {q.shape}")
        if not np.all(np.isfinite(q)):
            raise ValueError("joint_angles_rad contains non-finite values")
        if self.params.ideal:
            return q.copy()
        y = q + self._offset
        if self.params.noise_sigma_rad > 0.0:
            y = y + self.params.noise_sigma_rad * self._noise.take()
        lsb = self.params.lsb_rad
        return np.round(y / lsb) * lsb


# ------------------------------------------------------------------ compiled gyro sample
@jit
def gyro_axis(w, i, j, buf, pos, scale, bias, drift, par):  # type: ignore[no-untyped-def]
    """Axis ``j`` of member ``i``'s reading of the (finite) true rate ``w`` [rad/s].

    Draws of step ``pos`` of ``buf``; advances ``drift[i, j]`` (see :func:`_gyro_py`).
    """
    y = scale[j] * w + bias[i, j] + drift[i, j] + par[0] * buf[i, pos, j]
    drift[i, j] = drift[i, j] + par[1] * buf[i, pos, 3 + j]
    rng = par[2]
    res = par[3]
    if rng > 0.0:
        y = min(max(y, -rng), rng)
    if res > 0.0:
        y = np.rint(y / res) * res
    return y


def _gyro_py(omega, buf, pos, scale, bias, drift, par, out):  # type: ignore[no-untyped-def]
    """``RateGyro.sample`` arithmetic for every member.

    Parameters
    ----------
    omega : ndarray, shape (N, 3)
        True rate [rad/s].
    buf : ndarray, shape (N, B, 6)
        Standard-normal block (``sensors._BlockNoise``); step ``pos`` is used.
    pos : int
    scale : ndarray, shape (3,)
        ``1 + scale factor error``.
    bias, drift : ndarray, shape (N, 3)
        Fixed + turn-on bias; rate random walk (advanced in place).
    par : ndarray, shape (4,)
        ``[white sigma, random-walk step, range (0: off), resolution (0: off)]``.
    out : ndarray, shape (N, 3)

    Returns
    -------
    int
        0, or 1 if ``omega`` is not finite (nothing changed).
    """
    if not all_finite(omega):
        return 1
    for i in range(omega.shape[0]):
        for j in range(3):
            out[i, j] = gyro_axis(omega[i, j], i, j, buf, pos, scale, bias, drift, par)
    return 0


_GYRO_SIG = nt.int64(RO2, RO3, nt.int64, RO1, RO2, F2, RO1, F2)


def gyro_kernel() -> Any:
    """The compiled gyro sample (see :func:`_gyro_py` for the arguments)."""
    return compiled("gyro", _gyro_py, _GYRO_SIG)
