"""Speed of the plant step: compiled kernel vs the numpy reference (prints, asserts nothing).

1. Time per ``GimbalPlant.step`` at N = 1 and N = 1000 (per member too) for
   ``backend="kernel"`` and ``backend="numpy"``, and their ratio.
2. Wall time of a 10 s run (10,000 steps at 1 kHz) at N = 1: moving joints,
   and joints stuck by stiction; the real-time factor.
3. ``--compile``: first-call time with an empty numba cache (compilation) and with
   the cache filled (load), each in a fresh interpreter (temporary
   ``NUMBA_CACHE_DIR``).

    .venv/bin/python bench/bench_plant.py [--compile] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
FILES = [REPO / "config" / f for f in ("gimbal.yaml", "scenario.yaml", "plant.yaml")]

FIRST_CALL = r"""
import sys, time
import numpy as np
t0 = time.perf_counter()
from isp_core.config import load_node_params
from isp_core.plant import GimbalPlant, PlantParams, level_base
t1 = time.perf_counter()
p = PlantParams.from_params(load_node_params("isp_plant", files=sys.argv[1:]))
pl = GimbalPlant(p, 1)
pl.reset(np.zeros((1, 2)))
b = level_base(1)
pl.step(np.array([[0.1, 0.0]]), b, b)
t2 = time.perf_counter()
print(f"{t1 - t0:.3f} {t2 - t1:.3f}")
"""


def _plant(backend: str, n: int):  # type: ignore[no-untyped-def]
    from isp_core.plant import GimbalPlant, PlantParams

    from isp_core.config import load_node_params

    p = PlantParams.from_params(load_node_params("isp_plant", files=FILES))
    return GimbalPlant(p, n, backend=backend)  # type: ignore[arg-type]


def _time_steps(backend: str, n: int, steps: int, repeat: int, cmd_nm: float = 0.1) -> float:
    """Best-of-``repeat`` seconds per step (moving base, time-varying command)."""
    from isp_core.plant import level_base

    pl = _plant(backend, n)
    rng = np.random.default_rng(0)
    pl.reset(rng.uniform(-0.3, 0.3, (n, 2)))
    base = level_base(n)
    cmds = cmd_nm * np.sin(0.01 * np.arange(steps))[:, None, None] * np.ones((1, n, 2))
    pl.step(cmds[0], base, base)  # compile / load outside the timing
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for k in range(steps):
            pl.step(cmds[k], base, base)
        best = min(best, (time.perf_counter() - t0) / steps)
    return best


def _run_10s(backend: str, cmd_nm: float) -> float:
    from isp_core.plant import level_base

    pl = _plant(backend, 1)
    pl.reset(np.zeros((1, 2)))
    base = level_base(1)
    cmd = np.array([[cmd_nm, cmd_nm]])
    pl.step(cmd, base, base)
    t0 = time.perf_counter()
    for _ in range(10_000):
        pl.step(cmd, base, base)
    return time.perf_counter() - t0


def _first_call(cache_dir: str) -> tuple[float, float]:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run(
        [sys.executable, "-c", FIRST_CALL, *map(str, FILES)],
        env=env,
        check=True,
        capture_output=True,
        text=True,
    ).stdout.split()
    return float(out[0]), float(out[1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--compile", action="store_true", help="measure compile and cache load")
    ap.add_argument("--repeat", type=int, default=3, help="best of this many timings")
    args = ap.parse_args()

    print("GimbalPlant.step, time per control period (best of", args.repeat, "runs)")
    print(f"{'N':>6} {'kernel [us]':>12} {'numpy [us]':>12} {'ratio':>8} {'kernel/member':>14}")
    for n, steps_k, steps_n in ((1, 5000, 300), (1000, 300, 20)):
        tk = _time_steps("kernel", n, steps_k, args.repeat)
        tn = _time_steps("numpy", n, steps_n, args.repeat)
        print(f"{n:>6} {tk * 1e6:12.2f} {tn * 1e6:12.1f} {tn / tk:8.1f} {tk / n * 1e6:12.3f} us")

    print("\n10 s run at 1 kHz, N = 1 (kernel):")
    for label, cmd in (("moving (0.1 N m)", 0.1), ("stuck (0.02 N m < M_s)", 0.02)):
        wall = _run_10s("kernel", cmd)
        print(f"  {label:24s} {wall:7.3f} s wall = {10.0 / wall:7.0f} x real time")

    if args.compile:
        with tempfile.TemporaryDirectory() as d:
            imp, first = _first_call(d)
            imp2, cached = _first_call(d)
        print("\nfirst reset + step in a fresh interpreter (import time apart):")
        print(f"  empty numba cache (compile): {first:6.2f} s   (import {imp:.2f} s)")
        print(f"  filled cache (load):         {cached:6.2f} s   (import {imp2:.2f} s)")


if __name__ == "__main__":
    main()
