"""What every numba kernel of the package shares: the ``njit`` options, array types, helpers.

* :data:`jit`: ``@njit(cache=True, error_model="numpy", nogil=True)`` (divisions follow
  IEEE as numpy does instead of raising; the GIL is released for the compiled loop's
  threads; compiled code cached on disk, ``python -m isp_core.cli.warm``);
* :func:`compiled`: a kernel compiled for exactly one signature on first use;
* the array types of those signatures (``F1`` .. ``RO3``) and :func:`all_finite`.
"""

from __future__ import annotations

import math
from typing import Any

import numba
from numba import types as nt

__all__ = ["F1", "F2", "F3", "RO1", "RO2", "RO3", "all_finite", "compiled", "jit"]

jit = numba.njit(cache=True, error_model="numpy", nogil=True)

#: Writable C-contiguous float64 arrays of 1, 2, 3 dimensions.
F1 = nt.Array(nt.float64, 1, "C")
F2 = nt.Array(nt.float64, 2, "C")
F3 = nt.Array(nt.float64, 3, "C")
#: Read-only float64 arrays of any strides (broadcast views, the plant's truth).
RO1 = nt.Array(nt.float64, 1, "A", readonly=True)
RO2 = nt.Array(nt.float64, 2, "A", readonly=True)
RO3 = nt.Array(nt.float64, 3, "A", readonly=True)


@jit
def all_finite(a):  # type: ignore[no-untyped-def]
    """Whether every element of the 2-d array ``a`` is finite."""
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            if not math.isfinite(a[i, j]):
                return False
    return True


_KERNELS: dict[str, Any] = {}


def compiled(name: str, fn: Any, sig: Any) -> Any:
    """The dispatcher of ``fn`` with exactly one signature, compiled (or loaded) on first use.

    Parameters
    ----------
    name : str
        Unique key of the kernel (one dispatcher per name and process).
    fn : callable
        The pure-Python kernel source.
    sig : numba signature
    """
    disp = _KERNELS.get(name)
    if disp is None:
        disp = jit(fn)
        disp.compile(sig)
        disp.disable_compile()
        _KERNELS[name] = disp
    return disp
