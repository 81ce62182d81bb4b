"""/diagnostics messages: one status per node with its counters as key/value pairs (the latency
windows summarised in them are ``quadruped_grasp.rolling_stats``)."""

from __future__ import annotations

from collections.abc import Mapping

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue


def diagnostic_array(
    name: str,
    message: str,
    values: Mapping[str, object],
    stamp,
    level: bytes = DiagnosticStatus.OK,
    hardware_id: str = "",
) -> DiagnosticArray:
    """A DiagnosticArray holding one DiagnosticStatus; values are stringified."""
    status = DiagnosticStatus(
        level=level,
        name=name,
        hardware_id=hardware_id,
        message=message,
        values=[KeyValue(key=str(k), value=str(v)) for k, v in values.items()],
    )
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = stamp
    return msg
