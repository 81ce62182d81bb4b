"""The node graph in MuJoCo, lockstep: sim_bridge + leg and arm controllers via grasp_launch.

Checks the issue's acceptance figures (stand, squat, arm tracking, gripper) and that every
publisher/subscriber pair that exists in the graph matches in type and QoS.
"""

from __future__ import annotations

import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSCompatibility, qos_check_compatible
from ros_helpers import lockstep_graph_on_own_domain, spin_until

from grasp_eval.controllers_demo import exercise
from grasp_eval.graph import GraphProbe, stop_graph, wait_for_subscribers
from quadruped_grasp import names

pytestmark = pytest.mark.ros

# topic -> (publishing nodes, subscribing nodes) that must exist when these three nodes run
EXPECTED = {
    names.JOINT_STATES: ({"sim_bridge"}, {"leg_controller", "arm_controller"}),
    # the drive interface (the default); the effort interface's topics have the bridge only
    names.drive_command(names.LEG_CONTROLLER_NODE): ({"leg_controller"}, {"sim_bridge"}),
    names.drive_command(names.ARM_CONTROLLER_NODE): ({"arm_controller"}, {"sim_bridge"}),
    names.drive_gains(names.LEG_CONTROLLER_NODE): ({"leg_controller"}, {"sim_bridge"}),
    names.drive_gains(names.ARM_CONTROLLER_NODE): ({"arm_controller"}, {"sim_bridge"}),
    names.LEG_COMMANDS: (set(), {"sim_bridge"}),
    names.ARM_COMMANDS: (set(), {"sim_bridge"}),
    names.CLOCK: ({"sim_bridge"}, {"leg_controller", "arm_controller"}),
    names.LEG_TRAJECTORY: ({"graph_probe"}, {"leg_controller"}),
    names.ARM_TRAJECTORY: ({"graph_probe"}, {"arm_controller"}),
    names.GRIPPER_COMMAND: ({"graph_probe"}, {"arm_controller"}),
}


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    logs = tmp_path_factory.mktemp("graph_logs")
    small_camera = ["sim_bridge:camera_width:=160", "sim_bridge:camera_height:=120"]
    proc, context = lockstep_graph_on_own_domain(["sim_bridge:scenario:=idle", *small_camera], logs)
    probe = GraphProbe(context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe)
    try:
        wait_for_subscribers(probe, executor)
        yield probe, executor, logs
    finally:
        executor.shutdown()
        probe.destroy_node()
        context.try_shutdown()
        code = stop_graph(proc)
        assert code == 0, "grasp_launch did not shut down cleanly"


def test_every_endpoint_pair_matches_in_type_and_qos(graph):
    probe, executor, _ = graph

    def endpoints(topic):
        return probe.get_publishers_info_by_topic(topic), probe.get_subscriptions_info_by_topic(
            topic
        )

    def all_named() -> bool:  # node names arrive a little after the endpoints themselves
        return all(
            pub_nodes <= {p.node_name for p in endpoints(t)[0]}
            and sub_nodes <= {s.node_name for s in endpoints(t)[1]}
            for t, (pub_nodes, sub_nodes) in EXPECTED.items()
        )

    spin_until(probe, executor, all_named, 20.0)
    for topic, (publishers, subscribers) in EXPECTED.items():
        pubs, subs = endpoints(topic)
        assert publishers <= {p.node_name for p in pubs}, (topic, [p.node_name for p in pubs])
        assert subscribers <= {s.node_name for s in subs}, (topic, [s.node_name for s in subs])
        for p in pubs:
            for s in subs:
                assert p.topic_type == s.topic_type, (topic, p.node_name, s.node_name)
                compatibility, reason = qos_check_compatible(p.qos_profile, s.qos_profile)
                assert compatibility == QoSCompatibility.OK, (
                    topic,
                    p.node_name,
                    s.node_name,
                    reason,
                )


def test_stand_squat_arm_and_gripper_meet_the_acceptance_figures(graph):
    probe, executor, _ = graph
    fig = exercise(probe, executor, stand_s=10.0)
    assert fig.stand_max_height_error_m < 0.03
    assert fig.joint_limit_violations == 0
    assert fig.squat_final_height_error_m < 0.02
    assert fig.arm_rms_error_rad < 0.05
    assert fig.gripper_closed_opening_m < 0.01
    assert fig.gripper_open_opening_m > 0.28
