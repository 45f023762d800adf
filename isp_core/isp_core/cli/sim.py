"""``isp-sim``: run scenarios offline with one or several controllers, write a run directory.

::

    isp-sim config/scenarios/case1.yaml --controllers bsmc_nn,bsmc,smc --out runs/case1
    isp-sim config/scenarios/sweep.yaml --controllers all --no-plots
    isp-sim config/scenarios/case1.yaml --set isp_controller:backstepping.k1=40 --seed 3
    isp-sim config/scenarios/case1.yaml --monte-carlo 200 --spread-file my_spreads.yaml
    isp-sim --from-bag runs/graph/bag --no-plots       # re-run a recorded run (docs/BAGS.md)

Scenario files are overlays on the default parameter files (``config/*.yaml``), merged
in order. The run directory (``isp_core.cli.rundir``) holds the time series per
controller (NPZ and CSV), ``metrics.json`` (with the scenario, seed, files and the exact
merged parameters), ``parameters.yaml`` and the plots. The comparison table (paper
Table 2 form) goes to stdout. Bad input: one line on stderr, exit code 2. Usage and
examples: ``docs/TOOLS.md``.
"""

from __future__ import annotations

import argparse
import contextlib
import multiprocessing
import os
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import fields
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
import yaml

from .. import __version__
from ..config import NODE_NAMES, ConfigError
from ..controllers import CONTROLLER_TYPES
from ..disturbances import isolation_specs
from ..metrics import (
    TABLE2_ROWS,
    IsolationCurve,
    Metrics,
    axis_metrics,
    format_table,
    percentiles,
    window_start_s,
)
from ..montecarlo import FACTOR_NAMES, MonteCarloParams, draw_perturbation
from ..plant import Perturbation
from ..simulation import AXES, Scenario, SimResult, simulate, validate_scenario
from . import rundir
from .warm import compile_notice, warm_up

__all__ = [
    "DEFAULT_CONTROLLERS",
    "apply_sets",
    "build_parser",
    "main",
    "parse_controllers",
    "parse_set",
]

#: The paper's three controllers, compared by default.
DEFAULT_CONTROLLERS: tuple[str, ...] = ("bsmc_nn", "bsmc", "smc")

_PROG = "isp-sim"


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (exit 2) instead of usage plus error."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of ``isp-sim``."""
    p = _Parser(
        prog=_PROG,
        description="Run ISP scenarios offline (closed loop, lock-step equivalent) and "
        "write time series, metrics.json and plots to a run directory.",
        epilog="Examples and the run-directory layout: docs/TOOLS.md",
    )
    p.add_argument(
        "scenarios",
        nargs="*",
        metavar="SCENARIO.yaml",
        help="scenario overlays on the default config/*.yaml, merged in order",
    )
    p.add_argument(
        "--controllers",
        default=None,
        help=f"comma-separated, from {', '.join(CONTROLLER_TYPES)}, or 'all' "
        f"(default {','.join(DEFAULT_CONTROLLERS)}; with --from-bag the bag's controller)",
    )
    p.add_argument(
        "--from-bag",
        type=Path,
        metavar="BAG",
        help="re-run a recorded run: the parameters stored in the bag (isp_params, "
        "isp_record --params-file) replace the default files; SCENARIO files overlay them",
    )
    p.add_argument("--out", type=Path, help="run directory (default runs/<scenario.name>)")
    p.add_argument(
        "--set",
        dest="sets",
        action="append",
        default=[],
        metavar="[NODE:]NAME=VALUE",
        help="override one parameter (repeatable); NODE is isp_plant, isp_controller, "
        "isp_swing_table or /** (default: every node that has NAME); VALUE is YAML",
    )
    p.add_argument("--duration", type=float, help="scenario.duration_s [s]")
    p.add_argument("--seed", type=int, help="scenario.seed")
    p.add_argument(
        "--axis",
        choices=("elevation", "azimuth", "both"),
        default="both",
        help="axes for metrics, table and plots (default both)",
    )
    p.add_argument(
        "--transient",
        type=float,
        help="metrics window starts this long after t = 0 [s] (default reference.rise_time_s)",
    )
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument(
        "--monte-carlo",
        nargs="?",
        type=int,
        const=-1,
        metavar="N",
        help="N perturbed members per controller in one batch (no N: monte_carlo.members)",
    )
    p.add_argument(
        "--spread-file",
        type=Path,
        action="append",
        default=[],
        help="params file with monte_carlo.* spreads (applied after the scenarios)",
    )
    p.add_argument(
        "--jobs",
        type=int,
        help="controllers run in parallel processes (default: min(controllers, CPUs))",
    )
    p.add_argument(
        "--table-style", choices=("markdown", "text"), default="markdown", help="table format"
    )
    p.add_argument("--quiet", action="store_true", help="print the tables only")
    return p


