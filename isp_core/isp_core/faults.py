"""Fault injection between plant, sensors and controller (``faults.*``, docs/SAFETY.md).

A :class:`FaultInjector` sits where a real system's faults happen and is called once
per control step ``k`` by the offline loop (:func:`isp_core.simulation.simulate`) and
by the plant node, in this order::

    gyro_k  = injector.on_gyro(k, t_k, gyro_k)            # after RateGyro.sample
    enc_k   = injector.on_encoder(k, t_k, enc_k)          # after Encoder.sample (or None)
    ...controller...
    cmd_k   = injector.on_command(k, t_k, torque_sent_k)  # what the plant will apply
    pert    = injector.on_params(t_k, nominal)            # None: unchanged
    if pert is not None: plant.set_perturbation(pert)
    plant.step(cmd_k, base_k, base_k1)

The faults (each ``faults.<name>.enabled``, all off by default, each with a time
window ``start_s <= t < start_s + duration_s``):

* ``gyro_noise_burst``: extra white noise ``sigma_rad_s`` on all three axes;
* ``gyro_spikes``: single-sample spikes ``+-amplitude_rad_s`` on one random axis,
  Poisson-like with ``rate_hz`` (probability ``rate_hz * dt`` per sample);
* ``gyro_bias_step``: a constant ``bias_rad_s`` (3) added;
* ``gyro_dropout``: a sample is lost with ``probability`` (1 = every sample in the
  window); ``mode: nan`` delivers a NaN row (a missing sample: what the safety
  supervisor detects), ``mode: hold`` repeats the last delivered sample (a driver that
  re-publishes);
* ``encoder_stuck``: every encoder reading in the window equals the last one before it;
* ``command_link``: commands between controller and plant delayed by ``delay_steps``
  plus a uniform random ``0 .. jitter_steps`` periods, and lost with
  ``loss_probability``; the plant applies the newest command that has arrived (never an
  older one after a newer), else keeps the last applied. With ``in_controller`` the
  fixed delay is the controller's own (it processes its samples that late, as one
  starved of CPU does) and it knows: the safety supervisor is told
  (:meth:`FaultInjector.controller_lag_s`, ``SafetySupervisor.set_lag``), as the
  controller node's arrival clock tells it in real time;
* ``param_drift``: the plant factors drift linearly from the run's own
  (``plant.perturbation.*`` or Monte Carlo) values, ``factor * (1 + rate * tau)`` with
  ``tau = min(t - start_s, duration_s)``, inertia clamped to >= 0.05 and the others to
  >= 0.

Seeding: every random fault draws from its own stream :func:`~isp_core.sensors.member_rng`
``(scenario.seed, STREAM_FAULT_*, member)`` at every step while it is enabled (inside
its window or not), so a member's faults do not depend on the batch size, on the
window or on which other faults are enabled.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .config import ParamSpec, validate_params
from .plant import Perturbation
from .sensors import member_rng

__all__ = [
    "FAULT_NAMES",
    "PARAM_SPECS",
    "STREAM_FAULT_COMMAND",
    "STREAM_FAULT_GYRO_DROPOUT",
    "STREAM_FAULT_GYRO_NOISE",
    "STREAM_FAULT_GYRO_SPIKES",
    "FaultInjector",
    "FaultParams",
    "make_fault_injector",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Random streams of the faults (``sensors`` uses 1..3).
STREAM_FAULT_GYRO_NOISE = 11
STREAM_FAULT_GYRO_SPIKES = 12
STREAM_FAULT_GYRO_DROPOUT = 13
STREAM_FAULT_COMMAND = 14

#: The fault names, ``faults.<name>.*``.
FAULT_NAMES: tuple[str, ...] = (
    "gyro_noise_burst",
    "gyro_spikes",
    "gyro_bias_step",
    "gyro_dropout",
    "encoder_stuck",
    "command_link",
    "param_drift",
)

_BLOCK = 1024


def _window(name: str) -> tuple[ParamSpec, ...]:
    return (
        ParamSpec(f"faults.{name}.enabled", "bool", f"inject the {name} fault", read_only=True),
        ParamSpec(f"faults.{name}.start_s", "double", "fault window start [s]", 0.0, 1e9),
        ParamSpec(f"faults.{name}.duration_s", "double", "fault window length [s]", 0.0, 1e9),
    )


#: ``faults.*`` (``config/faults.yaml``, section ``isp_plant``).
PARAM_SPECS: tuple[ParamSpec, ...] = (
    *_window("gyro_noise_burst"),
    ParamSpec(
        "faults.gyro_noise_burst.sigma_rad_s",
        "double",
        "extra white noise per sample and axis [rad/s]",
        0.0,
        1e3,
    ),
    *_window("gyro_spikes"),
    ParamSpec(
        "faults.gyro_spikes.rate_hz", "double", "mean spike rate [1/s] (<= sample rate)", 0.0, 1e6
    ),
    ParamSpec(
        "faults.gyro_spikes.amplitude_rad_s",
        "double",
        "spike size added to one random axis, random sign [rad/s]",
        0.0,
        1e4,
    ),
    *_window("gyro_bias_step"),
    ParamSpec(
        "faults.gyro_bias_step.bias_rad_s",
        "double_array",
        "bias added to the gyro axes in the window [rad/s]",
        -1e3,
        1e3,
        length=3,
    ),
    *_window("gyro_dropout"),
    ParamSpec(
        "faults.gyro_dropout.probability",
        "double",
        "probability that a sample in the window is lost [-] (1: all)",
        0.0,
        1.0,
    ),
    ParamSpec(
        "faults.gyro_dropout.mode",
        "string",
        "nan: a lost sample is a NaN row (missing); hold: the last sample is repeated",
        choices=("nan", "hold"),
    ),
    *_window("encoder_stuck"),
    *_window("command_link"),
    ParamSpec(
        "faults.command_link.delay_steps",
        "integer",
        "fixed command delay [control periods]",
        0,
        10000,
    ),
    ParamSpec(
        "faults.command_link.jitter_steps",
        "integer",
        "extra random delay, uniform 0 .. jitter_steps [control periods]",
        0,
        10000,
    ),
    ParamSpec(
        "faults.command_link.in_controller",
        "bool",
        "the fixed delay is the controller's own (it processes its samples that late and"
        " knows it: the safety supervisor's lag fallback), not the link's",
        read_only=True,
    ),
    ParamSpec(
        "faults.command_link.loss_probability",
        "double",
        "probability that a command is lost [-]",
        0.0,
        1.0,
    ),
    *_window("param_drift"),
    ParamSpec(
        "faults.param_drift.inertia_rate_per_s",
        "double",
        "relative drift rate of both inertia tensors [1/s]",
        -10.0,
        10.0,
    ),
    ParamSpec(
        "faults.param_drift.friction_rate_per_s",
        "double",
        "relative drift rate of M_c, M_s, sigma [1/s]",
        -10.0,
        10.0,
    ),
    ParamSpec(
        "faults.param_drift.imbalance_rate_per_s",
        "double",
        "relative drift rate of both CG offsets [1/s]",
        -10.0,
        10.0,
    ),
)


@dataclass(frozen=True)
class FaultParams:
    """Validated ``faults.*``: ``values[name]`` per dotted name without ``faults.``."""

    values: Mapping[str, Any]

    def enabled(self, name: str) -> bool:
        """``faults.<name>.enabled``."""
        return bool(self.values[f"{name}.enabled"])

    @property
    def any_enabled(self) -> bool:
        """Some fault is on."""
        return any(self.enabled(n) for n in FAULT_NAMES)

    def window(self, name: str) -> tuple[float, float]:
        """``(start_s, end_s)`` of a fault's window."""
        start = float(self.values[f"{name}.start_s"])
        return start, start + float(self.values[f"{name}.duration_s"])

    def __getitem__(self, key: str) -> Any:
        return self.values[key]

    @classmethod
    def from_params(cls, flat: Mapping[str, Any]) -> FaultParams:
        """Build from flat ``faults.*`` (other names ignored).

        Raises
        ------
        ConfigError
            Missing, unknown or invalid parameter.
        """
        p = validate_params({k: v for k, v in flat.items() if k.startswith("faults.")}, PARAM_SPECS)
        return cls({k[len("faults.") :]: v for k, v in p.items()})


