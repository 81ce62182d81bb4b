"""The wrist camera in its own process (sim_bridge.camera_process, issue 29): the same frame as
the simulator's own renderer, one frame at a time (skipped and counted when busy in real time),
restarted when it dies; the bridge drops a frame delivered too late after its capture."""

from __future__ import annotations

import os
import signal
import threading
import time

import mujoco
import numpy as np
import pytest

from sim_bridge.camera_process import CameraProcess, CameraSpec
from sim_bridge.rgbd_camera import RenderJob
from sim_bridge.scenarios import make_scenario
from sim_bridge.simulation import SimConfig, Simulation

CONFIG = SimConfig(camera_width=160, camera_height=120)
SEED = 5


class Frames:
    def __init__(self):
        self.got: list[tuple[RenderJob, np.ndarray, np.ndarray]] = []
        self.event = threading.Event()

    def __call__(self, job, rgb, depth):
        self.got.append((job, rgb, depth))
        self.event.set()

    def wait(self, n: int, timeout: float = 30.0) -> bool:
        end = time.monotonic() + timeout
        while len(self.got) < n and time.monotonic() < end:
            self.event.wait(0.05)
            self.event.clear()
        return len(self.got) >= n


@pytest.fixture(scope="module")
def scene():
    sim = Simulation(CONFIG, seed=SEED)
    sim.reset(make_scenario("static", 3).layout)
    for _ in range(10):
        sim.step_control()
    # after mj_step the data's frames are those of the step's start; the child computes them
    # from the positions it is given, so make them agree here (the frame is of this qpos)
    mujoco.mj_forward(sim.model, sim.data)
    yield sim
    sim.close()


def job_of(sim: Simulation, payload=None) -> RenderJob:
    return RenderJob(sim.data.qpos.copy(), sim.time, False, payload)


def test_the_process_renders_the_frame_the_simulator_would(scene):
    frames = Frames()
    cam = CameraProcess(CameraSpec(CONFIG, SEED), frames)
    try:
        assert cam.wait_ready()
        assert cam.submit(job_of(scene, "stamp"), wait=True)
        assert frames.wait(1)
        job, rgb, depth = frames.got[0]
        assert job.payload == "stamp" and job.time == scene.time  # the capture's own time
        local = scene.render_camera()
        np.testing.assert_array_equal(rgb, local.rgb)
        np.testing.assert_array_equal(depth, local.depth_mm())  # the seeded D435 model too
        assert cam.skipped == 0 and not cam.errors
    finally:
        cam.close()


def test_a_frame_due_while_one_renders_is_skipped_and_counted(scene):
    release = threading.Event()
    frames = Frames()

    def slow(job, rgb, depth):  # the publisher busy with the first frame
        release.wait(10.0)
        frames(job, rgb, depth)

    cam = CameraProcess(CameraSpec(CONFIG, SEED), slow)
    try:
        assert cam.wait_ready()
        assert cam.submit(job_of(scene, 1), wait=False)
        assert not cam.submit(job_of(scene, 2), wait=False)  # real time: never queued
        assert cam.skipped == 1
        release.set()
        assert frames.wait(1) and cam.wait_idle(10.0)
        assert cam.submit(job_of(scene, 3), wait=False)
        assert frames.wait(2)
        assert [j.payload for j, _, _ in frames.got] == [1, 3]
    finally:
        release.set()
        cam.close()


def test_a_camera_process_that_dies_is_started_again(scene):
    frames = Frames()
    cam = CameraProcess(CameraSpec(CONFIG, SEED), frames)
    try:
        assert cam.wait_ready()
        os.kill(cam._proc.pid, signal.SIGKILL)
        cam._proc.wait()
        assert cam.submit(job_of(scene, "after"), wait=True)
        assert frames.wait(1)
        assert cam.restarts == 1 and any("ended" in e for e in cam.errors)
    finally:
        cam.close()


@pytest.mark.ros
def test_the_bridge_drops_a_frame_delivered_too_late_after_its_capture(rclpy_context):
    from ros_helpers import realtime_bridge_without_camera

    node = realtime_bridge_without_camera(rclpy_context)
    try:
        published = []
        node.color_pub.publish = published.append
        node.depth_pub.publish = lambda msg: None
        for _ in range(60):  # 0.3 s of sim time
            node.sim.step_control()
        rgb = np.zeros((node.sim.config.camera_height, node.sim.config.camera_width, 3), np.uint8)
        depth = np.zeros(rgb.shape[:2], np.uint16)
        stamp = node.get_clock().now().to_msg()
        late = RenderJob(node.sim.data.qpos.copy(), node.sim.time - 0.25, False, stamp)
        fresh = RenderJob(node.sim.data.qpos.copy(), node.sim.time - 0.05, False, stamp)
        node._deliver_frame(late, rgb, depth)
        assert node.late_frames == 1 and not published
        node._deliver_frame(fresh, rgb, depth)
        assert node.late_frames == 1 and len(published) == 1
    finally:
        node.destroy_node()