# ----------------------------------------------------------------------------- input


def parse_controllers(text: str) -> list[str]:
    """Controller types from ``"bsmc_nn,bsmc"`` or ``"all"`` (order kept, no repeats)."""
    names = [t.strip() for t in text.split(",") if t.strip()]
    if not names:
        raise ValueError("--controllers: no controller given")
    out: list[str] = []
    for name in names:
        expanded = list(CONTROLLER_TYPES) if name == "all" else [name]
        for n in expanded:
            if n not in CONTROLLER_TYPES:
                raise ValueError(
                    f"--controllers: unknown controller '{n}' (one of {', '.join(CONTROLLER_TYPES)}"
                    ", all)"
                )
            if n not in out:
                out.append(n)
    return out


def parse_set(text: str) -> tuple[str | None, str, Any]:
    """``"[NODE:]NAME=VALUE"`` -> ``(node or None, name, value)``; VALUE parsed as YAML."""
    left, sep, raw = text.partition("=")
    if not sep or not left.strip():
        raise ValueError(f"--set {text!r}: expected [NODE:]NAME=VALUE")
    node: str | None = None
    name = left.strip()
    if ":" in name:
        node, name = (part.strip() for part in name.split(":", 1))
        if node != "/**":
            node = node.lstrip("/")
        if node not in ("/**", *NODE_NAMES):
            raise ValueError(
                f"--set {text!r}: unknown node '{node}' (/**, {', '.join(NODE_NAMES)})"
            )
    if not name:
        raise ValueError(f"--set {text!r}: empty parameter name")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError as exc:
        raise ValueError(f"--set {text!r}: value is not YAML ({exc})") from exc
    if isinstance(value, Mapping):
        raise ValueError(f"--set {text!r}: value must be a scalar or a list")
    return (None if node == "/**" else node), name, value


def apply_sets(scenario: Scenario, sets: Sequence[str]) -> Scenario:
    """Apply ``--set`` overrides; a name must already exist in the node(s) it targets.

    Without a node (or with ``/**``) the value goes to every node that has the name,
    as a ``/**`` section does for the names each node reads.
    """
    sections = {
        "isp_plant": scenario.plant,
        "isp_controller": scenario.controller,
        "isp_swing_table": scenario.swing_table,
    }
    for text in sets:
        node, name, value = parse_set(text)
        targets = [node] if node is not None else [n for n, p in sections.items() if name in p]
        if node is not None and name not in sections[node]:
            raise ValueError(f"--set {text!r}: node {node} has no parameter '{name}' (typo?)")
        if not targets:
            raise ValueError(f"--set {text!r}: no node has a parameter '{name}' (typo?)")
        for t in targets:
            scenario = scenario.with_overrides(t, {name: value})
            sections[t] = getattr(scenario, _ATTR[t])
    return scenario


_ATTR = {"isp_plant": "plant", "isp_controller": "controller", "isp_swing_table": "swing_table"}


# ----------------------------------------------------------------------------- running


#: Seconds between two progress lines of a long run (the first after as long).
PROGRESS_EVERY_S = 5.0

#: Member-steps done, shared with the forked workers (set by _run_all before they start).
_DONE: Any = None


def _count(member_steps: int) -> None:
    if _DONE is not None:
        with _DONE.get_lock():
            _DONE.value += member_steps


