"""ROS parameters declared from a node's config dataclass: one source of defaults.

A config field becomes a ROS parameter when its ``dataclasses.field`` carries :func:`param`
metadata (a description, optionally another ROS name, a range, a choice list, read-only).
Nested config dataclasses are walked, so ``PlannerConfig.timing.max_joint_speed`` is the flat
ROS parameter ``max_joint_speed``: YAML files and ``-p`` keep flat names, and a flat name must be
unique within a node. The YAML files only override these defaults.

This module has no ROS: the fields, their conversion and checks (:func:`build_config`), and
the parameter files. ``quadruped_grasp.ros.params.declare_config`` declares them on a node.
Whatever is wrong (a type, a range, a choice, the config's own ``__post_init__`` check) is a
``ValueError`` naming the parameter, which ``quadruped_grasp.ros.entry.spin_node`` turns into a
clean exit 2.

Conventions for the values: a float parameter also takes an integer (``-p d_min:=1``); an enum
field is declared as its string value; a tuple as a list; ``None`` is not a ROS value, so a field
whose default is None names the ROS value that stands for it (``none_value``, e.g. 0.0 = "the
robot description's camera FOV"); ``min_open`` leaves ``min`` itself out of the range.

A family of parameters that the config cannot give defaults for (the controllers' gains,
``gains.<group>.<p|i|d|i_clamp>``) is one field with :func:`param_map` metadata: its keys and
leaves name the parameters, which are declared without a default (the config files give them)
and which the node changes at runtime through its own callbacks.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

PARAM_KEY = "ros_param"
MAP_KEY = "ros_param_map"


@dataclass(frozen=True)
class ParamSpec:
    """What the ``param`` metadata of a config field says."""

    description: str
    name: str | None = None  # the ROS name, when it differs from the field's
    min: float | None = None
    max: float | None = None
    min_open: bool = False  # min itself is outside the range
    choices: tuple[str, ...] | None = None
    # fixed by the robot or the scene (docs/parameters.md marks it); every config parameter is
    # read at start-up only and read_only in its ROS descriptor either way
    read_only: bool = False
    none_value: Any = None  # the ROS value that means None


def param(description: str, **kwargs) -> dict:
    """``dataclasses.field(metadata=param(...))``: make the field a ROS parameter."""
    return {PARAM_KEY: ParamSpec(description, **kwargs)}


@dataclass(frozen=True)
class MapSpec:
    """What the ``param_map`` metadata of a config field says: one ROS parameter
    ``<field>.<key>.<leaf>`` per key and leaf, and how the field's value is built from their
    values (``build(values by ROS name, keys)``; a missing one is None)."""

    description: str
    keys: tuple[str, ...]
    leaves: tuple[str, ...]
    build: Callable[[Mapping[str, Any], Sequence[str]], Any]


def param_map(description: str, **kwargs) -> dict:
    """``dataclasses.field(metadata=param_map(...))``: make the field a family of ROS
    parameters without defaults (:class:`MapSpec`)."""
    return {MAP_KEY: MapSpec(description, **kwargs)}


@dataclass(frozen=True)
class ParamMap:
    """One :func:`param_map` field of a (nested) config dataclass."""

    name: str  # the ROS names' first part: the field's name
    path: tuple[str, ...]  # attribute path from the top config
    spec: MapSpec

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f"{self.name}.{k}.{leaf}" for k in self.spec.keys for leaf in self.spec.leaves)

    def build(self, values: Mapping[str, Any]) -> Any:
        """The field's value from ROS values by name (others ignored); ValueError when one is
        missing or wrong."""
        return self.spec.build({n: values.get(n) for n in self.names}, self.spec.keys)


def parameter_maps(config_cls_or_obj, prefix: tuple[str, ...] = ()) -> list[ParamMap]:
    """Every :func:`param_map` field of a config dataclass (nested dataclasses walked)."""
    obj = config_cls_or_obj() if isinstance(config_cls_or_obj, type) else config_cls_or_obj
    out: list[ParamMap] = []
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if MAP_KEY in f.metadata:
            out.append(ParamMap(f.name, (*prefix, f.name), f.metadata[MAP_KEY]))
        elif dataclasses.is_dataclass(value) and not isinstance(value, type):
            out.extend(parameter_maps(value, (*prefix, f.name)))
    return out


@dataclass(frozen=True)
class ParamField:
    """One leaf ROS parameter of a (nested) config dataclass."""

    name: str  # ROS name
    path: tuple[str, ...]  # attribute path from the top config
    default: Any  # the config's default, as a Python value
    spec: ParamSpec

    @property
    def ros_default(self) -> Any:
        """The default as a ROS parameter value."""
        return to_ros(self.default, self.spec)


def to_ros(value: Any, spec: ParamSpec) -> Any:
    if value is None:
        if spec.none_value is None:
            raise TypeError("a None default needs param(none_value=...)")
        return spec.none_value
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, tuple):
        return list(value)
    return value


def parameter_fields(config_cls_or_obj, prefix: tuple[str, ...] = ()) -> list[ParamField]:
    """Every ROS parameter of a config dataclass (nested dataclasses walked), in field order."""
    obj = config_cls_or_obj() if isinstance(config_cls_or_obj, type) else config_cls_or_obj
    out: list[ParamField] = []
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        spec = f.metadata.get(PARAM_KEY)
        if spec is not None:
            out.append(ParamField(spec.name or f.name, (*prefix, f.name), value, spec))
        elif dataclasses.is_dataclass(value) and not isinstance(value, type):
            out.extend(parameter_fields(value, (*prefix, f.name)))
    names = [p.name for p in out]
    duplicated = sorted({n for n in names if names.count(n) > 1})
    if duplicated:
        raise TypeError(f"parameter names used twice in {type(obj).__name__}: {duplicated}")
    return out


def convert(field: ParamField, value: Any) -> Any:
    """A ROS value back to the config field's Python type; ValueError naming what is wrong."""
    spec, default = field.spec, field.default
    name = field.name
    if spec.none_value is not None and value == spec.none_value:
        return None
    kind = default if default is not None else spec.none_value
    try:
        if isinstance(kind, bool):
            if not isinstance(value, bool):
                raise TypeError
            out = value
        elif isinstance(kind, enum.Enum):
            out = type(kind)(value)
        elif isinstance(kind, int):
            if isinstance(value, bool) or not isinstance(value, int):
                raise TypeError
            out = int(value)
        elif isinstance(kind, float):
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise TypeError
            out = float(value)
        elif isinstance(kind, str):
            if not isinstance(value, str):
                raise TypeError
            out = value
        elif isinstance(kind, tuple | list):
            if not isinstance(value, Sequence) or isinstance(value, str):
                raise TypeError
            items = list(value)
            if kind and isinstance(kind[0], float):
                items = [float(v) for v in items]
            out = tuple(items) if isinstance(kind, tuple) else items
        else:
            out = value
    except (TypeError, ValueError):
        expected = type(kind).__name__
        if isinstance(kind, enum.Enum):
            expected = f"one of {[m.value for m in type(kind)]}"
        raise ValueError(f"parameter '{name}': {value!r} is not a valid {expected}") from None
    if spec.choices and value not in spec.choices:
        raise ValueError(f"parameter '{name}': {value!r} is not one of {list(spec.choices)}")
    if isinstance(out, int | float) and not isinstance(out, bool):
        if not math.isfinite(out):
            raise ValueError(f"parameter '{name}' must be finite, got {out}")
        if spec.min is not None and (out <= spec.min if spec.min_open else out < spec.min):
            above = ">" if spec.min_open else ">="
            raise ValueError(f"parameter '{name}' must be {above} {spec.min}, got {out}")
        if spec.max is not None and out > spec.max:
            raise ValueError(f"parameter '{name}' must be <= {spec.max}, got {out}")
    return out


