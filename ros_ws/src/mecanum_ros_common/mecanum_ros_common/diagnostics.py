"""A node's health on /diagnostics: one DiagnosticStatus, its counters as key/value strings."""

from __future__ import annotations

from collections.abc import Mapping

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


def diagnostic_array(stamp: Time, name: str, hardware_id: str, level: bytes, message: str,
                     values: Mapping[str, object]) -> DiagnosticArray:
    """One status in an array stamped ``stamp``; each value as its str()."""
    status = DiagnosticStatus(name=name, hardware_id=hardware_id, level=level, message=message,
                              values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
    array = DiagnosticArray(status=[status])
    array.header.stamp = stamp
    return array


class DiagnosticsPublisher:
    """Publishes the node's status, named '<node's full name>: <what>', stamped with its clock."""

    def __init__(self, node: Node, what: str, hardware_id: str, topic: str = '/diagnostics') -> None:
        self._node = node
        self._publisher = node.create_publisher(DiagnosticArray, topic, 10)
        self.name = f'{node.get_fully_qualified_name()}: {what}'
        self.hardware_id = hardware_id

    def publish(self, level: bytes, message: str, values: Mapping[str, object]) -> None:
        self._publisher.publish(diagnostic_array(
            self._node.get_clock().now().to_msg(), self.name, self.hardware_id, level, message, values))
