"""Writing a results JSON, the one way every CLI ends: the figures and the machine that made
them (``quadruped_grasp.machine``), to a file and/or standard output, and the line that says
where they went and on which machine."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

from quadruped_grasp.machine import machine_info, machine_line


def with_machine(result: dict) -> dict:
    """``result`` with a ``machine`` block (kept when it has one)."""
    return result if "machine" in result else {**result, "machine": machine_info()}


def write_results(
    result: dict,
    path: str | Path | None,
    *,
    show: Callable[[dict], dict] | None = lambda r: r,
    indent: int = 2,
    summary_line: bool = False,
) -> dict:
    """Write ``result`` (with its machine) as JSON to ``path`` (when given) and print
    ``show(result)`` (None: print nothing); with ``summary_line``, then one line: the file
    written (when one was) and the machine. Returns what was written."""
    out = with_machine(result)
    if path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(out, indent=indent) + "\n")
    if show is not None:
        print(json.dumps(show(out), indent=indent))
    if summary_line:
        print((f"wrote {path}; " if path else "") + machine_line())
    return out
