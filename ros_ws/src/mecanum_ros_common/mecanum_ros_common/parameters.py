"""Declaring a node's parameters from its spec list, and the one check of their start values and
updates every node shares.

A value a spec refuses ends the start (ValueError: ``construct_or_exit`` prints one ``cannot start:``
line, exit 2) and is refused as an update with the spec's reason, logged; the node never runs on it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from .parameter_spec import ParameterSpec, check_values


def parameter_descriptor(text: str, low: float | None = None, high: float | None = None,
                         read_only: bool = False) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(description=text, read_only=read_only)
    if low is not None and high is not None:
        descriptor.floating_point_range = [FloatingPointRange(from_value=low, to_value=high)]
    return descriptor


def spec_descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    """The descriptor ``ros2 param describe`` shows; rclpy itself refuses a float outside the range
    (lists and integers: the spec's check does it, rclpy applies ranges to float scalars only)."""
    bounds = spec.range
    if bounds is None:
        return parameter_descriptor(spec.description, read_only=spec.read_only)
    text = f'{spec.description}; {bounds.low:g}..{bounds.high:g} {bounds.unit}'
    if bounds.per_element or not isinstance(spec.default, float):
        return parameter_descriptor(text, read_only=spec.read_only)
    return parameter_descriptor(text, bounds.low, bounds.high, spec.read_only)


# Checks what a spec cannot (several parameters together) and applies a valid update; raises
# ValueError/TypeError to refuse it.
UpdateHook = Callable[[Mapping[str, object]], None]


def declare_parameters(node: Node, specs: Sequence[ParameterSpec],
                       on_update: UpdateHook | None = None) -> dict[str, object]:
    """Declare ``specs`` on ``node``, check the start values against them (ValueError naming the
    first refused one), and add the one on-set-parameters callback: an update a spec refuses, or
    ``on_update`` refuses by raising, is refused with the reason and logged. Returns the start values
    by name."""
    for spec in specs:
        node.declare_parameter(spec.name, spec.default, spec_descriptor(spec))
    values = {spec.name: node.get_parameter(spec.name).value for spec in specs}
    check_values(specs, values)

    def on_set(parameters: list[Parameter]) -> SetParametersResult:
        updates = {p.name: p.value for p in parameters}
        try:
            check_values(specs, updates)
            if on_update is not None:
                on_update(updates)  # runs right before rclpy stores the values
        except (ValueError, TypeError) as error:
            node.get_logger().warning(f'parameter update refused: {error}')
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)
    return values
