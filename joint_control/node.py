"""The rclpy wiring shared by the leg and arm controllers (logic: joint_control.controller).

One command per state: every usable ``/joint_states`` message produces exactly one effort
command (sensor_msgs/JointState: the controller's joints by name, their efforts, header.stamp =
the stamp of the state it answers; the simulator's lockstep mode waits for it). The controller's
clock is the joint-state header stamp; its node clock against that stamp is the state's lag,
which schedules the gains for a delayed loop (``DelaySchedule``). The subscription keeps only
the newest state, so a controller that fell behind answers the present. Unusable states (a
missing joint, NaN, wrong sizes) are logged (throttled), counted and answered with nothing.
``/diagnostics`` (1 Hz, steady clock): the counters, the lag and compute-time percentiles, the
missed control periods and the delay estimate.

Hold safely, precisely: a steady-clock watchdog declares ``/joint_states`` stale after
``state_timeout`` seconds without a usable state; the active trajectory is then aborted, the
integral reset and the reference frozen at the last measured position. When states resume the
controller holds that position until a new trajectory arrives (the drives separately hold on
their own when commands stop, sim_bridge's ``command_loss``). ``<controller>/estop`` (std_srvs/SetBool, one
server per controller; the graph's ``estop``, served by jtp, calls both) engages
hold-at-measured-position with zero feed-forward; trajectories are rejected until it is
released.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool
from trajectory_msgs.msg import JointTrajectory

from joint_control.actions import control_msgs_available, follow_joint_trajectory_server
from joint_control.controller import FeedForward, JointController
from joint_control.goals import FollowGoal
from joint_control.params import GAIN_FIELDS, ControllerParams
from joint_control.pid import PidGains
from joint_control.safety import ControllerCounters
from joint_control.timing import LoopTiming
from quadruped_grasp import names
from quadruped_grasp.joint_states import JointStateSelector, MeasuredState
from quadruped_grasp.params import parameter_maps
from quadruped_grasp.robot_model import JointLimits, RobotModel
from quadruped_grasp.ros.guarded_node import GuardedNode
from quadruped_grasp.ros.params import declare_config
from quadruped_grasp.ros.qos import LATCHED, LATEST, RELIABLE
from quadruped_grasp.ros.stamps import stamp_seconds
from quadruped_grasp.standing import standing_joint_positions
from quadruped_grasp.timeline import TickClock, Timeline

LOG_THROTTLE_S = 1.0
CLOCKS_AGREE_S = 1.0  # a state's stamp further than this from the node's clock: another clock


class JointControllerNode(GuardedNode):
    """Subscriptions, publisher, e-stop service, watchdog and parameters of one controller."""

    def __init__(
        self,
        node_name: str,
        joints: Sequence[str],
        group_of: Callable[[str], str],
        commands_topic: str,
        trajectory_topic: str,
        make_feedforward: Callable[[RobotModel], FeedForward],
        params_cls: type[ControllerParams],
        **node_kwargs,
    ):
        super().__init__(node_name, **node_kwargs)
        self.joints = tuple(joints)
        # joints trajectories may not name: their own interface (the arm's gripper_joint)
        self.reserved_joints: dict[str, str] = {}
        self.group_of = group_of
        self.params = self._declare_parameters(params_cls)
        self.robot = RobotModel()
        limits = self.effort_limits(self.robot.limits(self.joints))
        feedforward = make_feedforward(self.robot) if self.params.gravity_feedforward else None
        self.controller = JointController(
            self.joints,
            limits,
            self.params.pid_config(self.joints, group_of, limits.effort),
            feedforward,
            self.params.delay,
            self.params.trajectory_limits,
        )
        self.published_commands = 0
        self.stale = False
        self._last_state_steady: float | None = None
        self.timing = LoopTiming()
        self._select = JointStateSelector(self.joints, names.ALL_JOINTS)
        # the states' stamps: a late one, or one of another clock, is dropped (and counted)
        self._timeline = Timeline()
        self._clock_mismatch_warned = False

        self.drive_interface = self.params.command_interface == "drive"
        if self.drive_interface:  # set-points per state, the drive's loop when it changes
            self._command_pub = self.create_publisher(
                JointState, names.drive_command(node_name), RELIABLE
            )
            self._gains_pub = self.create_publisher(
                JointState, names.drive_gains(node_name), LATCHED
            )
            self.publish_drive_gains()
        else:
            self._command_pub = self.create_publisher(JointState, commands_topic, RELIABLE)
        # joint_trajectory_controller's controller_state, where control_msgs is importable,
        # and the same reference, feedback and error as three JointStates (documented aliases,
        # kept for a release: where control_msgs is missing they are the only ones)
        self._jtc_state_pub = None
        if control_msgs_available():
            from control_msgs.msg import JointTrajectoryControllerState

            self._jtc_state_pub = self.create_publisher(
                JointTrajectoryControllerState, f"{node_name}/{names.CONTROLLER_STATE}", RELIABLE
            )
        self._state_pubs = {
            part: self.create_publisher(
                JointState, f"{node_name}/{names.CONTROLLER_STATE}/{part}", RELIABLE
            )
            for part in ("reference", "feedback", "error")
        }
        rate = self.params.state_publish_rate
        self._state_ticks = TickClock(1.0 / rate) if rate > 0.0 else None
        # The newest state only: a controller that fell behind answers the present.
        self.create_subscription(JointState, names.JOINT_STATES, self._on_joint_state, LATEST)
        self.create_subscription(JointTrajectory, trajectory_topic, self._on_trajectory, RELIABLE)
        # where control_msgs is importable: <controller>/follow_joint_trajectory (and the
        # subclasses' own, the arm's gripper_cmd), joint_control.actions
        self.goal: FollowGoal | None = None  # the newest FollowJointTrajectory goal
        self.action_servers = []
        if control_msgs_available():
            self.action_servers.append(follow_joint_trajectory_server(self))
        self.create_service(SetBool, names.controller_estop(node_name), self._on_estop)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        period = min(self.params.state_timeout / 2.0, 0.05)
        self._watchdog = self.create_timer(period, self._check_stale, clock=steady)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        self.get_logger().info(
            f"{len(self.joints)} joints, feed-forward "
            f"{'on' if feedforward else 'off'}, anti-windup {self.params.antiwindup.value}, "
            f"state timeout {self.params.state_timeout:.3f} s"
        )

    # --- hooks for the subclasses ------------------------------------------------------------
    def effort_limits(self, limits: JointLimits) -> JointLimits:
        """The effort limits to clamp to (default: the robot description's)."""
        return limits

    def before_update(self, t: float, state: MeasuredState) -> None:
        """Called with each usable joint state before the controller computes its command
        (the leg controller's gait streams its references here)."""

    def after_command(self, t: float, state: MeasuredState, stamp) -> None:
        """Called with each usable joint state once its command is out (``stamp``: the
        state's header stamp): work that must see every state but not delay the command (the
        leg odometry)."""

    def on_hold(self, why: str) -> None:
        """The controller now holds (``why``: 'stale', 'estop', 'fault'): whatever drives it
        stops."""

    def enter_safe_state(self, where: str) -> None:
        """After an unexpected error: hold the last measured position (until a new trajectory)."""
        self.controller.on_fault()
        self.on_hold("fault")

    def extra_diagnostics(self) -> dict:
        """More key/values for this controller's /diagnostics status."""
        return {}

    @property
    def counters(self) -> ControllerCounters:
        return self.controller.counters

    # --- parameters ---------------------------------------------------------------------------
    def _declare_parameters(self, params_cls: type[ControllerParams]) -> ControllerParams:
        params = declare_config(self, params_cls)
        # The gains are the parameters that change at runtime (a PID tuned live, as with
        # ros2_control's pid_controller): validated here, applied once every callback accepted.
        (self._gains,) = (m for m in parameter_maps(params) if m.path == ("gains",))
        self._gain_names = set(self._gains.names)
        self.add_on_set_parameters_callback(self._validate_gains)
        self.add_post_set_parameters_callback(self._apply_gains)
        return params

    def _changed_gains(self, params) -> dict[str, PidGains]:
        """The groups' gains with ``params`` applied; ValueError when one is not valid."""
        flat = {
            f"gains.{group}.{f}": getattr(g, f)
            for group, g in self.params.gains.items()
            for f in GAIN_FIELDS
        }
        for p in params:
            if p.name in self._gain_names:
                if not isinstance(p.value, int | float) or isinstance(p.value, bool):
                    raise ValueError(f"'{p.name}' must be a number, got {p.value!r}")
                flat[p.name] = p.value
        return self._gains.build(flat)

    def _validate_gains(self, params) -> SetParametersResult:
        if not any(p.name in self._gain_names for p in params):
            return SetParametersResult(successful=True)
        try:
            self._changed_gains(params)
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply_gains(self, params) -> None:
        if not any(p.name in self._gain_names for p in params):
            return
        self.params = dataclasses.replace(self.params, gains=self._changed_gains(params))
        self.controller.pid.set_config(
            self.params.pid_config(
                self.joints, self.group_of, self.controller.pid.config.effort_limit
            )
        )
        self.get_logger().info("gains changed: " + ", ".join(f"{p.name}={p.value}" for p in params))
        if self.drive_interface:
            self.publish_drive_gains()

    def publish_drive_gains(self) -> None:
        """The drives' loop: stiffness = kp, damping = kd, the effort limits (transient local:
        a drive that starts later gets it)."""
        kp, kd, limit = self.controller.pid.drive_gains()
        msg = JointState(
            name=list(self.joints),
            position=kp.tolist(),
            velocity=kd.tolist(),
            effort=limit.tolist(),
        )
        msg.header.stamp = self.get_clock().now().to_msg()
        self._gains_pub.publish(msg)

    # --- callbacks ----------------------------------------------------------------------------
    def _on_joint_state(self, msg: JointState) -> None:
        state = self._select(msg.name, msg.position, msg.velocity)
        if isinstance(state, str):
            self.controller.counters.rejected_states += 1
            self.get_logger().warning(
                f"joint state rejected ({self.counters.rejected_states} so far): {state}",
                throttle_duration_sec=LOG_THROTTLE_S,
            )
            return
        now = self.get_clock().now().nanoseconds * 1e-9
        t = stamp_seconds(msg.header.stamp) or now
        verdict = self._timeline.observe(t)
        if verdict.ignored:
            self.controller.counters.old_states += 1
            self.get_logger().warning(
                f"joint state ignored ({self.counters.old_states} so far): stamped {t:.3f} s, "
                f"the newest {self._timeline.newest:.3f} s (late, or another clock's)",
                throttle_duration_sec=LOG_THROTTLE_S,
            )
            return
        self._last_state_steady = time.monotonic()
        if self.stale:
            self.stale = False
            self.get_logger().info("joint states resumed: holding the last measured position")
        started = time.perf_counter()
        first = not self.controller.has_state
        lag = self._lag(now, t)
        if not first:
            self.before_update(t, state)
        now = None if lag is None else t + lag
        if self.drive_interface:
            sp = self.controller.update_drive(
                t, state.positions, state.velocities, state.all_positions, now=now
            )
            command = JointState(
                name=list(self.joints),
                position=sp.position.tolist(),
                velocity=sp.velocity.tolist(),
                effort=sp.effort.tolist(),
            )
        else:
            efforts = self.controller.update(
                t, state.positions, state.velocities, state.all_positions, now=now
            )
            command = JointState(name=list(self.joints), effort=efforts.tolist())
        if first:
            self._on_first_state(state)
        command.header.stamp = msg.header.stamp  # the state this answers
        self._command_pub.publish(command)
        self.published_commands += 1
        self._track_goal(t, state)
        self._publish_controller_state(msg.header.stamp, t, state, command)
        self.timing.add(t, lag, time.perf_counter() - started)
        self.after_command(t, state, msg.header.stamp)

    def _lag(self, now: float, stamp: float) -> float | None:
        """How old the state is by this node's clock; None when the two clocks do not share a
        time base (a simulator on sim time, this node on system time, or the reverse)."""
        lag = now - stamp
        if abs(lag) <= CLOCKS_AGREE_S:
            return max(lag, 0.0)
        if not self._clock_mismatch_warned:
            self._clock_mismatch_warned = True
            self.get_logger().warning(
                f"joint-state stamps are {lag:.1f} s from this node's clock: the loop delay "
                "cannot be measured (run every node on the simulator's time, use_sim_time, or "
                "none); the gains stay the tuned ones"
            )
        return None

    def _on_first_state(self, state: MeasuredState) -> None:
        if self.params.initial_pose != "stand":
            return
        pose = standing_joint_positions()
        target = [pose[j] for j in self.joints]
        self.controller.set_trajectory(self.joints, [self.params.initial_pose_duration], [target])
        self.get_logger().info(
            f"ramping to the standing pose over {self.params.initial_pose_duration:.1f} s"
        )

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        self.apply_trajectory(msg)

    def apply_trajectory(self, msg: JointTrajectory) -> str | None:
        """A trajectory from the topic or a FollowJointTrajectory goal: the rejection reason
        (logged) or None."""
        start = stamp_seconds(msg.header.stamp)
        elsewhere = sorted(set(msg.joint_names) & set(self.reserved_joints))
        if elsewhere:
            self.counters.rejected_trajectories += 1
            reason = ", ".join(
                f"{j} is commanded through {self.reserved_joints[j]}" for j in elsewhere
            )
            self.get_logger().warning(
                f"trajectory rejected ({self.counters.rejected_trajectories} so far): {reason}"
            )
            return reason
        reason = self.controller.set_trajectory(
            list(msg.joint_names),
            [stamp_seconds(p.time_from_start) for p in msg.points],
            [list(p.positions) for p in msg.points],
            start_time=start if start > 0.0 else None,
            velocities=[list(p.velocities) for p in msg.points],
        )
        if reason is not None:
            self.get_logger().warning(
                f"trajectory rejected ({self.counters.rejected_trajectories} so far): {reason}"
            )
            return reason
        self.get_logger().info(
            f"trajectory accepted: {len(msg.points)} points for {len(msg.joint_names)} joints, "
            f"{stamp_seconds(msg.points[-1].time_from_start):.2f} s"
        )
        return None

    def _track_goal(self, t: float, state) -> None:
        """The newest FollowJointTrajectory goal at this state (joint_control.goals): its
        tolerances checked; one that ended on a violation holds its joints."""
        goal = self.goal
        if goal is None:
            return
        ctl = self.controller
        outcome = goal.update(t, ctl.reference, state.positions, ctl.clock.last_velocities)
        if outcome is None:
            return
        self.goal = None
        if outcome.hold:
            self.controller.hold_joints(goal.plan.indices)
            self.get_logger().warning(
                f"FollowJointTrajectory goal aborted ({outcome.code.name}): {outcome.text}; "
                "holding its joints where they were measured"
            )

    def _publish_controller_state(self, stamp, t: float, state, command: JointState) -> None:
        ctl = self.controller
        if self._state_ticks is None or ctl.q_ref is None or not self._state_ticks.due(t):
            return
        # a position-only state's velocities are the controller's estimate
        q, qd = np.asarray(state.positions), ctl.clock.last_velocities
        parts = {
            "reference": (ctl.q_ref, ctl.qd_ref),
            "feedback": (q, qd),
            "error": (ctl.q_ref - q, ctl.qd_ref - qd),
        }
        for part, (pos, vel) in parts.items():
            m = JointState(
                name=list(self.joints),
                position=[float(v) for v in pos],
                velocity=[float(v) for v in vel],
            )
            m.header.stamp = stamp
            self._state_pubs[part].publish(m)
        if self._jtc_state_pub is None:
            return
        msg = self._jtc_state_pub.msg_type(joint_names=list(self.joints))
        msg.header.stamp = stamp
        points = (msg.reference, msg.feedback, msg.error)
        for point, (pos, vel) in zip(points, parts.values(), strict=True):
            point.positions, point.velocities = pos.tolist(), vel.tolist()
        # the command: the drive's set-points and feed-forward, or the efforts
        msg.output.positions, msg.output.velocities = command.position, command.velocity
        msg.output.effort = command.effort
        msg.speed_scaling_factor = 1.0
        self._jtc_state_pub.publish(msg)

    def _on_estop(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        if request.data:
            self.controller.engage_estop()
            self.on_hold("estop")
            self.get_logger().warning("e-stop engaged: holding position, feed-forward off")
        else:
            self.controller.release_estop()
            self.get_logger().info("e-stop released: holding position")
        response.success = True
        response.message = f"{self.get_name()}: e-stop {'engaged' if request.data else 'released'}"
        return response

    def _publish_diagnostics(self) -> None:
        c, ctl = self.counters, self.controller
        values = {
            "published_commands": self.published_commands,
            "rejected_states": c.rejected_states,
            "rejected_trajectories": c.rejected_trajectories,
            "rejected_gripper_commands": c.rejected_gripper_commands,
            "stale_events": c.stale_events,
            "time_resets": c.time_resets,
            "old_states": c.old_states,
            "fault_holds": c.fault_holds,
            "clamped_trajectory_points": c.clamped_trajectory_points,
            "estop": ctl.estop_engaged,
            "trajectory_active": ctl.trajectory_active,
            "delay_estimate_ms": f"{1e3 * ctl.delay.estimate:.1f}",
            "gain_scale_p": f"{ctl.delay.factors()[0]:.2f}",
            **self.timing.values(),
            **self.extra_diagnostics(),
        }
        level, message = DiagnosticStatus.OK, f"{self.published_commands} commands"
        if self.stale:
            level, message = DiagnosticStatus.WARN, "no usable /joint_states: holding"
        elif ctl.estop_engaged:
            level, message = DiagnosticStatus.WARN, "e-stop engaged: holding"
        elif not ctl.has_state:
            level, message = DiagnosticStatus.WARN, "waiting for /joint_states"
        self.report(
            f"{self.get_name()}: joint controller",
            message,
            values,
            self.get_clock().now().to_msg(),
            level=level,
        )

    def _check_stale(self) -> None:
        last = self._last_state_steady
        if self.stale or last is None:
            return
        if time.monotonic() - last > self.params.state_timeout:
            self.stale = True
            self.controller.on_stale()
            self.on_hold("stale")
            self.get_logger().warning(
                f"no usable /joint_states for {self.params.state_timeout:.3f} s "
                f"(stale event {self.counters.stale_events}): trajectory aborted, holding the "
                "last measured position"
            )
