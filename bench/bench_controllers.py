"""Speed of the controller step and the gyro sample: compiled kernel vs numpy (prints only).

1. Microseconds per ``controller.step`` for every controller type at N = 1 and
   N = 1000 (and per member), the compiled controller (``make_controller``) vs the
   vectorised numpy oracle of the tests (``tests/core/controller_oracle.py``), with the
   inputs the offline loop gives (gyro every step, encoder every 8th step, a smooth
   reference; broadcast reference rows for N > 1 as ``simulate`` passes them); and the
   compiled BSMC-NN inside the safety supervisor (``isp_core.safety``, compiled) vs
   inside the tests' numpy oracle of the supervisor (``tests/core/safety_oracle.py``).
2. Microseconds per ``RateGyro.sample`` with every error term on (noise, turn-on bias,
   random walk, scale factor, range, quantisation).
3. ``--compile``: first-call time with an empty numba cache (compilation) and with the
   cache filled (load), each in a fresh interpreter (temporary ``NUMBA_CACHE_DIR``).

The machine may be shared: each figure is the best of ``--repeat`` runs.

    .venv/bin/python bench/bench_controllers.py [--compile] [--repeat 3] [--steps 2000]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
KINDS = ("bsmc_nn", "bsmc", "smc", "pid", "adrc")

FIRST_CALL = r"""
import time
import numpy as np
t0 = time.perf_counter()
from isp_core.config import load_node_params
from isp_core.controllers import make_controller
from isp_core.sensors import GyroParams, RateGyro
t1 = time.perf_counter()
c = make_controller(load_node_params("isp_controller"), 1)
c.reset(np.zeros((1, 2)), np.zeros((1, 2)))
z = np.zeros((1, 2))
c.step(0.0, np.zeros((1, 3)), z, type("R", (), dict(angle_rad=z, rate_rad_s=z, accel_rad_s2=z)))
t2 = time.perf_counter()
g = RateGyro(GyroParams.from_params(load_node_params("isp_plant")), 1, 1e-3, 0)
g.sample(np.zeros((1, 3)))
t3 = time.perf_counter()
print(f"{t1 - t0:.3f} {t2 - t1:.3f} {t3 - t2:.3f}")
"""


def _inputs(n: int, steps: int) -> tuple[Any, Any, Any]:
    rng = np.random.default_rng(0)
    t = np.arange(steps) * 1e-3
    gyro = 0.3 * np.sin(7.0 * t)[:, None, None] + 0.01 * rng.normal(size=(steps, n, 3))
    enc = 0.1 + 0.01 * rng.normal(size=(steps, n, 2))
    ang = 0.05 * np.stack([np.sin(3.0 * t), np.cos(2.0 * t)], axis=1)
    refs = (ang, np.gradient(ang, t, axis=0), np.gradient(np.gradient(ang, t, axis=0), t, axis=0))
    return gyro, enc, refs


def _oracle_maker() -> Any:
    """``make_oracle`` of the tests' numpy oracle, loaded from its files (not a package)."""
    import importlib.util

    mod: Any = None
    for name in ("estimator_oracle", "controller_oracle"):  # the second imports the first
        if name not in sys.modules:
            path = REPO / "tests" / "core" / f"{name}.py"
            spec = importlib.util.spec_from_file_location(name, path)
            assert spec is not None and spec.loader is not None
            sys.modules[name] = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(sys.modules[name])
        mod = sys.modules[name]
    return mod.make_oracle


def _supervised_maker(backend: str) -> Any:
    """``make(flat, n)``: the compiled BSMC-NN in the supervisor, compiled or numpy oracle."""
    from isp_core.controllers import make_controller
    from isp_core.safety import SafetySupervisor

    cls: Any = SafetySupervisor
    if backend == "numpy":
        import importlib.util

        if "safety_oracle" not in sys.modules:
            path = REPO / "tests" / "core" / "safety_oracle.py"
            spec = importlib.util.spec_from_file_location("safety_oracle", path)
            assert spec is not None and spec.loader is not None
            sys.modules["safety_oracle"] = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(sys.modules["safety_oracle"])
        oracle = sys.modules["safety_oracle"].OracleSupervisor

        def make(flat: Any, n: int) -> Any:
            sup = SafetySupervisor.from_params(make_controller(flat, n), flat)
            return oracle(sup.inner, sup.params, sup._lim, sup._max_wn)

        return make
    return lambda flat, n: cls.from_params(make_controller(flat, n), flat)


def _time_controller(
    kind: str, backend: str, n: int, steps: int, repeat: int, supervised: bool = False
) -> float:
    from isp_core.controllers import make_controller

    from isp_core.config import load_node_params

    if supervised:
        make = _supervised_maker(backend)
    elif backend == "numpy":
        make = _oracle_maker()
    else:
        make = make_controller
    p = load_node_params("isp_controller")
    p["type"] = kind
    gyro, enc, refs = _inputs(n, steps)
    if n == 1:
        ref = [SimpleNamespace(**dict(zip(("angle_rad", "rate_rad_s", "accel_rad_s2"),
                                          (r[k : k + 1] for r in refs), strict=True)))
               for k in range(steps)]  # fmt: skip
    else:
        ref = [SimpleNamespace(**dict(zip(("angle_rad", "rate_rad_s", "accel_rad_s2"),
                                          (np.broadcast_to(r[k], (n, 2)) for r in refs),
                                          strict=True)))
               for k in range(steps)]  # fmt: skip
    encs = [enc[k] if k % 8 == 0 else None for k in range(steps)]
    gy = [gyro[k] for k in range(steps)]
    c = make(p, n)
    best = np.inf
    for _ in range(repeat):
        c.reset(np.zeros((n, 2)), np.full((n, 2), 0.1))
        t0 = time.perf_counter()
        for k in range(steps):
            c.step(k * 1e-3, gy[k], encs[k], ref[k])
        best = min(best, (time.perf_counter() - t0) / steps)
    return best


