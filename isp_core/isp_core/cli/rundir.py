"""Contents of an ``isp-sim`` run directory: time series (NPZ and CSV), metrics, parameters.

Layout (``docs/TOOLS.md``)::

    RUN/metrics.json                  scenario, seed, files, merged parameters, metrics
    RUN/parameters.yaml               the merged parameters as a ROS 2 params file
    RUN/timeseries_<controller>.npz   arrays below (member 0 of a batch)
    RUN/timeseries_<controller>.csv   the same, one column per axis, units in the header
    RUN/*.png                         plots (``isp_core.cli.plots``)
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from ..simulation import AXES, Scenario, SimResult

__all__ = [
    "SIGNAL_UNITS",
    "csv_columns",
    "nested",
    "timeseries_arrays",
    "to_jsonable",
    "write_json",
    "write_parameters_yaml",
    "write_timeseries",
]

FloatArray = NDArray[np.float64]

#: Unit of each controller signal (``isp_core.controllers.SIGNAL_NAMES``).
SIGNAL_UNITS: dict[str, str] = {
    "z1": "rad",
    "z2": "rad/s",
    "s": "rad/s",
    "zeta": "rad/s",
    "nn_weight_norm": "rad/s^2",
    "eps_hat": "rad/s^2",
    "disturbance_est": "rad/s^2",
    "los_est_rad": "rad",
    "los_rate_est_rad_s": "rad/s",
    "b_nominal": "rad/s^2/(N m)",
}

# (N, T, 2) fields of SimResult written per axis, with their units.
_AXIS_FIELDS: tuple[tuple[str, str], ...] = (
    ("reference_rad", "rad"),
    ("reference_rate_rad_s", "rad/s"),
    ("los_angle_rad", "rad"),
    ("los_rate_rad_s", "rad/s"),
    ("joint_angle_rad", "rad"),
    ("joint_rate_rad_s", "rad/s"),
    ("torque_cmd_nm", "N m"),
    ("torque_sent_nm", "N m"),
    ("torque_applied_nm", "N m"),
    ("friction_torque_nm", "N m"),
    ("imbalance_torque_nm", "N m"),
)
_DERIVED: tuple[tuple[str, str], ...] = (
    ("tracking_error_rad", "rad"),
    ("rate_error_rad_s", "rad/s"),
)
_VECTOR_FIELDS: tuple[tuple[str, str, str], ...] = (
    ("gyro_rad_s", "rad/s", "P"),
    ("base_rate_rad_s", "rad/s", "B"),
)
_AXIS_SHORT = {"elevation": "el", "azimuth": "az"}


def timeseries_arrays(result: SimResult, member: int = 0) -> dict[str, FloatArray]:
    """Arrays of one member, ``(T,)``, ``(T, 2)`` per axis or ``(T, 3)`` per frame axis.

    Keys: ``t_s``; the ``(N, T, 2)`` fields of :class:`SimResult`; ``tracking_error_rad``
    (LOS angle minus reference), ``rate_error_rad_s`` (LOS rate minus reference rate);
    ``gyro_rad_s`` (in P) and ``base_rate_rad_s`` (in B); ``signal_<name>`` for each
    controller signal.
    """
    if not 0 <= member < result.n_batch:
        raise ValueError(f"member {member} not in the batch of {result.n_batch}")
    out: dict[str, FloatArray] = {"t_s": result.t_s.copy()}
    for name, _ in _AXIS_FIELDS:
        out[name] = np.asarray(getattr(result, name)[member], dtype=np.float64)
    out["tracking_error_rad"] = out["los_angle_rad"] - out["reference_rad"]
    out["rate_error_rad_s"] = out["los_rate_rad_s"] - out["reference_rate_rad_s"]
    for name, _, _ in _VECTOR_FIELDS:
        out[name] = np.asarray(getattr(result, name)[member], dtype=np.float64)
    for name, values in result.signals.items():
        out[f"signal_{name}"] = np.asarray(values[member], dtype=np.float64)
    return out


def _stem(name: str) -> str:
    for suffix in ("_rad_s", "_rad", "_nm"):
        if name.endswith(suffix):
            return name[: -len(suffix)]
    return name


def csv_columns(arrays: Mapping[str, FloatArray]) -> tuple[list[str], FloatArray]:
    """Header (``name_el [unit]``, ...) and the ``(T, C)`` table of :func:`timeseries_arrays`."""
    header = ["t [s]"]
    cols: list[FloatArray] = [arrays["t_s"]]
    for name, unit in _AXIS_FIELDS + _DERIVED:
        for i, ax in enumerate(AXES):
            header.append(f"{_stem(name)}_{_AXIS_SHORT[ax]} [{unit}]")
            cols.append(arrays[name][:, i])
    for name, unit, frame in _VECTOR_FIELDS:
        for i, c in enumerate("xyz"):
            header.append(f"{_stem(name)}_{c}{frame.lower()} [{unit}]")
            cols.append(arrays[name][:, i])
    for key in sorted(k for k in arrays if k.startswith("signal_")):
        sig = key[len("signal_") :]
        unit = SIGNAL_UNITS.get(sig, "-")
        for i, ax in enumerate(AXES):
            header.append(f"{_stem(sig)}_{_AXIS_SHORT[ax]} [{unit}]")
            cols.append(arrays[key][:, i])
    return header, np.stack(cols, axis=1)


def write_timeseries(run_dir: Path, result: SimResult, member: int = 0) -> tuple[Path, Path]:
    """Write ``timeseries_<controller>.npz`` and ``.csv``; returns both paths."""
    arrays = timeseries_arrays(result, member)
    npz = run_dir / f"timeseries_{result.controller}.npz"
    content: dict[str, Any] = {"axes": np.array(AXES), **arrays}
    np.savez_compressed(npz, **content)
    header, table = csv_columns(arrays)
    csv = run_dir / f"timeseries_{result.controller}.csv"
    # 10 significant digits: below every sensor resolution, files stay readable
    np.savetxt(csv, table, delimiter=",", header=",".join(header), comments="", fmt="%.10g")
    return npz, csv


def to_jsonable(value: Any) -> Any:
    """Plain JSON types; non-finite floats become None (JSON has no NaN)."""
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, np.generic):
        return to_jsonable(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(path: Path, record: Mapping[str, Any]) -> None:
    """Write ``record`` as indented JSON."""
    path.write_text(json.dumps(to_jsonable(record), indent=2) + "\n", encoding="utf-8")


def nested(flat: Mapping[str, Any]) -> dict[str, Any]:
    """Dotted names back into nested mappings (the inverse of ``config.flatten``)."""
    out: dict[str, Any] = {}
    for name, value in sorted(flat.items()):
        node = out
        *heads, leaf = name.split(".")
        for h in heads:
            node = node.setdefault(h, {})
        node[leaf] = value
    return out


def write_parameters_yaml(path: Path, scenario: Scenario) -> None:
    """The merged parameters of every node as a ROS 2 params file.

    ``isp-sim RUN/parameters.yaml`` reruns the same case: the file sets every value.
    """
    doc = {
        node: {"ros__parameters": nested(to_jsonable(params))}
        for node, params in (
            ("isp_plant", scenario.plant),
            ("isp_controller", scenario.controller),
            ("isp_swing_table", scenario.swing_table),
        )
    }
    text = "# Merged parameters of an isp-sim run (every value; rerun: isp-sim THIS_FILE).\n"
    path.write_text(text + yaml.safe_dump(doc, sort_keys=True), encoding="utf-8")
