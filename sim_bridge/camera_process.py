"""The wrist camera in a process of its own, beside the physics (no ROS here).

A real robot's camera never costs its control loop anything; a render (3-27 ms) and the D435
depth model (6-23 ms) inside the simulator's process did, on the core and under the GIL the
physics needs every 5 ms. ``CameraProcess`` renders and runs the depth model in a spawned
process: the simulator hands it the positions of the step to photograph (``RenderJob``) and
steps on; the process writes the colour image and the 16UC1 depth into shared memory and says
so; a thread of the simulator's publishes them (``deliver``), with the frame's capture stamp.

The frames are those of the simulator's own renderer (the child builds the same
``Simulation`` from the same configuration and seed, and its ``frame`` makes the depth): a
frame depends on the state and the seed only, in whichever process it is rendered.

One frame at a time: a frame due while the previous is still being rendered waits
(``wait=True``, lockstep) or is skipped and counted (real time: a camera that cannot keep up
runs at the rate it can). A child that dies is counted as an error and started again.
"""

from __future__ import annotations

import argparse
import os
import pickle
import socket
import subprocess
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing import resource_tracker, shared_memory
from multiprocessing.connection import Connection

import numpy as np

from sim_bridge import select_pyopengl_platform
from sim_bridge.rgbd_camera import RenderJob

READY_TIMEOUT_S = 60.0
MAX_RESTARTS = 3


@dataclass(frozen=True)
class CameraSpec:
    """What the child needs to build the simulator's camera: its configuration and seed."""

    config: object  # SimConfig
    seed: int
    world_path: str | None = None


def _child(conn: Connection, shm_name: str) -> None:
    import mujoco

    from sim_bridge.simulation import Simulation

    spec: CameraSpec = pickle.loads(conn.recv_bytes())
    shm = shared_memory.SharedMemory(name=shm_name)
    # the parent owns the segment (Python 3.11 registers it here too: its tracker would unlink
    # it when this process ends)
    resource_tracker.unregister(shm._name, "shared_memory")
    try:
        sim = Simulation(spec.config, spec.world_path, seed=spec.seed)
        camera = sim.make_camera()
        h, w = spec.config.camera_height, spec.config.camera_width
        rgb_out = np.ndarray((h, w, 3), np.uint8, buffer=shm.buf, offset=0)
        depth_out = np.ndarray((h, w), np.uint16, buffer=shm.buf, offset=h * w * 3)
        conn.send(("ready", None))
        while True:
            job = conn.recv()
            if job is None:
                return
            qpos, t, hide = job
            try:
                sim.data.qpos[:] = qpos
                sim.data.time = t
                mujoco.mj_kinematics(sim.model, sim.data)
                mujoco.mj_camlight(sim.model, sim.data)
                rgb, depth = camera.render(sim.data, hide)
                frame = sim.frame(t, rgb, depth)
                rgb_out[...] = frame.rgb
                depth_out[...] = frame.depth_mm()
                conn.send(("done", None))
            except Exception as exc:  # noqa: BLE001 - one frame lost, reported, the camera goes on
                conn.send(("error", repr(exc)))
    except (EOFError, KeyboardInterrupt):
        return
    finally:
        shm.close()