def build_config(config_cls_or_obj, values: Mapping[str, Any]):
    """The config with the given ROS values (by ROS name; missing: defaults, a
    :func:`param_map` field built from its parameters); ValueError when a value or the
    config's own checks fail."""
    obj = config_cls_or_obj() if isinstance(config_cls_or_obj, type) else config_cls_or_obj
    fields = parameter_fields(obj)
    maps = parameter_maps(obj)
    known = {f.name for f in fields}.union(*(m.names for m in maps))
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(f"unknown parameters {unknown}")
    updates: dict[tuple[str, ...], Any] = {}
    for f in fields:
        if f.name in values:
            updates[f.path] = convert(f, values[f.name])
    for m in maps:
        updates[m.path] = m.build(values)
    try:
        return _replace_paths(obj, updates)
    except (TypeError, ValueError) as exc:
        raise ValueError(str(exc)) from None


def _replace_paths(obj, updates: Mapping[tuple[str, ...], Any]):
    own = {path[0]: v for path, v in updates.items() if len(path) == 1}
    nested: dict[str, dict[tuple[str, ...], Any]] = {}
    for path, v in updates.items():
        if len(path) > 1:
            nested.setdefault(path[0], {})[path[1:]] = v
    for name, sub in nested.items():
        own[name] = _replace_paths(getattr(obj, name), sub)
    return dataclasses.replace(obj, **own) if own else obj


def start_up_only(field: ParamField) -> str:
    """What a config parameter's descriptor says of it (``additional_constraints``), and a
    refused runtime set with it: no config parameter changes at runtime."""
    return (
        f"read at start-up only: restart the node with -p {field.name}:=<value> (or change "
        "its config file)"
    )


# --- parameter files ---------------------------------------------------------------------------


def flatten_parameters(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested YAML parameters to ROS 2's dotted names, as rcl does for --params-file."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(flatten_parameters(value, name + "."))
        else:
            flat[name] = value
    return flat


def node_section_keys(node_name: str) -> tuple[str, ...]:
    """The keys of a parameter file under which rcl applies a section to ``node_name`` in any
    namespace (the shipped files use ``/**/<node>``, which namespaces do not break)."""
    return (f"/**/{node_name}", node_name, f"/{node_name}", "/**")


def node_section(tree: Any, node_name: str) -> Mapping[str, Any] | None:
    """The ``ros__parameters`` mapping of ``node_name`` in a loaded parameter file, or None."""
    if not isinstance(tree, Mapping):
        return None
    for key in node_section_keys(node_name):
        section = tree.get(key)
        if isinstance(section, Mapping) and isinstance(section.get("ros__parameters"), Mapping):
            return section["ros__parameters"]
    return None


def load_parameters_file(path: str | Path, node_name: str) -> dict[str, Any]:
    """``/**/node_name: ros__parameters: ...`` of a ROS 2 parameter file, flattened."""
    section = node_section(yaml.safe_load(Path(path).read_text()), node_name)
    if section is None:
        raise ValueError(f"{path} has no '/**/{node_name}: ros__parameters:' section")
    return flatten_parameters(section)
