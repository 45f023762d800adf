"""ROS 2 parameter files as the single source of configuration.

The YAML files under ``config/`` are ordinary ROS 2 ``--params-file`` files::

    /**:                      # applies to every node (shared physics, timing)
      ros__parameters:
        gimbal:
          inner:
            ixx_kg_m2: 4.0e-3
    isp_controller:           # applies to the node named isp_controller only
      ros__parameters:
        type: bsmc_nn

The nodes receive them with ``--ros-args --params-file``; the offline tools read
the same files through :func:`load_node_params`, which applies the same merge
rules (``/**`` first, then the node's own section, later files override earlier
ones). Parameter names are flattened with dots, as ROS 2 does.

Every parameter is declared once, as a :class:`ParamSpec`, next to the code that
uses it (``PARAM_SPECS`` in each module). The *value* of a parameter lives only
in the YAML files: a spec carries type, unit, range and description but no
default, so no number lives in two places. A parameter missing from the files,
an unknown name (a typo) or a value out of range is an error, never a silent
default.
"""

from __future__ import annotations

import difflib
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import yaml

__all__ = [
    "DEFAULT_FILES",
    "NODE_NAMES",
    "ROS_BUILTIN_NAMES",
    "ConfigError",
    "ParamKind",
    "ParamSpec",
    "check_params_file",
    "check_value",
    "default_config_dir",
    "default_files",
    "flatten",
    "invalid_parameters_text",
    "known_names",
    "load_node_params",
    "load_yaml_sections",
    "params_file_errors",
    "split_by_node",
    "subtree",
    "unknown_name_reason",
    "validate_params",
]

ParamKind = Literal["double", "integer", "bool", "string", "double_array", "string_array"]

#: Node names used as the section keys in the parameter files.
NODE_NAMES: tuple[str, ...] = ("isp_plant", "isp_controller", "isp_swing_table")

#: Names every ROS 2 node declares by itself; a params file may set them in any section.
ROS_BUILTIN_NAMES: tuple[str, ...] = ("use_sim_time",)

#: Parameter files that together hold every default, in merge order.
DEFAULT_FILES: tuple[str, ...] = (
    "gimbal.yaml",
    "scenario.yaml",
    "plant.yaml",
    "sensors.yaml",
    "controller.yaml",
    "swing_table.yaml",
    "ros.yaml",
    "monte_carlo.yaml",
    "faults.yaml",
)


class ConfigError(ValueError):
    """A parameter file or value is unusable; the message says which and why."""


@dataclass(frozen=True)
class ParamSpec:
    """Declaration of one ROS 2 parameter (the value lives in ``config/*.yaml``).

    Parameters
    ----------
    name : str
        Dotted parameter name, e.g. ``"gimbal.inner.ixx_kg_m2"``.
    kind : ParamKind
        ROS 2 parameter type.
    description : str
        One line for ``ros2 param describe``; include the unit.
    min_value, max_value : float or None
        Inclusive range for numbers (per element for arrays).
    read_only : bool
        True where changing it on a running node makes no sense.
    choices : tuple of str, optional
        Allowed values of a string parameter.
    length : int or None
        Required length of an array parameter.
    """

    name: str
    kind: ParamKind
    description: str
    min_value: float | None = None
    max_value: float | None = None
    read_only: bool = False
    choices: tuple[str, ...] = ()
    length: int | None = None


def default_config_dir() -> Path:
    """Directory of the default parameter files.

    Looked up in order: ``$ISP_CONFIG_DIR``; ``share/isp_core/config`` under each
    prefix of ``$AMENT_PREFIX_PATH`` (an installed workspace); the source tree's
    ``config/`` next to this package.

    Raises
    ------
    ConfigError
        If no directory holding the default files exists.
    """
    candidates: list[Path] = []
    env = os.environ.get("ISP_CONFIG_DIR")
    if env:
        candidates.append(Path(env))
    for prefix in filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        candidates.append(Path(prefix) / "share" / "isp_core" / "config")
    here = Path(__file__).resolve().parent
    candidates.append(here.parent / "config")  # isp_core/config -> ../config symlink
    candidates.append(here.parent.parent / "config")  # repository checkout
    for cand in candidates:
        if (cand / DEFAULT_FILES[0]).is_file():
            return cand
    raise ConfigError(
        "cannot find the default parameter files (gimbal.yaml, ...); set ISP_CONFIG_DIR "
        f"to the project's config/ directory (looked in: {', '.join(map(str, candidates))})"
    )


