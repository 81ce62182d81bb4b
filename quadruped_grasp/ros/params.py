"""ROS parameters on a node from its config dataclass (``quadruped_grasp.params``: the fields).

:func:`declare_config` declares every parameter with its default and a ``ParameterDescriptor``
(description, range, read-only: the config is read at start-up only, so rclpy refuses a runtime
set), reads the values (launch overrides included) and builds the config.
:func:`unknown_overrides` finds the ``-p`` names a node never declared.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException

from quadruped_grasp.params import (
    ParamField,
    build_config,
    parameter_fields,
    parameter_maps,
    start_up_only,
)


def descriptor(field: ParamField):
    """The rcl_interfaces ParameterDescriptor of one config parameter: read-only (the node
    reads it at start-up only), with how to change it in ``additional_constraints``."""
    spec = field.spec
    d = ParameterDescriptor(
        name=field.name,
        description=spec.description,
        additional_constraints=start_up_only(field),
        read_only=True,
        dynamic_typing=isinstance(field.ros_default, float),  # a float also takes an int
    )
    if spec.min is not None or spec.max is not None:
        lo = -math.inf if spec.min is None else spec.min
        hi = math.inf if spec.max is None else spec.max
        if isinstance(field.ros_default, bool):
            pass
        elif isinstance(field.ros_default, int):
            big = 2**62
            d.integer_range = [
                IntegerRange(from_value=int(max(lo, -big)), to_value=int(min(hi, big)), step=0)
            ]
        elif isinstance(field.ros_default, float) and math.isfinite(lo) and math.isfinite(hi):
            d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    return d


def declare_config(node, config_cls_or_obj, skip: Sequence[str] = ()):
    """Declare every parameter of the config on ``node`` and return the config built from the
    node's values. ``skip``: ROS names the node declares itself.

    Every config parameter is read-only in its descriptor (the node reads it at start-up
    only): ``ros2 param set`` is refused, saying so, instead of succeeding and changing
    nothing. A :func:`param_map` field's parameters (the controllers' gains) are declared
    without a default, writable, and left to the node's own callbacks."""
    obj = config_cls_or_obj() if isinstance(config_cls_or_obj, type) else config_cls_or_obj
    values = {}
    for f in parameter_fields(obj):
        if f.name in skip:
            continue
        try:
            p = node.declare_parameter(f.name, f.ros_default, descriptor(f))
        except ParameterException as exc:
            raise ValueError(f"parameter '{f.name}': {exc}") from None
        values[f.name] = p.value
    for m in parameter_maps(obj):
        for name in m.names:
            any_value = ParameterDescriptor(
                name=name, description=m.spec.description, dynamic_typing=True
            )
            values[name] = node.declare_parameter(name, None, any_value).value
    return build_config(obj, values)


# Parameters every rclpy node has, or that rclpy itself reads.
ROS_OWN_PARAMETERS = frozenset({"use_sim_time", "start_type_description_service"})


def unknown_overrides(node) -> list[str]:
    """Parameter overrides given to ``node`` (``-p``, ``--params-file``) that it never
    declared: a misspelled name would otherwise be ignored without a word."""
    overrides = getattr(node, "_parameter_overrides", {}) or {}
    return sorted(
        name
        for name in overrides
        if name not in ROS_OWN_PARAMETERS and not node.has_parameter(name)
    )