def _time_gyro(backend: str, n: int, steps: int, repeat: int) -> float:
    from isp_core.sensors import GyroParams, RateGyro

    from isp_core.config import load_node_params

    flat = load_node_params("isp_plant")
    flat.update({
        "sensors.gyro.ideal": False,
        "sensors.gyro.noise_density_rad_s_sqrt_hz": 1e-4,
        "sensors.gyro.turn_on_bias_sigma_rad_s": 1e-4,
        "sensors.gyro.bias_random_walk_rad_s2_sqrt_hz": 1e-5,
        "sensors.gyro.resolution_rad_s": 1e-6,
        "sensors.gyro.range_rad_s": 5.0,
    })  # fmt: skip
    g = RateGyro(GyroParams.from_params(flat), n, 1e-3, 0, backend=backend)
    # a read-only view, as GimbalPlant.truth.omega_p_rad_s
    omega = np.random.default_rng(1).normal(size=(n, 3))
    omega.setflags(write=False)
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(steps):
            g.sample(omega)
        best = min(best, (time.perf_counter() - t0) / steps)
    return best


def _first_call(cache_dir: str) -> list[float]:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run(
        [sys.executable, "-c", FIRST_CALL], env=env, capture_output=True, text=True, check=True
    )
    return [float(x) for x in out.stdout.split()]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--compile", action="store_true", help="also time compilation / cache load")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--steps", type=int, default=2000, help="steps per timing at N = 1")
    ap.add_argument("--members", type=int, default=1000, help="batch size of the second column")
    a = ap.parse_args()
    n_big = a.members
    steps_big = max(20, a.steps // 20)

    print(
        "controller step [us]        N=1 kernel   numpy  ratio |"
        f"  N={n_big} kernel    numpy  ratio | kernel member-steps/s"
    )
    for kind in KINDS:
        k1 = _time_controller(kind, "kernel", 1, a.steps, a.repeat)
        n1 = _time_controller(kind, "numpy", 1, max(200, a.steps // 4), a.repeat)
        kb = _time_controller(kind, "kernel", n_big, steps_big, a.repeat)
        nb = _time_controller(kind, "numpy", n_big, max(10, steps_big // 4), a.repeat)
        print(
            f"  {kind:8s}              {1e6 * k1:9.2f} {1e6 * n1:7.1f} {n1 / k1:6.1f} |"
            f" {1e6 * kb:12.1f} {1e6 * nb:8.0f} {nb / kb:6.1f} | {n_big / kb:12.3g}"
        )
    # the safety supervisor around the compiled BSMC-NN (every real-time controller node)
    sk1 = _time_controller("bsmc_nn", "kernel", 1, a.steps, a.repeat, supervised=True)
    sn1 = _time_controller("bsmc_nn", "numpy", 1, max(200, a.steps // 4), a.repeat, True)
    skb = _time_controller("bsmc_nn", "kernel", n_big, steps_big, a.repeat, supervised=True)
    snb = _time_controller("bsmc_nn", "numpy", n_big, max(10, steps_big // 4), a.repeat, True)
    print(
        f"  bsmc_nn + supervisor  {1e6 * sk1:9.2f} {1e6 * sn1:7.1f} {sn1 / sk1:6.1f} |"
        f" {1e6 * skb:12.1f} {1e6 * snb:8.0f} {snb / skb:6.1f} | {n_big / skb:12.3g}"
        "  (numpy: the oracle supervisor)"
    )
    gk = _time_gyro("kernel", 1, a.steps * 5, a.repeat)
    gn = _time_gyro("numpy", 1, a.steps, a.repeat)
    gkb = _time_gyro("kernel", n_big, steps_big, a.repeat)
    gnb = _time_gyro("numpy", n_big, steps_big, a.repeat)
    print(
        f"gyro sample [us]            {1e6 * gk:9.2f} {1e6 * gn:7.1f} {gn / gk:6.1f} |"
        f" {1e6 * gkb:12.1f} {1e6 * gnb:8.0f} {gnb / gkb:6.1f}"
    )
    if a.compile:
        with tempfile.TemporaryDirectory() as tmp:
            cold = _first_call(tmp)
            warm = _first_call(tmp)
        print(
            f"first call (fresh interpreter): import {cold[0]:.2f} s; controller "
            f"{cold[1]:.2f} s compile / {warm[1]:.2f} s cached; gyro {cold[2]:.2f} s compile "
            f"/ {warm[2]:.2f} s cached"
        )


if __name__ == "__main__":
    main()
