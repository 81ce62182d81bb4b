"""spin_node: the shutdown paths every node's main() goes through."""

from __future__ import annotations

import pytest
import rclpy
from rclpy.node import Node

from quadruped_grasp.ros import entry as ros_entry

pytestmark = pytest.mark.ros


class _Probe(Node):
    def __init__(self) -> None:
        super().__init__("spin_node_probe")


def test_an_executor_error_after_shutdown_is_a_clean_stop(monkeypatch):
    """SIGINT can shut the context down while the executor takes a message; rclpy then raises
    a RuntimeError from the take, which must not end the node with a traceback."""

    def spin(node):
        rclpy.shutdown()  # what the SIGINT handler does
        raise RuntimeError("Unable to convert call argument '0' to Python object")

    monkeypatch.setattr(ros_entry, "spin", spin)
    ros_entry.spin_node(_Probe, [])
    assert not rclpy.ok()


def test_an_executor_error_while_running_is_raised(monkeypatch):
    def spin(node):
        raise RuntimeError("a real failure")

    monkeypatch.setattr(ros_entry, "spin", spin)
    with pytest.raises(RuntimeError, match="a real failure"):
        ros_entry.spin_node(_Probe, [])
    assert not rclpy.ok()  # shut down on the way out all the same
