"""What every numba kernel of the package shares: the ``njit`` options, array types, helpers.

* :data:`jit`: ``@njit(cache=True, error_model="numpy", nogil=True)`` (divisions follow
  IEEE as numpy does instead of raising; the GIL is released for the compiled loop's
  threads; compiled code cached on disk, ``python -m isp_core.cli.warm``);
* :func:`compiled`: a kernel compiled for exactly one signature on first use;
* the array types of those signatures (``F1`` .. ``RO3``) and :func:`all_finite`.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import Any

import numba
from numba import types as nt

__all__ = ["F1", "F2", "F3", "RO1", "RO2", "RO3", "all_finite", "compiled", "jit"]

#: The package's sources, whose digest keys the on-disk cache of compiled code.
_PACKAGE = Path(__file__).resolve().parent
_STAMP = _PACKAGE / "__pycache__" / "numba-sources.sha1"


def _drop_stale_cache() -> None:
    """Delete the package's cached compiled code when any of its sources changed.

    numba re-validates a cached function against its own file only: a kernel whose
    module is unchanged keeps the constants it inlined from another (a state layout in
    ``controllers/law.py``) and silently runs the old layout after an update. So the
    whole cache goes when the digest of every source differs from the one it was built
    from. Best effort: a read-only install keeps its cache (numba's own checks apply).
    """
    digest = hashlib.sha1()
    sources = sorted(_PACKAGE.rglob("*.py"))
    for path in sources:
        digest.update(path.relative_to(_PACKAGE).as_posix().encode())
        digest.update(path.read_bytes())
    stamp = digest.hexdigest()
    try:
        if _STAMP.read_text() == stamp:
            return
    except OSError:
        pass
    try:
        for cache in _PACKAGE.rglob("__pycache__/*.nb[ic]"):
            cache.unlink(missing_ok=True)
        _STAMP.parent.mkdir(exist_ok=True)
        _STAMP.write_text(stamp)
    except OSError:
        pass


_drop_stale_cache()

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