class _Draws:
    """Per-member block draws of shape (N, width) per step ("uniform" or "normal")."""

    def __init__(
        self, seed: int, stream: int, members: Sequence[int], width: int, kind: str
    ) -> None:
        self._rngs = [member_rng(seed, stream, m) for m in members]
        self._width = width
        self._kind = kind
        self._buf: FloatArray = np.empty((len(self._rngs), 0, width))
        self._pos = 0

    def take(self) -> FloatArray:
        if self._pos >= self._buf.shape[1]:
            if self._kind == "normal":
                blocks = [g.standard_normal((_BLOCK, self._width)) for g in self._rngs]
            else:
                blocks = [g.random((_BLOCK, self._width)) for g in self._rngs]
            self._buf = np.stack(blocks)
            self._pos = 0
        out = self._buf[:, self._pos, :]
        self._pos += 1
        return out


class FaultInjector:
    """The configured faults for ``N`` members (see the module docstring).

    Parameters
    ----------
    params : FaultParams
    n_batch : int
    dt_s : float
        Control period [s].
    seed : int
        ``scenario.seed``.
    members : sequence of int, optional
        Member index per row (default ``0 .. N-1``), as the sensors.
    """

    def __init__(
        self,
        params: FaultParams,
        n_batch: int,
        dt_s: float,
        seed: int,
        members: Sequence[int] | None = None,
    ) -> None:
        if n_batch < 1:
            raise ValueError(f"n_batch must be >= 1, got {n_batch}")
        if not dt_s > 0.0:
            raise ValueError(f"dt_s must be positive, got {dt_s!r}")
        ids = list(range(n_batch)) if members is None else [int(m) for m in members]
        if len(ids) != n_batch:
            raise ValueError(f"members has {len(ids)} entries, expected n_batch = {n_batch}")
        self.params = params
        self.n_batch = n_batch
        self.dt_s = float(dt_s)
        pe = params.enabled
        self._noise = _Draws(seed, STREAM_FAULT_GYRO_NOISE, ids, 3, "normal")
        self._spikes = _Draws(seed, STREAM_FAULT_GYRO_SPIKES, ids, 3, "uniform")
        self._drop = _Draws(seed, STREAM_FAULT_GYRO_DROPOUT, ids, 1, "uniform")
        self._link = _Draws(seed, STREAM_FAULT_COMMAND, ids, 2, "uniform")
        self._on = {name: pe(name) for name in FAULT_NAMES}
        self._win = {name: params.window(name) for name in FAULT_NAMES}
        self._last_gyro: FloatArray | None = None
        self._last_enc: FloatArray | None = None
        self._frozen_enc: FloatArray | None = None
        delay = int(params["command_link.delay_steps"])
        jitter = int(params["command_link.jitter_steps"])
        self._delay, self._jitter = delay, jitter
        w = delay + jitter + 1
        self._cmd_buf = np.zeros((w, n_batch, 2))
        self._stamp_buf = np.full(w, -1, dtype=np.int64)
        self._arrive_buf = np.full((w, n_batch), np.iinfo(np.int64).max, dtype=np.int64)
        self._lost_buf = np.ones((w, n_batch), dtype=bool)
        self._applied = np.zeros((n_batch, 2))
        self._applied_stamp = np.full(n_batch, -1, dtype=np.int64)
        self._drift_tau: float | None = None
        #: Per-step counters of what was injected (for tests and diagnostics).
        self.counts: dict[str, int] = dict.fromkeys(
            ("gyro_spikes", "gyro_dropouts", "commands_lost", "commands_late"), 0
        )

    @classmethod
    def from_params(
        cls,
        flat: Mapping[str, Any],
        n_batch: int,
        dt_s: float,
        seed: int,
        members: Sequence[int] | None = None,
    ) -> FaultInjector:
        """Build from the merged plant parameters (``faults.*``)."""
        return cls(FaultParams.from_params(flat), n_batch, dt_s, seed, members)

    def active(self, name: str, t_s: float) -> bool:
        """The fault ``name`` is enabled and ``t_s`` lies in its window."""
        start, end = self._win[name]
        return self._on[name] and start <= t_s < end

    def controller_lag_s(self, t_s: float) -> float:
        """How late the controller processes the sample of ``t_s`` [s]: the fixed delay
        of ``command_link`` with ``in_controller`` inside its window, else 0."""
        if not self.params["command_link.in_controller"] or not self.active("command_link", t_s):
            return 0.0
        return self._delay * self.dt_s

    # ------------------------------------------------------------------ hooks
    def on_gyro(self, k: int, t_s: float, gyro_rad_s: FloatArray) -> FloatArray:
        """The gyro sample the controller receives at step ``k`` (N, 3) [rad/s]."""
        del k  # the window is in time; k kept for a uniform hook signature
        y = np.array(gyro_rad_s, dtype=np.float64)
        if y.shape != (self.n_batch, 3):
            raise ValueError(f"gyro_rad_s: expected shape ({self.n_batch}, 3), got {y.shape}")
        p = self.params
        if self._on["gyro_noise_burst"]:
            draw = self._noise.take()
            if self.active("gyro_noise_burst", t_s):
                y = y + float(p["gyro_noise_burst.sigma_rad_s"]) * draw
        if self._on["gyro_spikes"]:
            u = self._spikes.take()
            if self.active("gyro_spikes", t_s):
                hit = u[:, 0] < float(p["gyro_spikes.rate_hz"]) * self.dt_s
                if hit.any():
                    axis = np.minimum((u[:, 1] * 3.0).astype(np.int64), 2)
                    sign = np.where(u[:, 2] < 0.5, -1.0, 1.0)
                    rows = np.flatnonzero(hit)
                    y[rows, axis[rows]] += sign[rows] * float(p["gyro_spikes.amplitude_rad_s"])
                    self.counts["gyro_spikes"] += len(rows)
        if self.active("gyro_bias_step", t_s):
            y = y + np.asarray(p["gyro_bias_step.bias_rad_s"], dtype=np.float64)
        if self._on["gyro_dropout"]:
            u = self._drop.take()[:, 0]
            if self.active("gyro_dropout", t_s):
                lost = u < float(p["gyro_dropout.probability"])
                if lost.any():
                    self.counts["gyro_dropouts"] += int(lost.sum())
                    if p["gyro_dropout.mode"] == "nan":
                        y[lost] = np.nan
                    else:
                        prev = self._last_gyro if self._last_gyro is not None else y
                        y[lost] = prev[lost]
        self._last_gyro = y.copy()
        return y

    def on_encoder(self, k: int, t_s: float, encoder_rad: FloatArray | None) -> FloatArray | None:
        """The encoder sample the controller receives (N, 2) [rad], or None (no sample)."""
        del k
        if encoder_rad is None:
            return None
        e = np.array(encoder_rad, dtype=np.float64)
        if e.shape != (self.n_batch, 2):
            raise ValueError(f"encoder_rad: expected shape ({self.n_batch}, 2), got {e.shape}")
        if self.active("encoder_stuck", t_s):
            if self._frozen_enc is None:
                self._frozen_enc = (self._last_enc if self._last_enc is not None else e).copy()
            return self._frozen_enc.copy()
        self._frozen_enc = None
        self._last_enc = e.copy()
        return e

    def on_command(self, k: int, t_s: float, torque_nm: FloatArray) -> FloatArray:
        """The torque the plant applies over ``[t_k, t_{k+1})`` (N, 2) [N m].

        Sent command ``k`` arrives at step ``k + delay + U(0..jitter)`` unless lost; the
        plant applies the newest arrived command (by stamp), else keeps the last applied.
        """
        cmd = np.array(torque_nm, dtype=np.float64)
        n = self.n_batch
        if cmd.shape != (n, 2):
            raise ValueError(f"torque_nm: expected shape ({n}, 2), got {cmd.shape}")
        if not self._on["command_link"]:
            return cmd
        u = self._link.take()
        slot = k % self._stamp_buf.shape[0]
        if self.active("command_link", t_s):
            extra = np.minimum((u[:, 0] * (self._jitter + 1)).astype(np.int64), self._jitter)
            arrive = k + self._delay + extra
            lost = u[:, 1] < float(self.params["command_link.loss_probability"])
        else:
            arrive = np.full(n, k, dtype=np.int64)
            lost = np.zeros(n, dtype=bool)
        self._cmd_buf[slot] = cmd
        self._stamp_buf[slot] = k
        self._arrive_buf[slot] = arrive
        self._lost_buf[slot] = lost
        self.counts["commands_lost"] += int(lost.sum())
        stamps = self._stamp_buf[:, None]
        ok = (stamps >= 0) & (self._arrive_buf <= k) & ~self._lost_buf
        score = np.where(ok, stamps, -1)
        best = np.argmax(score, axis=0)
        best_stamp = score[best, np.arange(n)]
        newer = best_stamp > self._applied_stamp
        self._applied = np.where(newer[:, None], self._cmd_buf[best, np.arange(n)], self._applied)
        self._applied_stamp = np.where(newer, best_stamp, self._applied_stamp)
        self.counts["commands_late"] += int((self._applied_stamp < k).sum())
        return self._applied.copy()

    def on_params(self, t_s: float, nominal: Perturbation) -> Perturbation | None:
        """Plant factors at ``t_s`` under ``param_drift``, or None when unchanged."""
        if not self._on["param_drift"]:
            return None
        start, end = self._win["param_drift"]
        if t_s < start:
            return None
        tau = min(t_s, end) - start
        if tau == self._drift_tau:
            return None
        self._drift_tau = tau
        p = self.params

        def drift(base: FloatArray, key: str, floor: float) -> FloatArray:
            rate = float(p[f"param_drift.{key}"])
            return np.maximum(np.asarray(base, dtype=np.float64) * (1.0 + rate * tau), floor)

        return Perturbation(
            drift(nominal.inertia_factor, "inertia_rate_per_s", 0.05),
            drift(nominal.friction_factor, "friction_rate_per_s", 0.0),
            drift(nominal.imbalance_factor, "imbalance_rate_per_s", 0.0),
        )


def make_fault_injector(
    flat: Mapping[str, Any],
    n_batch: int,
    dt_s: float,
    seed: int,
    members: Sequence[int] | None = None,
) -> FaultInjector | None:
    """The injector of a parameter set, or None when no fault is enabled.

    A parameter set without any ``faults.*`` entry (a file list without
    ``faults.yaml``) means no faults; a partial ``faults.*`` set is an error.

    Raises
    ------
    ConfigError
        Missing, unknown or invalid ``faults.*`` parameter.
    """
    if not any(k.startswith("faults.") for k in flat):
        return None
    params = FaultParams.from_params(flat)
    if not params.any_enabled:
        return None
    return FaultInjector(params, n_batch, dt_s, seed, members)
