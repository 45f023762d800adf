"""Metrics table and plots from recorded bags, by the offline tool's code path.

    python -m isp_core.cli.report BAG [BAG ...] [--out DIR] [--no-plots]
        [--scenario FILE] [--params-file FILE] [--label NAME ...] [--namespace NS]
        [--axes elevation azimuth] [--transient S] [--table-style text|markdown]

Each bag (a rosbag2 MCAP directory written by ``isp_record``, or any rosbag2 MCAP bag
holding the graph's topics) becomes an ``isp_core.simulation.SimResult`` (N = 1) on
the offline sample grid, through the small table :data:`BAG_TOPICS` (topic -> arrays).
From there everything is the offline tool's, from ``isp_core.metrics``: the metrics
window (``window_start_s``), the isolation spec from the base-motion profile
(``isp_core.disturbances.isolation_specs``), the per-axis metrics (``axis_metrics`` ->
``SimResult.metrics``), the table (``format_table``) and the figures
(``isp_core.cli.plots``). Several bags appear side by side, one column (and one curve)
per bag. ``isp-graph`` computes its table through :func:`bag_figures` too.

The run's parameters (controller type, drive limit, profile, rise time) come from the
bag's ``isp_params`` metadata record (``isp_record --params-file ...``), else from the
default parameter files plus ``--scenario`` / ``--params-file`` overlays.

Alignment (``docs/INTERFACES.md``): truth sample ``k`` holds the state at ``t_k`` and
the torque applied over the period that *ended* at ``t_k``; the offline sample ``k``
holds the torque of ``[t_k, t_{k+1})``, so the applied and friction torques are taken
from truth sample ``k + 1`` and the grid is ``k = 0 .. K - 2`` (``K`` truth samples),
exactly the offline ``T = n_steps`` samples. Reference, torque command, base motion,
gyro and controller signals are matched to ``k`` by their stamps. A missing required
topic, a topic of another type, a gap in a stream or an unusable file gives one line
on stderr and exit code 2; the bags are opened read-only.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
from numpy.typing import NDArray

from ..bag import BagError, BagReader
from ..config import ConfigError, check_params_file, known_names, load_node_params
from ..disturbances import isolation_specs
from ..layout import multiarray_samples
from ..metrics import (
    IsolationCurve,
    Metrics,
    axis_metrics,
    format_table,
    window_start_s,
)
from ..simulation import AXES, SimResult

__all__ = [
    "BAG_TOPICS",
    "BagFigures",
    "BagRun",
    "TopicSpec",
    "bag_figures",
    "bag_params",
    "main",
    "read_bag",
    "read_bag_result",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class TopicSpec:
    """One topic the report reads: where, what type, and whether it is required."""

    key: str
    topic: str  # relative to the namespace (``--namespace``), as the nodes name it
    type: str
    required: bool
    what: str


#: The topics a report reads (names and types of docs/INTERFACES.md).
BAG_TOPICS: tuple[TopicSpec, ...] = (
    TopicSpec("truth", "isp/truth", "std_msgs/msg/Float64MultiArray", True, "ground truth"),
    TopicSpec(
        "reference", "isp/reference", "trajectory_msgs/msg/JointTrajectory", True, "reference"
    ),
    # without it, the command as sent is the controller signals' torque_sat_nm (same doubles)
    TopicSpec("command", "isp/torque_command", "sensor_msgs/msg/JointState", False, "torque"),
    TopicSpec(
        "base",
        "isp/base/motion",
        "trajectory_msgs/msg/MultiDOFJointTrajectory",
        True,
        "base motion",
    ),
    TopicSpec("gyro", "isp/gyro", "sensor_msgs/msg/Imu", False, "gyro"),
    TopicSpec(
        "signals",
        "isp/controller/signals",
        "std_msgs/msg/Float64MultiArray",
        False,
        "controller signals",
    ),
)

#: The base motion of bags recorded before it went in blocks (read when the bag lacks
#: the block topic).
LEGACY_BASE = TopicSpec("base", "isp/base/imu", "sensor_msgs/msg/Imu", True, "base motion")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        self.exit(2, f"isp-report: error: {message}\n")


def _stamp_ns(msg: Any) -> int:
    st = msg.header.stamp
    return int(st.sec) * 1_000_000_000 + int(st.nanosec)


def _multiarray(msg: Any) -> list[tuple[float, dict[str, FloatArray]]]:
    """Samples of a block message (:func:`isp_core.layout.multiarray_samples`)."""
    dims = [(str(d.label), int(d.size), int(d.stride)) for d in msg.layout.dim]
    data = np.asarray(msg.data, dtype=np.float64)
    return multiarray_samples(dims, int(msg.layout.data_offset), data)


def _joint_names(msg: Any) -> list[str]:
    return [str(n) for n in msg.name]


Extracted = list[tuple[int, dict[str, FloatArray]]]


# key -> extractor(message) -> [(sample time [ns], {field: values})], one per sample
def _x_truth(msg: Any) -> Extracted:
    return [(round(t_s * 1e9), rows) for t_s, rows in _multiarray(msg)]


def _points(msg: Any, what: str, fields: Callable[[Any], dict[str, FloatArray]]) -> Extracted:
    """The points of a trajectory block, each at header stamp + its ``time_from_start``."""
    if len(msg.points) < 1:
        raise ValueError(f"{what} without points")
    t0 = _stamp_ns(msg)
    out: Extracted = []
    for p in msg.points:
        d = p.time_from_start
        out.append((t0 + int(d.sec) * 1_000_000_000 + int(d.nanosec), fields(p)))
    return out


def _x_reference(msg: Any) -> Extracted:
    return _points(
        msg,
        "reference",
        lambda p: {
            "angle": np.asarray(p.positions, dtype=np.float64),
            "rate": np.asarray(p.velocities, dtype=np.float64),
        },
    )


def _x_command(msg: Any) -> Extracted:
    return [(_stamp_ns(msg), {"effort": np.asarray(msg.effort, dtype=np.float64)})]


def _x_base_motion(msg: Any) -> Extracted:
    def rate(p: Any) -> dict[str, FloatArray]:
        w = p.velocities[0].angular  # the rate of B in B (docs/INTERFACES.md)
        return {"rate": np.array([w.x, w.y, w.z], dtype=np.float64)}

    return _points(msg, "base motion", rate)


def _x_imu(msg: Any) -> Extracted:
    w = msg.angular_velocity
    return [(_stamp_ns(msg), {"rate": np.array([w.x, w.y, w.z], dtype=np.float64)})]


_EXTRACT: dict[str, Callable[[Any], Extracted]] = {
    "truth": _x_truth,
    "reference": _x_reference,
    "command": _x_command,
    "base": _x_base_motion,
    "gyro": _x_imu,
    "signals": _x_truth,
}


def _topic_name(spec: TopicSpec, namespace: str) -> str:
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    return f"{ns}/{spec.topic}"


def bag_params(reader: BagReader, overlays: Sequence[Path]) -> dict[str, Any]:
    """The run's parameters: the bag's ``isp_params`` record, else the parameter files.

    Overlays (scenario / params files) apply on top in both cases.
    """
    merged: dict[str, Any] = {}
    if overlays:
        known = known_names()
        for path in overlays:
            check_params_file(path, known)
    record = reader.metadata_record("isp_params")
    if record is not None:
        try:
            recorded = {k: json.loads(v) for k, v in record.items()}
        except ValueError:
            raise BagError(f"{reader.path}: isp_params metadata is not JSON") from None
        # A bag recorded before a parameter existed lacks it: take the default files' value
        # and say so (never silently).
        for node in ("isp_swing_table", "isp_controller", "isp_plant"):
            merged.update(load_node_params(node))
        added = sorted(set(merged) - set(recorded))
        if added:
            shown = ", ".join(added[:6]) + (" ..." if len(added) > 6 else "")
            print(
                f"note: {reader.path}: {len(added)} parameter(s) not in the bag's record, "
                f"taken from the default files: {shown}",
                file=sys.stderr,
            )
        merged.update(recorded)
        for path in overlays:
            for node in ("isp_swing_table", "isp_controller", "isp_plant"):
                merged.update(load_node_params(node, [], [path]))
        return merged
    for node in ("isp_swing_table", "isp_controller", "isp_plant"):
        merged.update(load_node_params(node, None, overlays))
    return merged


def _read_streams(reader: BagReader, namespace: str) -> dict[str, dict[int, dict[str, FloatArray]]]:
    """Per table key: sample time [ns] -> fields, for every table topic in the bag."""
    # topic -> (table key, extractor)
    topic_key: dict[str, tuple[str, Callable[[Any], Extracted]]] = {}
    legacy = _topic_name(LEGACY_BASE, namespace)
    for spec in BAG_TOPICS:
        name = _topic_name(spec, namespace)
        if spec.key == "base" and name not in reader.topics and legacy in reader.topics:
            # a bag from before the base motion went in blocks: one Imu per sample
            reader.require(legacy, LEGACY_BASE.type)
            topic_key[legacy] = (spec.key, _x_imu)
            continue
        if spec.required:
            reader.require(name, spec.type)
        elif name in reader.topics:
            reader.require(name, spec.type)
        else:
            continue
        topic_key[name] = (spec.key, _EXTRACT[spec.key])
    out: dict[str, dict[int, dict[str, FloatArray]]] = {k: {} for k, _x in topic_key.values()}
    for topic, _log_ns, msg in reader.decoded(list(topic_key)):
        key, extract = topic_key[topic]
        try:
            samples = extract(msg)
        except (ValueError, AttributeError, TypeError, IndexError) as exc:
            raise BagError(f"{reader.path}: {topic}: malformed message ({exc})") from None
        for t_ns, fields in samples:
            out[key][t_ns] = fields
    return out


def _on_grid(
    stream: Mapping[int, Mapping[str, FloatArray]],
    field: str,
    k_ns: Sequence[int],
    width: int,
    what: str,
    path: Path,
    hold_last: bool = False,
    missing: dict[str, int] | None = None,
) -> FloatArray:
    """``stream``'s ``field`` at each grid time; a gap is an error, or with
    ``hold_last`` the sample before is held and counted in ``missing[what]``."""
    rows = []
    last: FloatArray | None = None
    for t in k_ns:
        entry = stream.get(t)
        if entry is None:
            if hold_last and last is not None:
                rows.append(last)
                if missing is not None:
                    missing[what] = missing.get(what, 0) + 1
                continue
            if last is None:  # the recording began after the graph: say how to avoid it
                raise BagError(
                    f"{path}: {what} has no sample at t = {t * 1e-9:.6f} s (the recording "
                    "missed the run's start: start the plant and the swing table with "
                    "-p ros.wait_for_recorder:=true beside isp_record, as isp-graph does)"
                )
            raise BagError(f"{path}: {what} has no sample at t = {t * 1e-9:.6f} s (a gap)")
        v = np.asarray(entry[field], dtype=np.float64).reshape(-1)
        if v.shape[0] != width or not np.all(np.isfinite(v)):
            raise BagError(f"{path}: {what} at t = {t * 1e-9:.6f} s has {v.shape[0]} values")
        rows.append(v)
        last = v
    return np.asarray(rows, dtype=np.float64)


@dataclass(frozen=True)
class BagRun:
    """One bag read onto the offline grid.

    Attributes
    ----------
    path : Path
    result : SimResult
        N = 1, sample ``k`` = truth ``k`` (torques from truth ``k + 1``).
    params : dict
        The run's flat parameters (:func:`bag_params`).
    missing : dict of str to int
        With ``hold_gaps``: grid samples without a ``"command"`` (controller signals,
        else the command topic) or ``"reference"``, the one before held; ``"samples"``
        the grid length.
    """

    path: Path
    result: SimResult
    params: dict[str, Any]
    missing: dict[str, int]


def read_bag(
    path: str | Path,
    overlays: Sequence[Path] = (),
    namespace: str = "",
    *,
    hold_gaps: bool = False,
) -> BagRun:
    """One bag as an offline-style SimResult (N = 1), its parameters and gaps.

    Parameters
    ----------
    path : path
        Bag directory or ``.mcap`` file.
    overlays : sequence of path
        Scenario / params files applied on top of the bag's parameters.
    namespace : str
        Namespace of the recorded graph.
    hold_gaps : bool
        A real-time recording may miss a command, a reference or a base sample: hold
        the one before (as the plant holds the newest command) and count them, instead
        of refusing the bag. The ground truth must be complete either way.

    Raises
    ------
    BagError
        Unusable file, missing required topic, wrong type, gap in a stream.
    ConfigError
        Parameters missing or invalid.
    """
    p = Path(path)
    with BagReader(p) as reader:
        params = bag_params(reader, overlays)
        streams = _read_streams(reader, namespace)
    for name in ("timing.control_rate_hz", "motor.torque_limit_nm"):
        if name not in params:
            raise ConfigError(f"{name}: not in the bag's parameters nor the parameter files")
    truth = streams["truth"]
    if len(truth) < 3:
        raise BagError(f"{p}: only {len(truth)} ground-truth samples (need at least 3)")
    dt_ns = round(1e9 / float(params["timing.control_rate_hz"]))
    t_all = sorted(truth)
    k0 = t_all[0] // dt_ns
    grid_all = [(k0 + i) * dt_ns for i in range(len(t_all))]
    if t_all != grid_all:
        missing_t = sorted(set(grid_all) - set(t_all))[:1]
        where = f" (first missing t = {missing_t[0] * 1e-9:.6f} s)" if missing_t else ""
        raise BagError(f"{p}: ground truth is not one sample every {dt_ns} ns{where}")
    k_ns = t_all[:-1]
    nxt = t_all[1:]
    tr = "ground truth " + _topic_name(BAG_TOPICS[0], namespace)
    gaps: dict[str, int] = {}

    def truth_rows(field: str, grid: Sequence[int]) -> FloatArray:
        return _on_grid(truth, field, grid, 2, tr, p)

    def held(
        stream: Mapping[int, Mapping[str, FloatArray]],
        field: str,
        width: int,
        what: str,
        count: bool = True,
    ) -> FloatArray:
        # (a stream's gaps are counted once, not once per field read from it)
        return _on_grid(stream, field, k_ns, width, what, p, hold_gaps, gaps if count else None)

    def n12(a: FloatArray) -> FloatArray:
        return a[None, :, :]

    ref_what = "reference " + _topic_name(BAG_TOPICS[1], namespace)
    cmd_what = "torque command " + _topic_name(BAG_TOPICS[2], namespace)
    base_what = "base motion " + _topic_name(BAG_TOPICS[3], namespace)
    signals: dict[str, FloatArray] = {}
    if streams.get("signals"):
        sig = streams["signals"]
        first = next(iter(sig.values()))
        for i, name in enumerate(first):
            signals[name] = n12(held(sig, name, 2, "controller signals", count=i == 0))
    if streams.get("command"):
        sent = held(streams["command"], "effort", 2, cmd_what)
    elif "torque_sat_nm" in signals:
        sent = signals["torque_sat_nm"][0]
    else:
        raise BagError(f"{p}: no torque command: neither {cmd_what} nor controller signals")
    cmd = signals["torque_cmd_nm"][0] if "torque_cmd_nm" in signals else sent
    if streams.get("gyro"):
        gyro = held(streams["gyro"], "rate", 3, "gyro")
    else:
        gyro = np.full((len(k_ns), 3), np.nan)  # not recorded (unused by the metrics)
    # bit-identical to the offline grid: t_k = k * dt
    t_s = (np.arange(len(k_ns), dtype=np.float64) + k0) * (
        1.0 / float(params["timing.control_rate_hz"])
    )
    reference = held(streams["reference"], "angle", 2, ref_what)
    result = SimResult(
        controller=str(params.get("type", "controller")),
        scenario=p.name,
        t_s=t_s,
        los_angle_rad=n12(truth_rows("los_rad", k_ns)),
        los_rate_rad_s=n12(truth_rows("los_rate_rad_s", k_ns)),
        reference_rad=n12(reference),
        reference_rate_rad_s=n12(
            _on_grid(streams["reference"], "rate", k_ns, 2, ref_what, p, hold_gaps)
        ),
        joint_angle_rad=n12(truth_rows("joint_position_rad", k_ns)),
        joint_rate_rad_s=n12(truth_rows("joint_velocity_rad_s", k_ns)),
        gyro_rad_s=gyro[None, :, :],
        torque_cmd_nm=n12(cmd),
        torque_sent_nm=n12(sent),
        torque_applied_nm=n12(truth_rows("torque_applied_nm", nxt)),
        friction_torque_nm=n12(truth_rows("torque_friction_nm", nxt)),
        imbalance_torque_nm=np.full((1, len(k_ns), 2), np.nan),  # not published
        base_rate_rad_s=n12(held(streams["base"], "rate", 3, base_what)),
        torque_limit_nm=float(params["motor.torque_limit_nm"]),
        signals=signals,
    )
    cmd_gaps = gaps.get("controller signals" if signals else cmd_what, 0)
    missing = {"commands": cmd_gaps, "reference": gaps.get(ref_what, 0), "samples": len(k_ns)}
    return BagRun(p, result, params, missing)


def read_bag_result(
    path: str | Path,
    overlays: Sequence[Path] = (),
    namespace: str = "",
) -> tuple[SimResult, dict[str, Any]]:
    """One bag as an offline-style SimResult (N = 1) and the run's parameters.

    :func:`read_bag` without gaps allowed.

    Raises
    ------
    BagError
        Unusable file, missing required topic, wrong type, gap in a stream.
    ConfigError
        Parameters missing or invalid.
    """
    run = read_bag(path, overlays, namespace)
    return run.result, run.params


@dataclass(frozen=True)
class BagFigures:
    """Metrics of one bag: per axis index, with the isolation curves and notes."""

    transient_s: float
    metrics: dict[int, Metrics]
    curves: dict[int, IsolationCurve]
    notes: list[str]


def bag_figures(
    run: BagRun, axes: Sequence[int] = (0, 1), transient_s: float | None = None
) -> BagFigures:
    """The offline tool's figures of a bag (``isp_core.metrics``), per axis.

    Parameters
    ----------
    run : BagRun
    axes : sequence of int
        0 elevation, 1 azimuth.
    transient_s : float, optional
        Metrics window start; default the one rule,
        :func:`isp_core.metrics.default_transient_s`.

    Raises
    ------
    ValueError
        A window that starts after the recording ends, a bad ``transient_s``.
    """
    res = run.result
    duration = float(res.t_s.shape[0]) / float(run.params["timing.control_rate_hz"])
    try:
        transient = window_start_s(run.params, duration, transient_s)
    except ValueError as exc:
        if "window" not in str(exc):
            raise
        raise ValueError(f"{run.path}: {exc}; use --transient") from None
    specs, notes = isolation_specs(run.params)
    metrics: dict[int, Metrics] = {}
    curves: dict[int, IsolationCurve] = {}
    for a in axes:
        members, curve, axis_notes = axis_metrics(res, a, transient, specs.get(a))
        notes += [n for n in axis_notes if n not in notes]
        metrics[a] = members[0]
        if curve is not None:
            curves[a] = curve
    return BagFigures(transient, metrics, curves, notes)


def build_parser() -> argparse.ArgumentParser:
    """Command-line options."""
    ap = _Parser(
        prog="isp-report",
        description="Metrics table and plots from rosbag2 MCAP bags (one column per bag), "
        "computed as isp-sim computes them from a simulation.",
    )
    ap.add_argument("bags", nargs="+", type=Path, help="bag directories (or .mcap files)")
    ap.add_argument("--out", type=Path, help="directory for plots and metrics.json")
    ap.add_argument("--no-plots", action="store_true")
    ap.add_argument("--scenario", type=Path, action="append", default=[], help="overlay")
    ap.add_argument("--params-file", type=Path, action="append", default=[], help="overlay")
    ap.add_argument("--label", nargs="+", help="column name per bag (default: controller)")
    ap.add_argument("--namespace", default="", help="namespace of the recorded graph")
    ap.add_argument("--axes", nargs="+", choices=AXES, default=list(AXES))
    ap.add_argument("--transient", type=float, help="metrics window start [s]")
    ap.add_argument("--table-style", choices=("text", "markdown"), default="text")
    return ap


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def _run(args: argparse.Namespace) -> int:
    from .plots import CONTROLLER_LABELS

    overlays = [*args.scenario, *args.params_file]
    for f in overlays:
        if not f.is_file():
            raise ConfigError(f"overlay file not found: {f}")
    if args.label is not None and len(args.label) != len(args.bags):
        raise ValueError(f"--label needs {len(args.bags)} names, got {len(args.label)}")
    runs: dict[str, BagRun] = {}
    for i, bag in enumerate(args.bags):
        run = read_bag(bag, overlays, args.namespace)
        ctrl = run.result.controller
        label = args.label[i] if args.label else CONTROLLER_LABELS.get(ctrl, ctrl)
        if label in runs:
            label = f"{label} ({bag.name})"
        runs[label] = run
    axes = [AXES.index(a) for a in args.axes]
    tables: dict[int, dict[str, Metrics]] = {a: {} for a in axes}
    curves: dict[int, dict[str, Any]] = {a: {} for a in axes}
    record: dict[str, Any] = {"bags": {}, "metrics": {}}
    notes: list[str] = []
    for label, run in runs.items():
        figures = bag_figures(run, axes, args.transient)
        notes += [n for n in figures.notes if n not in notes]
        for a in axes:
            tables[a][label] = figures.metrics[a]
            if a in figures.curves:
                curves[a][label] = figures.curves[a]
        record["metrics"][label] = {AXES[a]: figures.metrics[a].to_dict() for a in axes}
        record["bags"][label] = str(run.path)
    for a in axes:
        print(f"\n{AXES[a]} (from {len(runs)} bag{'s' if len(runs) > 1 else ''}):")
        print(format_table(tables[a], style=args.table_style), end="")
    for note in notes:
        print(f"note: {note}", file=sys.stderr)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        from . import rundir

        rundir.write_json(args.out / "metrics.json", record)
        if not args.no_plots:
            from . import plots

            results = {label: run.result for label, run in runs.items()}
            n_png = 0
            for a in axes:
                n_png += len(plots.plot_axis(results, a, args.out))
                if curves[a]:
                    plots.plot_isolation(curves[a], a, args.out, "bags")
                    n_png += 1
            print(f"{n_png} plots in {args.out}", file=sys.stderr)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point (``python -m isp_core.cli.report``); 2 with one line for bad input."""
    args = build_parser().parse_args(argv)
    try:
        return _run(args)
    except (BagError, ConfigError, ValueError, OSError, KeyError) as exc:
        print(f"isp-report: error: {_one_line(exc)}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