def _simulate_one(
    scenario: Scenario, n_batch: int, perturbation: Perturbation | None
) -> tuple[SimResult, float]:
    t0 = time.perf_counter()
    res = simulate(scenario, n_batch=n_batch, perturbation=perturbation, progress=_count)
    return res, time.perf_counter() - t0


class _Progress:
    """Prints ``isp-sim: 45 % (...), 12 s, about 15 s left`` to stderr every few seconds."""

    def __init__(self, total: int, what: str, every_s: float = PROGRESS_EVERY_S) -> None:
        self.total = max(total, 1)
        self.what = what
        self.every_s = every_s
        self.t0 = time.perf_counter()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._loop, daemon=True)

    def __enter__(self) -> _Progress:
        self.thread.start()
        return self

    def __exit__(self, *_exc: object) -> None:
        self.stop.set()
        self.thread.join()

    def _loop(self) -> None:
        first: tuple[float, int] | None = None  # (time, steps done) when steps were first seen
        while not self.stop.wait(self.every_s):
            done = 0 if _DONE is None else int(_DONE.value)
            frac = min(done / self.total, 1.0)
            now = time.perf_counter()
            wall = now - self.t0
            if done == 0:
                text = f"preparing {self.what} (base motion, plants, controllers)"
            elif frac < 1.0:
                text = f"{100.0 * frac:.0f} % of {self.what}"
                if first is None:
                    first = (now, done)
                elif done > first[1]:
                    rate = (done - first[1]) / (now - first[0])
                    text += f", about {(self.total - done) / rate:.0f} s left"
            else:
                text = f"{self.what} done, collecting the results"
            print(f"{_PROG}: {text} ({wall:.0f} s)", file=sys.stderr, flush=True)


def _run_all(
    scenario: Scenario,
    controllers: Sequence[str],
    n_batch: int,
    perturbation: Perturbation | None,
    jobs: int,
    show_progress: bool = False,
) -> dict[str, tuple[SimResult, float]]:
    """Every controller on the scenario; a progress line every few seconds when asked."""
    global _DONE
    cases = [scenario.with_controller(c) for c in controllers]  # same length by construction
    ctx = multiprocessing.get_context("fork")
    _DONE = ctx.Value("q", 0)  # shared memory: the forked workers inherit it
    n_steps = round(scenario.duration_s * float(scenario.plant["timing.control_rate_hz"]))
    what = f"{len(cases)} x {n_batch} x {n_steps} member-steps"
    progress = _Progress(len(cases) * n_batch * n_steps, what) if show_progress else None
    try:
        with progress if progress is not None else contextlib.nullcontext():
            if jobs <= 1 or len(cases) == 1:
                return {
                    c: _simulate_one(s, n_batch, perturbation)
                    for c, s in zip(controllers, cases, strict=True)
                }
            # fork: the workers inherit the loaded modules (and any compiled plant kernels)
            with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
                futures = [pool.submit(_simulate_one, s, n_batch, perturbation) for s in cases]
                return {c: f.result() for c, f in zip(controllers, futures, strict=True)}
    finally:
        _DONE = None


def _percentile_metrics(pct: Mapping[str, Mapping[str, float]], key: str) -> Metrics:
    """A Metrics holding one percentile of every metric (for the side-by-side table)."""
    values: dict[str, Any] = {
        f.name: pct[f.name][key] if f.name in pct else None for f in fields(Metrics)
    }
    return Metrics(**values)


def _label(ctrl: str) -> str:
    from .plots import CONTROLLER_LABELS

    return CONTROLLER_LABELS.get(ctrl, ctrl)


