"""The rolling latency windows every node summarises on /diagnostics (no ROS): the last samples
of a figure and their percentiles."""

from __future__ import annotations

import math

import numpy as np


class RollingStats:
    """The last ``window`` samples of a latency (or any figure): percentiles for /diagnostics."""

    def __init__(self, window: int = 1000) -> None:
        if window < 1:
            raise ValueError("window must be >= 1")
        self._buf = np.full(window, np.nan)
        self._n = 0  # samples ever added

    def __len__(self) -> int:
        return min(self._n, len(self._buf))

    @property
    def count(self) -> int:
        """Samples added since the start (or the last clear)."""
        return self._n

    def add(self, value: float) -> None:
        self._buf[self._n % len(self._buf)] = value
        self._n += 1

    def clear(self) -> None:
        self._buf[:] = np.nan
        self._n = 0

    def percentile(self, q: float) -> float:
        """The ``q``-th percentile of the window (NaN when empty)."""
        if not len(self):
            return math.nan
        return float(np.nanpercentile(self._buf[: len(self)], q))

    def summary_ms(self, prefix: str) -> dict[str, str]:
        """``{prefix}_p50_ms``, ``_p99_ms`` and ``_max_ms`` of a window of seconds."""
        if not len(self):
            return {f"{prefix}_p50_ms": "nan", f"{prefix}_p99_ms": "nan", f"{prefix}_max_ms": "nan"}
        window = self._buf[: len(self)]
        return {
            f"{prefix}_p50_ms": f"{1e3 * float(np.nanpercentile(window, 50)):.2f}",
            f"{prefix}_p99_ms": f"{1e3 * float(np.nanpercentile(window, 99)):.2f}",
            f"{prefix}_max_ms": f"{1e3 * float(np.nanmax(window)):.2f}",
        }
