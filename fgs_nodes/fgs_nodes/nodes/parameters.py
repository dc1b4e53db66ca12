"""A node parameter's declaration from the schema: its ROS descriptor, and the error that stops a node."""
from __future__ import annotations

import math

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType

from ..core.params import ParamSpec

_PTYPE = {
    'float': ParameterType.PARAMETER_DOUBLE, 'int': ParameterType.PARAMETER_INTEGER,
    'bool': ParameterType.PARAMETER_BOOL, 'str': ParameterType.PARAMETER_STRING,
    'float_list': ParameterType.PARAMETER_DOUBLE_ARRAY, 'str_list': ParameterType.PARAMETER_STRING_ARRAY,
}


class ParameterError(SystemExit):
    """A node parameter is missing or out of range (exits the process with the message)."""


def descriptor(spec: ParamSpec, name: str | None = None, *, read_only: bool | None = None) -> ParameterDescriptor:
    """The ROS parameter descriptor of ``spec`` (declared as ``name``, default ``spec.name``; ``read_only``
    overrides the spec's, e.g. for a copy of another node's parameter)."""
    ro = spec.read_only if read_only is None else read_only
    d = ParameterDescriptor(name=name or spec.name, type=_PTYPE[spec.type], read_only=ro)
    text = spec.description
    if spec.choices:
        text += f" (one of: {', '.join(spec.choices)})"
    text += (' [read-only: structural, fixed for the run; set it in the scenario]' if ro else
             ' [tunable: ros2 param set applies it at the next step]')
    d.description = text
    if spec.type == 'float' and (spec.min is not None or spec.max is not None):
        d.floating_point_range = [FloatingPointRange(
            from_value=float(spec.min) if spec.min is not None else -math.inf,
            to_value=float(spec.max) if spec.max is not None else math.inf, step=0.0)]
    if spec.type == 'int' and (spec.min is not None or spec.max is not None):
        d.integer_range = [IntegerRange(
            from_value=int(spec.min) if spec.min is not None else -2 ** 63,
            to_value=int(spec.max) if spec.max is not None else 2 ** 63 - 1, step=1)]
    return d