def _run(args: argparse.Namespace) -> int:
    def say(msg: str) -> None:
        if not args.quiet:
            print(msg, flush=True)

    for path in [*args.scenarios, *args.spread_file]:
        if not Path(path).is_file():
            raise ConfigError(f"{path}: no such parameter file")
    if args.from_bag is not None:
        from ..simulation import scenario_from_bag

        scenario = scenario_from_bag(args.from_bag, [*args.scenarios, *args.spread_file])
        default_ctrl = str(scenario.controller.get("type", ",".join(DEFAULT_CONTROLLERS)))
    else:
        scenario = Scenario.load([*args.scenarios, *args.spread_file])
        default_ctrl = ",".join(DEFAULT_CONTROLLERS)
    controllers = parse_controllers(args.controllers or default_ctrl)
    scenario = apply_sets(scenario, args.sets)
    top: dict[str, Any] = {}
    if args.duration is not None:
        top["scenario.duration_s"] = args.duration
    if args.seed is not None:
        top["scenario.seed"] = args.seed
    if top:
        scenario = scenario.with_overrides("/**", top)
    name, duration, seed = scenario.name, scenario.duration_s, scenario.seed
    with compile_notice(_PROG):
        # every parameter is checked before anything derived from them (the metrics window)
        validate_scenario(scenario)
        # kernels compiled (or loaded) once here, not in each worker
        warm_up(scenario)
    try:
        transient = window_start_s(scenario.swing_table, duration, args.transient)
    except ValueError as exc:
        if "window" not in str(exc):
            raise
        raise ValueError(f"{exc}; use --transient or a longer --duration") from None
    axes = [0, 1] if args.axis == "both" else [AXES.index(args.axis)]
    specs, notes = isolation_specs(scenario.swing_table)

    mc: MonteCarloParams | None = None
    n_batch = 1
    perturbation: Perturbation | None = None
    if args.monte_carlo is not None:
        mc = MonteCarloParams.from_params(scenario.plant)
        n_batch = mc.members if args.monte_carlo == -1 else args.monte_carlo
        if n_batch < 1:
            raise ValueError(f"--monte-carlo must be >= 1, got {n_batch}")
        perturbation = draw_perturbation(mc, seed, range(n_batch))

    out_dir = args.out if args.out is not None else Path("runs") / name
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs = args.jobs if args.jobs is not None else min(len(controllers), os.cpu_count() or 1)
    if jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {jobs}")

    what = f"{n_batch} members x " if mc is not None else ""
    say(
        f"{_PROG}: {name}, {duration:g} s, seed {seed}, {what}{', '.join(controllers)} "
        f"({jobs} process{'es' if jobs > 1 else ''}) -> {out_dir}"
    )
    t_start = time.perf_counter()
    runs = _run_all(scenario, controllers, n_batch, perturbation, jobs, not args.quiet)
    results = {c: r for c, (r, _) in runs.items()}

    record: dict[str, Any] = {
        "tool": f"{_PROG} {__version__}",
        "command": [_PROG, *sys.argv[1:]] if args.argv is None else [_PROG, *args.argv],
        "scenario": name,
        "seed": seed,
        "duration_s": duration,
        "transient_s": transient,
        "axes": [AXES[a] for a in axes],
        "controllers": controllers,
        "parameter_files": list(scenario.sources),
        "overrides": list(args.sets) + [f"/**:{k}={v}" for k, v in top.items()],
        "parameters": {
            "isp_plant": dict(scenario.plant),
            "isp_controller": dict(scenario.controller),
            "isp_swing_table": dict(scenario.swing_table),
        },
        "isolation": {
            AXES[a]: {
                "base_axis": "xyz"[s.base_axis],
                "frequency_hz": s.frequency_hz,
                "stepped_sweep": s.segments is not None,
            }
            for a, s in specs.items()
        },
        "metrics": {},
    }
    if mc is not None:
        assert perturbation is not None
        record["monte_carlo"] = {
            "members": n_batch,
            "distribution": mc.distribution,
            "ranges": {k: list(v) for k, v in mc.ranges.items()},
            "factors": {k: getattr(perturbation, k).tolist() for k in FACTOR_NAMES},
            "timeseries_member": 0,
        }

    tables: dict[int, dict[str, Metrics]] = {a: {} for a in axes}
    curves: dict[int, dict[str, IsolationCurve]] = {a: {} for a in axes}
    for ctrl, (res, wall) in runs.items():
        entry: dict[str, Any] = {"wall_time_s": wall}
        per_axis: dict[int, list[Metrics]] = {}
        for a in axes:
            members, curve, axis_notes = axis_metrics(res, a, transient, specs.get(a))
            per_axis[a] = members
            notes += [n for n in axis_notes if n not in notes]
            ax_entry: dict[str, Any]
            if mc is None:
                ax_entry = {**members[0].to_dict()}
                tables[a][_label(ctrl)] = members[0]
            else:
                pct = percentiles(members)
                ax_entry = {"percentiles": pct, "members": [m.to_dict() for m in members]}
                for key in ("p5", "p50", "p95"):
                    tables[a][f"{_label(ctrl)} {key}"] = _percentile_metrics(pct, key)
            if curve is not None:
                curves[a][ctrl] = curve
                ax_entry["isolation_curve"] = {
                    "frequency_hz": curve.frequency_hz,
                    "isolation_db": curve.isolation_db[0] if mc is None else curve.isolation_db,
                    "los_rate_amplitude_rad_s": curve.los_rate_amplitude_rad_s[0]
                    if mc is None
                    else curve.los_rate_amplitude_rad_s,
                    "base_rate_amplitude_rad_s": curve.base_rate_amplitude_rad_s[0]
                    if mc is None
                    else curve.base_rate_amplitude_rad_s,
                }
            entry[AXES[a]] = ax_entry
        record["metrics"][ctrl] = entry
        rundir.write_timeseries(out_dir, res, member=0)
        if mc is not None:
            _write_member_table(out_dir, ctrl, per_axis, perturbation)
    record["notes"] = notes
    rundir.write_json(out_dir / "metrics.json", record)
    rundir.write_parameters_yaml(out_dir / "parameters.yaml", scenario)

    for a in axes:
        rows = [k for k, _ in TABLE2_ROWS] if mc is not None else None
        head = f"\n{name}, {AXES[a]} (window t >= {transient:g} s"
        head += f", percentiles over {n_batch} members):" if mc is not None else "):"
        print(head)
        print(format_table(tables[a], rows=rows, style=args.table_style), end="")
        for ctrl, curve in curves[a].items():
            med_db = np.median(curve.isolation_db, axis=0)
            pairs = ", ".join(
                f"{f:g} Hz {db:.1f} dB" for f, db in zip(curve.frequency_hz, med_db, strict=True)
            )
            print(f"isolation {_label(ctrl)}: {pairs}")
    for note in notes:
        say(f"note: {note}")

    if not args.no_plots:
        from . import plots

        n_png = 0
        for a in axes:
            if mc is None:
                n_png += len(plots.plot_axis(results, a, out_dir))
            else:
                n_png += len(plots.plot_monte_carlo(results, a, out_dir, steady_from_s=transient))
            if curves[a]:
                plots.plot_isolation(curves[a], a, out_dir, name)
                n_png += 1
        say(f"{n_png} plots in {out_dir}")
    say(f"done in {time.perf_counter() - t_start:.1f} s: {out_dir / 'metrics.json'}")
    return 0


