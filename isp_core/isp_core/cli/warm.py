"""Compile the numba kernels once, ahead of the first run (``make build`` calls it).

::

    python -m isp_core.cli.warm

The plant, controller, gyro and closed-loop kernels are ``@njit(cache=True)``: the first
process that uses them on a machine (or after their source changed) compiles them, about
a minute on a small machine, and stores them in numba's cache (``__pycache__`` beside the
sources, or ``$NUMBA_CACHE_DIR``); later processes load them in well under a second.
:func:`warm_up` runs the two loops the tools and nodes use (the compiled loop of
``isp-sim`` and the step-by-step loop of the nodes) for two steps, so that the cache is
full before a user's first run. :func:`compile_notice` prints one line when such a
compilation holds a tool up.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, TextIO

if TYPE_CHECKING:
    from ..simulation import Scenario

__all__ = ["NOTICE_AFTER_S", "compile_notice", "main", "warm_up"]

#: A start-up step that takes longer than this [s] is compiling (loading the cached kernels
#: takes about 2 s with the imports, a compilation about a minute).
NOTICE_AFTER_S = 5.0


@contextmanager
def compile_notice(
    prog: str, after_s: float = NOTICE_AFTER_S, stream: TextIO | None = None
) -> Iterator[None]:
    """Print one line to ``stream`` (stderr) if the body runs longer than ``after_s`` [s].

    Wrap the first use of the kernels in it: with a warm cache the body is quick and
    nothing is printed; while numba compiles, the user learns what the wait is.
    """
    out = sys.stderr if stream is None else stream

    def say() -> None:
        print(
            f"{prog}: compiling the numba kernels (first run on this machine or after a "
            "code change, about a minute; cached afterwards, `make build` does it ahead)",
            file=out,
            flush=True,
        )

    timer = threading.Timer(after_s, say)
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()


def warm_up(scenario: Scenario | None = None) -> float:
    """Run both loops for two steps; returns the wall time [s].

    Parameters
    ----------
    scenario : Scenario, optional
        The case to run (default: the default files); only its first two steps run.
    """
    from ..simulation import Scenario, _simulate

    t0 = time.perf_counter()
    base = Scenario.load() if scenario is None else scenario
    short = base.with_overrides("/**", {"scenario.duration_s": 0.002})
    _simulate(short, 1, None, None, compiled=True)
    _simulate(short, 1, None, None, compiled=False)
    from .. import _safety_kernel

    _safety_kernel.load()  # the supervisor's (every real-time controller node runs it)
    return time.perf_counter() - t0


def main() -> int:
    """Entry point of ``python -m isp_core.cli.warm``."""
    print("isp_core: compiling the numba kernels into the cache (once; about a minute)...")
    print(f"isp_core: kernels ready ({warm_up():.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
