"""Metrics table and plots from recorded bags, by the offline tool's code path.

    python -m isp_core.cli.report BAG [BAG ...] [--out DIR] [--no-plots]
        [--scenario FILE] [--params-file FILE] [--label NAME ...] [--namespace NS]
        [--axes elevation azimuth] [--transient S] [--table-style text|markdown]

Each bag (a rosbag2 MCAP directory written by ``isp_record``, or any rosbag2 MCAP bag
holding the graph's topics) becomes an ``isp_core.simulation.SimResult`` (N = 1) on
the offline sample grid, through the small table :data:`BAG_TOPICS` (topic -> arrays).
From there everything is the offline tool's (``isp_core.cli.sim``): the isolation
spec from the base-motion profile (``isolation_specs``), the per-axis metrics
(``axis_metrics`` -> ``SimResult.metrics`` -> ``isp_core.metrics``), the table
(``format_table``) and the figures (``isp_core.cli.plots``). Several bags appear side
by side, one column (and one curve) per bag.

The run's parameters (controller type, drive limit, profile, rise time) come from the
bag's ``isp_params`` metadata record (``isp_record --params-file ...``), else from the
default parameter files plus ``--scenario`` / ``--params-file`` overlays.

Alignment (``docs/INTERFACES.md``): truth sample ``k`` holds the state at ``t_k`` and
the torque applied over the period that *ended* at ``t_k``; the offline sample ``k``
holds the torque of ``[t_k, t_{k+1})``, so the applied and friction torques are taken
from truth sample ``k + 1`` and the grid is ``k = 0 .. K - 2`` (``K`` truth samples),
exactly the offline ``T = n_steps`` samples. Reference, torque command, base IMU,
gyro and controller signals are matched to ``k`` by their stamps. A missing required
topic, a topic of another type, a gap in a stream or an unusable file gives one line
on stderr and exit code 2; the bags are opened read-only.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
from numpy.typing import NDArray

from ..bag import BagError, BagReader
from ..config import ConfigError, check_params_file, known_names, load_node_params
from ..layout import multiarray_samples
from ..metrics import Metrics, format_table
from ..simulation import AXES, SimResult

__all__ = ["BAG_TOPICS", "TopicSpec", "bag_params", "main", "read_bag_result"]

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
    TopicSpec("command", "isp/torque_command", "sensor_msgs/msg/JointState", True, "torque"),
    TopicSpec("base", "isp/base/imu", "sensor_msgs/msg/Imu", True, "base motion"),
    TopicSpec("gyro", "isp/gyro", "sensor_msgs/msg/Imu", False, "gyro"),
    TopicSpec(
        "signals",
        "isp/controller/signals",
        "std_msgs/msg/Float64MultiArray",
        False,
        "controller signals",
    ),
)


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


def _x_reference(msg: Any) -> Extracted:
    if len(msg.points) < 1:
        raise ValueError("reference without points")
    t0 = _stamp_ns(msg)
    out: Extracted = []
    for p in msg.points:
        d = p.time_from_start
        out.append(
            (
                t0 + int(d.sec) * 1_000_000_000 + int(d.nanosec),
                {
                    "angle": np.asarray(p.positions, dtype=np.float64),
                    "rate": np.asarray(p.velocities, dtype=np.float64),
                },
            )
        )
    return out


def _x_command(msg: Any) -> Extracted:
    return [(_stamp_ns(msg), {"effort": np.asarray(msg.effort, dtype=np.float64)})]


def _x_imu(msg: Any) -> Extracted:
    w = msg.angular_velocity
    return [(_stamp_ns(msg), {"rate": np.array([w.x, w.y, w.z], dtype=np.float64)})]


_EXTRACT: dict[str, Callable[[Any], Extracted]] = {
    "truth": _x_truth,
    "reference": _x_reference,
    "command": _x_command,
    "base": _x_imu,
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
    topic_key: dict[str, str] = {}
    for spec in BAG_TOPICS:
        name = _topic_name(spec, namespace)
        if spec.required:
            reader.require(name, spec.type)
        elif name in reader.topics:
            reader.require(name, spec.type)
        else:
            continue
        topic_key[name] = spec.key
    out: dict[str, dict[int, dict[str, FloatArray]]] = {k: {} for k in topic_key.values()}
    for topic, _log_ns, msg in reader.decoded(list(topic_key)):
        key = topic_key[topic]
        try:
            samples = _EXTRACT[key](msg)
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
) -> FloatArray:
    rows = []
    last: FloatArray | None = None
    for t in k_ns:
        entry = stream.get(t)
        if entry is None:
            if hold_last and last is not None:
                rows.append(last)
                continue
            raise BagError(
                f"{path}: {what} has no sample at t = {t * 1e-9:.6f} s (gap or late start)"
            )
        v = np.asarray(entry[field], dtype=np.float64).reshape(-1)
        if v.shape[0] != width or not np.all(np.isfinite(v)):
            raise BagError(f"{path}: {what} at t = {t * 1e-9:.6f} s has {v.shape[0]} values")
        rows.append(v)
        last = v
    return np.asarray(rows, dtype=np.float64)


def read_bag_result(
    path: str | Path,
    overlays: Sequence[Path] = (),
    namespace: str = "",
) -> tuple[SimResult, dict[str, Any]]:
    """One bag as an offline-style SimResult (N = 1) and the run's parameters.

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
        missing = sorted(set(grid_all) - set(t_all))[:1]
        where = f" (first missing t = {missing[0] * 1e-9:.6f} s)" if missing else ""
        raise BagError(f"{p}: ground truth is not one sample every {dt_ns} ns{where}")
    k_ns = t_all[:-1]
    nxt = t_all[1:]
    tr = "ground truth " + _topic_name(BAG_TOPICS[0], namespace)

    def truth_rows(field: str, grid: Sequence[int]) -> FloatArray:
        return _on_grid(truth, field, grid, 2, tr, p)

    def n12(a: FloatArray) -> FloatArray:
        return a[None, :, :]

    ref_what = "reference " + _topic_name(BAG_TOPICS[1], namespace)
    cmd_what = "torque command " + _topic_name(BAG_TOPICS[2], namespace)
    base_what = "base IMU " + _topic_name(BAG_TOPICS[3], namespace)
    sent = _on_grid(streams["command"], "effort", k_ns, 2, cmd_what, p)
    signals: dict[str, FloatArray] = {}
    if streams.get("signals"):
        sig = streams["signals"]
        first = next(iter(sig.values()))
        for name in first:
            signals[name] = n12(_on_grid(sig, name, k_ns, 2, "controller signals", p))
    cmd = signals["torque_cmd_nm"][0] if "torque_cmd_nm" in signals else sent
    if streams.get("gyro"):
        gyro = _on_grid(streams["gyro"], "rate", k_ns, 3, "gyro", p)
    else:
        gyro = np.full((len(k_ns), 3), np.nan)  # not recorded (unused by the metrics)
    # bit-identical to the offline grid: t_k = k * dt
    t_s = (np.arange(len(k_ns), dtype=np.float64) + k0) * (
        1.0 / float(params["timing.control_rate_hz"])
    )
    result = SimResult(
        controller=str(params.get("type", "controller")),
        scenario=p.name,
        t_s=t_s,
        los_angle_rad=n12(truth_rows("los_rad", k_ns)),
        los_rate_rad_s=n12(truth_rows("los_rate_rad_s", k_ns)),
        reference_rad=n12(_on_grid(streams["reference"], "angle", k_ns, 2, ref_what, p)),
        reference_rate_rad_s=n12(_on_grid(streams["reference"], "rate", k_ns, 2, ref_what, p)),
        joint_angle_rad=n12(truth_rows("joint_position_rad", k_ns)),
        joint_rate_rad_s=n12(truth_rows("joint_velocity_rad_s", k_ns)),
        gyro_rad_s=gyro[None, :, :],
        torque_cmd_nm=n12(cmd),
        torque_sent_nm=n12(sent),
        torque_applied_nm=n12(truth_rows("torque_applied_nm", nxt)),
        friction_torque_nm=n12(truth_rows("torque_friction_nm", nxt)),
        imbalance_torque_nm=np.full((1, len(k_ns), 2), np.nan),  # not published
        base_rate_rad_s=n12(_on_grid(streams["base"], "rate", k_ns, 3, base_what, p)),
        torque_limit_nm=float(params["motor.torque_limit_nm"]),
        signals=signals,
    )
    return result, params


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
    from . import sim

    overlays = [*args.scenario, *args.params_file]
    for f in overlays:
        if not f.is_file():
            raise ConfigError(f"overlay file not found: {f}")
    if args.label is not None and len(args.label) != len(args.bags):
        raise ValueError(f"--label needs {len(args.bags)} names, got {len(args.label)}")
    results: dict[str, SimResult] = {}
    params_of: dict[str, dict[str, Any]] = {}
    for i, bag in enumerate(args.bags):
        res, params = read_bag_result(bag, overlays, args.namespace)
        label = args.label[i] if args.label else sim._label(res.controller)
        if label in results:
            label = f"{label} ({bag.name})"
        results[label] = res
        params_of[label] = params
    axes = [AXES.index(a) for a in args.axes]
    tables: dict[int, dict[str, Metrics]] = {a: {} for a in axes}
    curves: dict[int, dict[str, Any]] = {a: {} for a in axes}
    record: dict[str, Any] = {"bags": {}, "metrics": {}}
    notes: list[str] = []
    for label, res in results.items():
        params = params_of[label]
        if args.transient is not None:
            if not (math.isfinite(args.transient) and args.transient >= 0.0):
                raise ValueError(f"--transient must be >= 0, got {args.transient}")
            transient = float(args.transient)
        else:
            rise = params.get("reference.rise_time_s")
            if not isinstance(rise, int | float) or isinstance(rise, bool):
                raise ConfigError("reference.rise_time_s: missing or not a number")
            transient = float(rise)
        duration = float(res.t_s[-1] - res.t_s[0])
        if transient >= duration:
            raise ValueError(
                f"{label}: the metrics window starts at {transient:g} s, after the recording "
                f"ends ({duration:g} s); use --transient"
            )
        specs, spec_notes = sim.isolation_specs(params)
        notes += [n for n in spec_notes if n not in notes]
        entry: dict[str, Any] = {}
        for a in axes:
            members, curve, axis_notes = sim.axis_metrics(res, a, transient, specs.get(a))
            notes += [n for n in axis_notes if n not in notes]
            tables[a][label] = members[0]
            entry[AXES[a]] = members[0].to_dict()
            if curve is not None:
                curves[a][label] = curve
        record["metrics"][label] = entry
        record["bags"][label] = str(args.bags[list(results).index(label)])
    for a in axes:
        print(f"\n{AXES[a]} (from {len(results)} bag{'s' if len(results) > 1 else ''}):")
        print(format_table(tables[a], style=args.table_style), end="")
    for note in notes:
        print(f"note: {note}", file=sys.stderr)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        from . import rundir

        rundir.write_json(args.out / "metrics.json", record)
        if not args.no_plots:
            from . import plots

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