def _write_member_table(
    out_dir: Path,
    ctrl: str,
    per_axis: Mapping[int, Sequence[Metrics]],
    perturbation: Perturbation | None,
) -> Path:
    """``monte_carlo_<controller>.csv``: member, factors and the Table 2 metrics per axis."""
    assert perturbation is not None
    n = len(perturbation.inertia_factor)
    header = ["member", *FACTOR_NAMES]
    cols: list[Any] = [np.arange(n), *(getattr(perturbation, k) for k in FACTOR_NAMES)]
    for a, members in per_axis.items():
        for key, _ in TABLE2_ROWS:
            header.append(f"{key}_{AXES[a]}")
            cols.append(np.array([getattr(m, key) for m in members], dtype=np.float64))
    path = out_dir / f"monte_carlo_{ctrl}.csv"
    table = np.stack(cols, axis=1)
    np.savetxt(path, table, delimiter=",", header=",".join(header), comments="", fmt="%.10g")
    return path


def _one_line(exc: BaseException) -> str:
    text = str(exc) or type(exc).__name__
    return "; ".join(part.strip() for part in text.splitlines() if part.strip())


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``isp-sim``; returns the exit code (0 ok, 2 bad input)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (2), already printed
        return exc.code if isinstance(exc.code, int) else 2
    args.argv = None if argv is None else list(argv)
    try:
        return _run(args)
    except (ConfigError, ValueError, OSError) as exc:
        print(f"{_PROG}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{_PROG}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
