"""The one `main()` idiom for every node (ros2/demos' talker): init, spin, clean shutdown on Ctrl-C."""

from __future__ import annotations

from collections.abc import Callable

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


def spin_node(
    factory: Callable[[], Node],
    args: list[str] | None = None,
    run: Callable[[Node], None] | None = None,
) -> None:
    """Create the node with ``factory`` and spin it (or ``run(node)``, a node's own loop, e.g.
    the simulator's stepping) until SIGINT or an external shutdown.

    A ValueError raised while the node is built (a bad parameter) is logged as fatal and ends
    the process with exit code 2 instead of a traceback. A RuntimeError from the executor after
    the context was shut down (SIGINT landing while a message is taken) is a clean stop too.
    """
    rclpy.init(args=args)
    node = None
    try:
        node = factory()
        (run or rclpy.spin)(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if rclpy.ok():
            raise
    except ValueError as exc:
        if node is not None:
            raise
        rclpy.logging.get_logger("quadruped_grasp").fatal(f"cannot start: {exc}")
        raise SystemExit(2) from None
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