class CameraProcess:
    """Frames of ``RenderJob``s rendered in a child process and handed to ``deliver(job, rgb,
    depth_mm)`` in a thread of this process (the same interface as ``CameraWorker``)."""

    def __init__(
        self, spec: CameraSpec, deliver: Callable[[RenderJob, np.ndarray, np.ndarray], None]
    ):
        self.spec = spec
        self._deliver = deliver
        h, w = spec.config.camera_height, spec.config.camera_width
        self._shape = (h, w)
        self._shm = shared_memory.SharedMemory(create=True, size=h * w * 5)
        self._rgb = np.ndarray((h, w, 3), np.uint8, buffer=self._shm.buf, offset=0)
        self._depth = np.ndarray((h, w), np.uint16, buffer=self._shm.buf, offset=h * w * 3)
        self._idle = threading.Event()
        self._lock = threading.Lock()
        self.skipped = 0  # frames dropped because the previous was still being rendered
        self.errors: list[str] = []
        self.restarts = 0
        self._closed = False
        self._job: RenderJob | None = None
        self._start()

    def _start(self) -> None:
        """A fresh interpreter (no forked GL or DDS state) running this module, on one end of
        a socket pair."""
        select_pyopengl_platform()  # the child renders, in this environment
        mine, theirs = socket.socketpair()
        child = ["--fd", str(theirs.fileno()), "--shm", self._shm.name]
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "sim_bridge.camera_process", *child],
            pass_fds=(theirs.fileno(),),
            stdin=subprocess.DEVNULL,
        )
        theirs.close()
        self._sock = mine
        self._conn = Connection(os.dup(mine.fileno()))
        self._conn.send_bytes(pickle.dumps(self.spec))
        self._ready = threading.Event()
        self._idle.clear()
        self._thread = threading.Thread(target=self._receive, name="camera", daemon=True)
        self._thread.start()

    def _receive(self) -> None:
        job: RenderJob | None = None
        try:
            kind, _ = self._conn.recv()
            if kind != "ready":
                raise EOFError("camera process did not start")
            self._ready.set()
            self._idle.set()
            while True:
                kind, detail = self._conn.recv()
                with self._lock:
                    job, self._job = self._job, None
                if kind == "done" and job is not None:
                    try:
                        self._deliver(job, self._rgb.copy(), self._depth.copy())
                    except Exception as exc:  # noqa: BLE001 - a frame lost, the camera goes on
                        self.errors.append(repr(exc))
                elif kind == "error":
                    self.errors.append(detail)
                self._idle.set()
        except (EOFError, OSError) as exc:
            if not self._closed:
                self.errors.append(f"camera process ended: {exc!r}")
            self._ready.clear()
            self._idle.set()  # nobody waits for a dead camera

    @property
    def alive(self) -> bool:
        return self._proc.poll() is None and self._ready.is_set()

    def wait_ready(self, timeout: float = READY_TIMEOUT_S) -> bool:
        return self._ready.wait(timeout)

    def submit(self, job: RenderJob, wait: bool) -> bool:
        """Queue a frame; ``wait``: until the previous is done (else skip it when busy)."""
        if self._proc.poll() is not None and not self._closed:
            if self.restarts >= MAX_RESTARTS:
                self.skipped += 1
                return False
            self.restarts += 1
            self._start()
        if wait:
            self.wait_ready()
        elif not self._ready.is_set():
            self.skipped += 1  # still starting: no frame yet
            return False
        if not wait and not self._idle.is_set():
            self.skipped += 1
            return False
        self._idle.wait()
        if not self._ready.is_set():
            self.skipped += 1
            return False
        self._idle.clear()
        with self._lock:
            self._job = job
        try:
            self._conn.send((job.qpos, job.time, job.hide_target))
        except (OSError, ValueError) as exc:
            self.errors.append(f"camera process unreachable: {exc!r}")
            self._idle.set()
            return False
        return True

    def wait_idle(self, timeout: float | None = None) -> bool:
        return self._idle.wait(timeout)

    def close(self, timeout: float = 5.0) -> None:
        self._closed = True
        try:
            if self._proc.poll() is None:
                self._idle.wait(timeout)
                self._conn.send(None)
            self._proc.wait(timeout)
        except (OSError, ValueError, subprocess.TimeoutExpired):
            self._proc.kill()
            self._proc.wait()
        finally:
            self._conn.close()
            self._sock.close()
            self._thread.join(timeout)
            self._shm.close()
            self._shm.unlink()


def main(argv: list[str] | None = None) -> None:
    """The child: ``python -m sim_bridge.camera_process --fd N --shm NAME``."""
    parser = argparse.ArgumentParser(description="the simulator's camera process")
    parser.add_argument("--fd", type=int, required=True)
    parser.add_argument("--shm", required=True)
    args = parser.parse_args(argv)
    _child(Connection(args.fd), args.shm)


if __name__ == "__main__":
    main()
