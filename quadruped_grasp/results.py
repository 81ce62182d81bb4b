"""Writing a results JSON, the one way every CLI does it: the figures and the machine that
made them (``quadruped_grasp.machine``), to a file and/or standard output."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

from quadruped_grasp.machine import machine_info


def with_machine(result: dict) -> dict:
    """``result`` with a ``machine`` block (kept when it has one)."""
    return result if "machine" in result else {**result, "machine": machine_info()}


def write_results(
    result: dict,
    path: str | Path | None,
    *,
    show: Callable[[dict], dict] | None = lambda r: r,
    indent: int = 2,
) -> dict:
    """Write ``result`` (with its machine) as JSON to ``path`` (when given) and print
    ``show(result)`` (None: print nothing). Returns what was written."""
    out = with_machine(result)
    if path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(out, indent=indent) + "\n")
    if show is not None:
        print(json.dumps(show(out), indent=indent))
    return out