def default_files() -> list[Path]:
    """Paths of :data:`DEFAULT_FILES` in :func:`default_config_dir`."""
    base = default_config_dir()
    return [base / name for name in DEFAULT_FILES]


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Flatten nested mappings into dotted names, as ROS 2 does for parameters."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten(value, prefix=f"{name}."))
        else:
            out[name] = value
    return out


def load_yaml_sections(path: Path | str) -> dict[str, dict[str, Any]]:
    """Read one ROS 2 parameter file into ``{section: {dotted_name: value}}``.

    Section keys are node names (a leading ``/`` removed) or ``"/**"``.

    Raises
    ------
    ConfigError
        If the file is missing, not YAML, or not in ``--params-file`` form.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read parameter file: {exc.strerror}") from exc
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(_yaml_error(path, exc)) from exc
    if doc is None:
        return {}
    if not isinstance(doc, Mapping):
        raise ConfigError(f"{path}: top level must map node names to 'ros__parameters'")
    sections: dict[str, dict[str, Any]] = {}
    for raw_key, body in doc.items():
        key = str(raw_key)
        if key != "/**":
            key = key.lstrip("/")
        if not isinstance(body, Mapping) or "ros__parameters" not in body:
            raise ConfigError(f"{path}: section '{raw_key}' has no 'ros__parameters' mapping")
        params = body["ros__parameters"]
        if not isinstance(params, Mapping):
            raise ConfigError(f"{path}: '{raw_key}.ros__parameters' must be a mapping")
        sections.setdefault(key, {}).update(flatten(params))
    return sections


def load_node_params(
    node: str,
    files: Sequence[Path | str] | None = None,
    overlays: Iterable[Path | str] = (),
) -> dict[str, Any]:
    """Parameters one node would see, merged as ROS 2 merges params files.

    All ``/**`` sections apply first (later files win), then all sections named after
    the node (later files win): a node's own section always beats the wildcard.

    Parameters
    ----------
    node : str
        Node name, one of :data:`NODE_NAMES` (or any other section name).
    files : sequence of path, optional
        Parameter files in order; defaults to :func:`default_files`.
    overlays : iterable of path
        Further files applied after ``files`` (scenario files, user overrides).

    Returns
    -------
    dict
        Flat ``{dotted_name: value}``; ``use_sim_time`` is dropped (a ROS concern).
    """
    paths = [Path(p) for p in (default_files() if files is None else files)]
    paths += [Path(p) for p in overlays]
    sections = [load_yaml_sections(path) for path in paths]
    # As rcl does: every file's "/**" first, then every file's node section, so a node's own
    # section wins over any wildcard whatever the file order.
    merged: dict[str, Any] = {}
    for key in ("/**", node):
        for sec in sections:
            merged.update(sec.get(key, {}))
    merged.pop("use_sim_time", None)
    return merged


def _yaml_error(path: Path, exc: yaml.YAMLError) -> str:
    """``file:line:column: not valid YAML: problem`` (PyYAML's own text names no file)."""
    mark = getattr(exc, "problem_mark", None)
    if isinstance(exc, yaml.MarkedYAMLError) and mark is not None:
        problem = exc.problem or "syntax error"
        if exc.context:
            problem = f"{problem} ({exc.context})"
        return f"{path}:{mark.line + 1}:{mark.column + 1}: not valid YAML: {problem}"
    return f"{path}: not valid YAML: " + " ".join(str(exc).split())


def known_names(files: Sequence[Path | str] | None = None) -> dict[str, frozenset[str]]:
    """Names a params file may set in each section: those the default files give it.

    The reference is what ``--set`` uses too: a node section may set every name the node
    sees in the default files (its own and the ``/**`` ones), plus
    :data:`ROS_BUILTIN_NAMES`; ``/**`` may set a name any node sees.

    Parameters
    ----------
    files : sequence of path, optional
        The default files (:func:`default_files` when omitted).

    Returns
    -------
    dict
        ``{section: names}`` for ``"/**"`` and every node of :data:`NODE_NAMES`.
    """
    paths = default_files() if files is None else [Path(p) for p in files]
    known: dict[str, frozenset[str]] = {
        node: frozenset(load_node_params(node, paths)) | frozenset(ROS_BUILTIN_NAMES)
        for node in NODE_NAMES
    }
    known["/**"] = frozenset().union(*known.values())
    return known


def _section_name(raw_key: Any) -> str:
    key = str(raw_key)
    return key if key == "/**" else key.lstrip("/")


def _key_lines(text: str) -> dict[tuple[str, str], int]:
    """``{(section, dotted name or ""): line}`` of a params file (1-based), best effort."""
    try:
        root = yaml.compose(text)
    except yaml.YAMLError:
        return {}
    lines: dict[tuple[str, str], int] = {}
    if not isinstance(root, yaml.MappingNode):
        return lines

    def walk(section: str, node: yaml.MappingNode, prefix: str) -> None:
        for key_node, value in node.value:
            name = f"{prefix}{key_node.value}"
            if isinstance(value, yaml.MappingNode):
                walk(section, value, f"{name}.")
            else:
                lines[(section, name)] = key_node.start_mark.line + 1

    for key_node, body in root.value:
        section = _section_name(key_node.value)
        lines[(section, "")] = key_node.start_mark.line + 1
        if isinstance(body, yaml.MappingNode):
            for inner_key, params in body.value:
                if inner_key.value == "ros__parameters" and isinstance(params, yaml.MappingNode):
                    walk(section, params, "")
    return lines


def _close_match(word: str, candidates: Iterable[str]) -> str | None:
    found = difflib.get_close_matches(word, sorted(set(candidates)), n=1, cutoff=0.6)
    return found[0] if found else None


def _suggestion(name: str, known: Iterable[str]) -> str | None:
    """The known spelling of the first dotted part of ``name`` no known name has there.

    ``profle.type`` -> ``profile``; ``backstepping.kk1`` -> ``backstepping.k1``.
    """
    parts = name.split(".")
    split = [k.split(".") for k in known]
    for i, part in enumerate(parts):
        head = parts[:i]
        level = {k[i] for k in split if len(k) > i and k[:i] == head}
        if part in level:
            continue
        match = _close_match(part, level)
        return ".".join([*head, match]) if match else None
    return None


def unknown_name_reason(section: str, name: str, known: Mapping[str, frozenset[str]]) -> str:
    """Why ``name`` may not stand in ``section`` (``known`` from :func:`known_names`),
    with the owning node or a close match when there is one."""
    owners = [n for n in NODE_NAMES if n != section and name in known.get(n, ())]
    if owners:
        return f"{section}: '{name}' is a parameter of {' and '.join(owners)}, not of {section}"
    hint = _suggestion(name, known.get(section, ()))
    if hint:
        return f"{section}: unknown parameter '{name}' (did you mean '{hint}'?)"
    reader = "no node reads it" if section == "/**" else f"{section} does not read it"
    return f"{section}: unknown parameter '{name}' ({reader})"


def params_file_errors(
    path: Path | str, known: Mapping[str, frozenset[str]] | None = None
) -> list[str]:
    """Every name in a params file that no node reads where it stands, one reason each.

    Refused, each with ``file:line`` and a close match (``difflib``): a section that is
    no node (``isp_plnt``), a name its section's node does not read (``profle.type``
    under ``isp_swing_table``), a name of another node (``plant.perturbation.*`` under
    ``isp_swing_table``).

    Parameters
    ----------
    path : path
        The params file.
    known : mapping, optional
        As from :func:`known_names` (computed from the default files when omitted).

    Raises
    ------
    ConfigError
        If the file cannot be read or parsed.
    """
    path = Path(path)
    sections = load_yaml_sections(path)
    ref = known_names() if known is None else known
    lines = _key_lines(path.read_text(encoding="utf-8"))
    errors: list[str] = []

    def where(section: str, name: str) -> str:
        line = lines.get((section, name))
        return f"{path}:{line}" if line is not None else str(path)

    for section, params in sections.items():
        if section not in ref:
            hint = _close_match(section, ref)
            why = f"did you mean '{hint}'?" if hint else f"sections: /**, {', '.join(NODE_NAMES)}"
            errors.append(f"{where(section, '')}: unknown section '{section}' ({why})")
            continue
        for name in params:
            if name not in ref[section]:
                errors.append(f"{where(section, name)}: {unknown_name_reason(section, name, ref)}")
    return errors


def check_params_file(path: Path | str, known: Mapping[str, frozenset[str]] | None = None) -> None:
    """Refuse a params file that sets a name no node reads there (:func:`params_file_errors`).

    Raises
    ------
    ConfigError
        One line: every reason, separated by ``"; "``.
    """
    errors = params_file_errors(path, known)
    if errors:
        raise ConfigError("; ".join(errors))


def split_by_node(
    values: Mapping[str, Any], known: Mapping[str, frozenset[str]] | None = None
) -> dict[str, dict[str, Any]]:
    """Per node, the entries of ``values`` that node reads (as ``--set`` without a node).

    Raises
    ------
    ConfigError
        If some name is read by no node.
    """
    ref = known_names() if known is None else known
    unknown = [n for n in values if n not in ref["/**"]]
    if unknown:
        raise ConfigError("; ".join(unknown_name_reason("/**", name, ref) for name in unknown))
    return {node: {k: v for k, v in values.items() if k in ref[node]} for node in NODE_NAMES}


def subtree(params: Mapping[str, Any], prefix: str) -> dict[str, Any]:
    """Entries under ``prefix.`` with the prefix removed."""
    head = prefix.rstrip(".") + "."
    return {k[len(head) :]: v for k, v in params.items() if k.startswith(head)}


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def check_value(spec: ParamSpec, value: Any) -> str | None:
    """Reason why ``value`` is unacceptable for ``spec``, or None if it is fine."""
    kind = spec.kind
    if kind == "double":
        if not _is_number(value):
            return f"{spec.name}: expected a number, got {value!r}"
        if not math.isfinite(float(value)):
            return f"{spec.name}: must be finite, got {value!r}"
        return _check_range(spec, float(value))
    if kind == "integer":
        if not isinstance(value, int) or isinstance(value, bool):
            return f"{spec.name}: expected an integer, got {value!r}"
        return _check_range(spec, float(value))
    if kind == "bool":
        if not isinstance(value, bool):
            return f"{spec.name}: expected true or false, got {value!r}"
        return None
    if kind == "string":
        if not isinstance(value, str):
            return f"{spec.name}: expected a string, got {value!r}"
        if spec.choices and value not in spec.choices:
            return f"{spec.name}: '{value}' is not one of {', '.join(spec.choices)}"
        return None
    if not isinstance(value, list | tuple):
        return f"{spec.name}: expected a list, got {value!r}"
    if spec.length is not None and len(value) != spec.length:
        return f"{spec.name}: expected {spec.length} elements, got {len(value)}"
    if kind == "double_array":
        for item in value:
            if not _is_number(item) or not math.isfinite(float(item)):
                return f"{spec.name}: every element must be a finite number, got {item!r}"
            reason = _check_range(spec, float(item))
            if reason:
                return reason
        return None
    for item in value:
        if not isinstance(item, str):
            return f"{spec.name}: every element must be a string, got {item!r}"
        if spec.choices and item not in spec.choices:
            return f"{spec.name}: '{item}' is not one of {', '.join(spec.choices)}"
    return None


def _check_range(spec: ParamSpec, value: float) -> str | None:
    if spec.min_value is not None and value < spec.min_value:
        return f"{spec.name}: {value!r} is below the minimum {spec.min_value!r}"
    if spec.max_value is not None and value > spec.max_value:
        return f"{spec.name}: {value!r} is above the maximum {spec.max_value!r}"
    return None


def validate_params(
    params: Mapping[str, Any],
    specs: Iterable[ParamSpec],
    *,
    allow_unknown_prefixes: Iterable[str] = (),
) -> dict[str, Any]:
    """Check a flat parameter set against its specs and return it normalised.

    Integers given for ``double`` parameters become floats (YAML writes ``1`` for
    ``1.0``); arrays become lists.

    Parameters
    ----------
    params : mapping
        Flat ``{dotted_name: value}`` as from :func:`load_node_params`.
    specs : iterable of ParamSpec
        Every parameter this consumer needs.
    allow_unknown_prefixes : iterable of str
        Name prefixes owned by other consumers of the same section, ignored here.

    Raises
    ------
    ConfigError
        Listing every missing, unknown or invalid parameter on one line.
    """
    spec_list = list(specs)
    by_name = {s.name: s for s in spec_list}
    allowed = tuple(allow_unknown_prefixes)
    errors: list[str] = []
    out: dict[str, Any] = {}
    for spec in spec_list:
        if spec.name not in params:
            errors.append(f"{spec.name}: missing (declare it in a config/*.yaml file)")
            continue
        value = params[spec.name]
        reason = check_value(spec, value)
        if reason:
            errors.append(reason)
            continue
        if spec.kind == "double":
            value = float(value)
        elif spec.kind == "double_array":
            value = [float(v) for v in value]
        elif spec.kind == "string_array":
            value = list(value)
        out[spec.name] = value
    for name in params:
        if name not in by_name and not name.startswith(allowed):
            errors.append(f"{name}: unknown parameter (typo?)")
    if errors:
        raise ConfigError(invalid_parameters_text(errors))
    return out


def invalid_parameters_text(errors: Sequence[str]) -> str:
    """One line for a list of parameter reasons: ``"invalid parameter: a"`` or
    ``"3 invalid parameters: a; b; c"``."""
    if len(errors) == 1:
        return f"invalid parameter: {errors[0]}"
    return f"{len(errors)} invalid parameters: " + "; ".join(errors)
