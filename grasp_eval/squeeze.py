"""A slower machine on this one (issue 29): the graph pinned to one core, shared with a busy
process, as ``../shared/tools/squeeze -n 1`` does by hand.

Machines of this kind differ about 3x in speed per core; one core shared with a busy process
gives the graph about half a core of this machine, which is about the slow one. ``Squeeze``
starts the busy process(es) on ``core`` and measures, pinned beside them, the calibration the
graph will see (``quadruped_grasp.machine.calibrate``: its speed index reads about 0.5 here);
``prefix()`` is what to put before a command to pin it there (``taskset``). The harness's own
process (the recorder) moves off the squeezed core while it lasts: it observes, it is not part
of the robot.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time

BUSY = "while True: pass"


class Squeeze:
    def __init__(self, core: int = 0, hogs: int = 1, calibration_s: float = 1.0):
        if shutil.which("taskset") is None:
            raise RuntimeError("the squeeze needs taskset (util-linux)")
        self.core, self.hogs, self.calibration_s = int(core), int(hogs), float(calibration_s)
        self._busy: list[subprocess.Popen] = []
        self.calibration: dict | None = None
        self._affinity: set[int] | None = None

    def prefix(self) -> list[str]:
        return ["taskset", "-c", str(self.core)]

    def __enter__(self) -> Squeeze:
        self._affinity = os.sched_getaffinity(0)
        others = self._affinity - {self.core}
        if others:
            os.sched_setaffinity(0, others)
        self._busy = [
            subprocess.Popen([*self.prefix(), sys.executable, "-c", BUSY]) for _ in range(self.hogs)
        ]
        time.sleep(0.2)  # the hogs running before the calibration
        code = (
            "import json; from quadruped_grasp.machine import calibrate; "
            f"print(json.dumps(calibrate({self.calibration_s})))"
        )
        out = subprocess.run(
            [*self.prefix(), sys.executable, "-c", code], capture_output=True, text=True, timeout=60
        )
        if out.returncode == 0:
            self.calibration = json.loads(out.stdout.strip().splitlines()[-1])
        return self

    def __exit__(self, *exc) -> None:
        for p in self._busy:
            p.kill()
            p.wait()
        self._busy = []
        if self._affinity is not None:
            os.sched_setaffinity(0, self._affinity)

    def record(self) -> dict:
        """What a result says of the squeeze."""
        return {"core": self.core, "busy_processes": self.hogs, "calibration": self.calibration}


def main(argv: list[str] | None = None) -> int:
    """``python -m grasp_eval.squeeze [-c CORE] [-n HOGS] COMMAND...``: COMMAND and everything it
    starts pinned to CORE beside HOGS busy processes (``make test-squeezed``); prints the
    calibration it measured there and returns COMMAND's exit code."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m grasp_eval.squeeze", description=main.__doc__)
    parser.add_argument("-c", "--core", type=int, default=0)
    parser.add_argument("-n", "--hogs", type=int, default=1)
    parser.add_argument("command", nargs=argparse.REMAINDER)
    args = parser.parse_args(argv)
    if not args.command:
        parser.error("give the command to run squeezed")
    with Squeeze(args.core, args.hogs) as squeeze:
        cal = squeeze.calibration or {}
        print(
            f"squeeze: core {args.core} shared with {args.hogs} busy process(es), speed index "
            f"{cal.get('speed_index', float('nan')):.2f}: {' '.join(args.command)}",
            file=sys.stderr,
            flush=True,
        )
        return subprocess.call([*squeeze.prefix(), *args.command])


if __name__ == "__main__":
    sys.exit(main())
