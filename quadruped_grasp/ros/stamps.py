"""builtin_interfaces Time/Duration <-> float seconds, written once for every node and tool."""

from __future__ import annotations

from builtin_interfaces.msg import Duration, Time


def stamp_seconds(stamp) -> float:
    """Seconds of a builtin_interfaces/Time (or Duration)."""
    return stamp.sec + stamp.nanosec * 1e-9


def _split(t: float) -> tuple[int, int]:
    ns = max(0, int(round(t * 1e9)))
    return ns // 1_000_000_000, ns % 1_000_000_000


def time_msg(t: float) -> Time:
    """builtin_interfaces/Time for ``t`` seconds (negative times clamp to 0)."""
    sec, nanosec = _split(t)
    return Time(sec=sec, nanosec=nanosec)


def duration_msg(t: float) -> Duration:
    """builtin_interfaces/Duration for ``t`` seconds (negative durations clamp to 0)."""
    sec, nanosec = _split(t)
    return Duration(sec=sec, nanosec=nanosec)
