"""jtp_node drives the simulated arm onto the bag (GDC replaced by a ground-truth oracle).

sim_bridge (lockstep, static scenario) + both controllers + jtp_node via grasp_launch; the test
publishes the bag's true grasp pose on /gdc/grasp_pose, as GDC would, until JTP stops
replanning. Passing means Algorithm 1 runs end to end on the real topics: approach, blind
approach within d_min, the jaw closes on the bag (opening ~ the bag's 0.15 m width), and the bag
is lifted >= 10 cm and held for 2 s.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from ros_helpers import lockstep_graph_on_own_domain, stamp_seconds
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from grasp_eval.graph import stop_graph
from grasp_eval.ground_truth import GroundTruthGrasp, pose_se3
from quadruped_grasp import names
from quadruped_grasp.ros.qos import LATCHED

pytestmark = pytest.mark.ros


def test_jtp_grasps_the_bag_in_simulation(tmp_path):
    graph, context = lockstep_graph_on_own_domain(
        ["sim_bridge:scenario:=static", "sim_bridge:seed:=1", "sim_bridge:camera_enabled:=false"],
        tmp_path,
        nodes=("sim_bridge", "leg_controller", "arm_controller", "jtp"),
    )
    node = Node("oracle", context=context)
    st: dict = {"phases": []}
    node.create_subscription(PoseStamped, names.SIM_TARGET_POSE, lambda m: st.update(target=m), 10)
    node.create_subscription(PoseStamped, names.SIM_BASE_POSE, lambda m: st.update(base=m), 10)
    node.create_subscription(JointState, names.JOINT_STATES, lambda m: st.update(js=m), 10)
    node.create_subscription(
        String, names.JTP_PHASE, lambda m: st["phases"].append(m.data), LATCHED
    )
    pub = node.create_publisher(PoseStamped, names.GDC_GRASP_POSE, 10)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    oracle = GroundTruthGrasp()
    last_sent = -1.0
    try:
        deadline = time.monotonic() + 240.0
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.02)
            if not all(k in st for k in ("target", "base", "js")):
                continue
            t = stamp_seconds(st["js"].header.stamp)
            phase = st["phases"][-1] if st["phases"] else "idle"
            z = st["target"].pose.position.z
            st.setdefault("z0", z)
            if phase == "done":
                st.setdefault("done_t", t)
                st.setdefault("held_z", []).append(z)
                if t > st["done_t"] + 2.0:  # held for 2 s after the lift
                    break
                continue
            if phase in ("idle", "approach") and t > 1.0 and t - last_sent >= 0.2:
                tgt, base = st["target"].pose, st["base"].pose
                g = oracle.grasp(
                    pose_se3(
                        (base.position.x, base.position.y, base.position.z),
                        (
                            base.orientation.x,
                            base.orientation.y,
                            base.orientation.z,
                            base.orientation.w,
                        ),
                    ),
                    pose_se3(
                        (tgt.position.x, tgt.position.y, tgt.position.z),
                        (
                            tgt.orientation.x,
                            tgt.orientation.y,
                            tgt.orientation.z,
                            tgt.orientation.w,
                        ),
                    ),
                )
                msg = PoseStamped()
                msg.header.frame_id = names.ARM_BASE_FRAME
                msg.header.stamp = st["js"].header.stamp
                msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (
                    float(v) for v in g.position
                )
                q = g.quaternion_xyzw()
                o = msg.pose.orientation
                o.x, o.y, o.z, o.w = (float(v) for v in q)
                pub.publish(msg)
                last_sent = t
        js = st["js"]
    finally:
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
        assert stop_graph(graph) == 0
    phases = st["phases"]
    assert phases[-1] == "done", (phases, (tmp_path / "jtp.log").read_text()[-2000:])
    for expected in ("approach", "blind_approach", "closing", "lifting"):
        assert expected in phases
    lifted = np.asarray(st["held_z"]) - st["z0"]
    assert lifted.min() >= 0.10, f"bag lifted only {lifted.min():.3f} m while held"
    opening = 2.0 * js.position[list(js.name).index(names.GRIPPER_JOINT)]
    assert opening == pytest.approx(0.15, abs=0.03), "the jaws must stop on the bag's sides"
    assert np.isfinite(opening)
