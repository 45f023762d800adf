"""What every control law shares: the kernel data layout, scalar helpers, parameter specs.

A law's compiled step (one module per law: :mod:`.smc`, :mod:`.bsmc`, :mod:`.bsmc_nn`,
:mod:`.pid`, :mod:`.adrc`) works on three float64 arrays whose common part is fixed here:

* ``par`` (P,): the header ``P_KIND .. P_MIN_COS`` (law code, torque limit, nominal
  model), then from :data:`P_LAW` the law's own gains (its ``pack``);
* ``state`` (N, X): the estimator ``X_LOS .. X_ENC``, the flag :data:`X_OVERRIDE` (the
  torque the drive got over the last interval was someone else's: the safety
  supervisor's, ``ControllerBase.note_applied``), then from :data:`X_LAW` the law's own
  state (its ``init_state``);
* ``out`` (``O_SIZE``, N, 2): ``T_c``, ``T_u`` and the signals in the order of
  :data:`isp_core.controllers.base.SIGNAL_NAMES`.

Flags and codes are stored as floats. :mod:`.kernel` runs the estimator and dispatches
over the law code.
"""

from __future__ import annotations

from .._jit import jit
from ..config import ConfigError, ParamSpec

__all__ = [
    "BIG",
    "ENC_EXTRAPOLATE",
    "ENC_FIRST",
    "ENC_NONE",
    "ENC_SAMPLE",
    "O_SIZE",
    "P_LAW",
    "SWITCHING",
    "X_LAW",
    "X_OVERRIDE",
    "array2_spec",
    "choice_spec",
    "double_spec",
    "gain_refused",
    "sign",
    "switch",
]

# ---- law codes (par[P_KIND])
K_SMC, K_BSMC, K_BSMC_NN, K_PID, K_ADRC = 0, 1, 2, 3, 4

# ---- encoder handling of one step (argument enc_mode)
ENC_NONE = 0  # no sample, joint angles held
ENC_FIRST = 1  # first sample since reset: angles only
ENC_SAMPLE = 2  # sample: angles, and the rate from the previous sample (enc_dt)
ENC_EXTRAPOLATE = 3  # no sample: angles = last sample + rate * enc_dt

# ---- par header
P_KIND = 0
P_TLIM = 1
P_NOM = 2  # 12 nominal inertia components (NominalModel.components)
P_COUPLING = 14
P_PAPER_GAIN = 15
P_MIN_COS = 16
P_LAW = 17  # the law's own gains from here

# ---- state header (per member)
X_LOS = 0  # (2) x1_hat, x3_hat
X_LOS_D = 2  # (2) x2, x4
X_Q = 4  # (2) joint angles
X_QD = 6  # (2) joint rates
X_ENC = 8  # (2) last encoder sample
X_OVERRIDE = 10  # 1: the drive's torque over the last interval was not the law's (note_applied)
X_LAW = 11  # the law's own state from here

# ---- out (first index)
O_TC = 0
O_TU = 1
O_Z1 = 2
O_Z2 = 3
O_S = 4
O_ZETA = 5
O_WN = 6
O_EPS = 7
O_DIST = 8
O_LOS = 9
O_LOS_D = 10
O_B = 11
O_SIZE = 12


@jit
def sign(x):  # type: ignore[no-untyped-def]
    """``np.sign`` of a float (keeps the sign of zero)."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0 * x


@jit
def switch(s, sat, bl):  # type: ignore[no-untyped-def]
    """Switching function: ``sgn(s)`` (``sat == 0``) or ``clip(s / Phi, -1, 1)``, ``Phi = bl``."""
    if sat != 0.0:
        return min(max(s / bl, -1.0), 1.0)
    return sign(s)


# ---- parameter specs and refusals shared by the laws' gains
#: Bound of the specs' ranges ("no bound" in practice).
BIG = 1e9
SWITCHING: tuple[str, ...] = ("sign", "saturation")


def double_spec(name: str, desc: str, lo: float | None = 0.0, hi: float | None = BIG) -> ParamSpec:
    """A ``double`` parameter in ``[lo, hi]`` (default ``[0, 1e9]``)."""
    return ParamSpec(name, "double", desc, lo, hi)


def array2_spec(name: str, desc: str, lo: float | None = 0.0, hi: float | None = BIG) -> ParamSpec:
    """A per-axis ``double_array`` of length 2, elements in ``[lo, hi]``."""
    return ParamSpec(name, "double_array", desc, lo, hi, length=2)


def choice_spec(
    name: str, desc: str, choices: tuple[str, ...], read_only: bool = False
) -> ParamSpec:
    """A ``string`` parameter with fixed choices."""
    return ParamSpec(name, "string", desc, choices=choices, read_only=read_only)


def gain_refused(condition: str, detail: str) -> ConfigError:
    """The error of a gain set that violates ``condition`` (the message names it)."""
    return ConfigError(f"gain refused: {condition} violated ({detail})")
