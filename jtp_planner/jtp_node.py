"""jtp_node: the Joint Trajectory Planner (paper section 3.3, Algorithm 1) on ROS topics.

Wiring only: `jtp_planner.planner.JointTrajectoryPlanner` decides everything. Subscribes
/gdc/grasp_pose (G_r in arm_base_link) and /joint_states; every ``1 / update_rate_hz`` of
joint-state time (their stamps: sim time in simulation) advances the plan; publishes the arm and
leg trajectories, the
gripper command, /jtp/visibility (eq. 16 angle, rad) and /jtp/phase (on change; transient local
so late subscribers get the current phase). A managed node: it plans only while active
(``ManagedNode``; grasp_launch or the launch file configures and activates it).

Clearing bags (issue 33, ``jtp_planner.clearing``): gdc/detections and odom feed the bag
memory; jtp/clear/start picks the bags one by one by its choice and tells gdc which one
(gdc/selection), each lifted bag carried to the drop box and placed; jtp/clear/abort holds the
robot, jtp/clear/status says where it stands.
"""

from __future__ import annotations

import math
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PointStamped, PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Header, String
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from vision_msgs.msg import Detection3DArray
from visualization_msgs.msg import Marker, MarkerArray

from jtp_planner.clearing import Clearing, ClearingState, Decision
from jtp_planner.obstacles import ObstacleAvoidance, ObstacleMemory
from jtp_planner.phases.placing import BASE_MOVING_PHASES
from jtp_planner.planner import JointTrajectoryPlanner
from jtp_planner.planner_config import JtpNodeConfig
from jtp_planner.planner_output import JointTrajectory as PlannedTrajectory
from jtp_planner.planner_output import PlannerOutput
from jtp_planner.visuals import PlanVisuals
from quadruped_grasp import names
from quadruped_grasp.camera import camera_fovy_deg
from quadruped_grasp.names import DEFAULT_TARGET_TYPE
from quadruped_grasp.robot_model import gripper_travel_for_opening
from quadruped_grasp.ros.entry import spin_node
from quadruped_grasp.ros.managed_node import ManagedNode
from quadruped_grasp.ros.params import declare_config
from quadruped_grasp.ros.qos import LATCHED, MARKERS, RELIABLE
from quadruped_grasp.ros.stamps import duration_msg, stamp_seconds, time_msg
from quadruped_grasp.timeline import TickClock
from quadruped_grasp.wire import Phase, PlannerEvent, RejectionKind

ESTOP_ANSWER_TIMEOUT_S = 1.0  # steady s: a controller's e-stop answer this late is asked again
# clearing status values that change every tick: sent with the others, never a reason to send
VOLATILE_STATUS = ("approach_ticks", "approach_in_view")


def trajectory_msg(traj: PlannedTrajectory) -> JointTrajectory:
    """trajectory_msgs/JointTrajectory with header.stamp = the plan's start time."""
    msg = JointTrajectory()
    msg.header.stamp = time_msg(traj.start_time)
    msg.joint_names = list(traj.joint_names)
    for t, q in zip(traj.times_from_start, traj.positions, strict=True):
        msg.points.append(
            JointTrajectoryPoint(
                positions=[float(v) for v in q], time_from_start=duration_msg(float(t))
            )
        )
    return msg


class JtpNode(ManagedNode):
    """A managed node (``quadruped_grasp.ros.managed_node``): the graph's e-stop and
    /diagnostics in every state; configure builds the planner (kinematics, robot model) and
    the outputs; activate subscribes to the inputs; deactivate holds the arm where it is."""

    def __init__(self, **kwargs) -> None:
        super().__init__(names.JTP_NODE, **kwargs)
        self.node_config = declare_config(self, JtpNodeConfig)
        self.planner: JointTrajectoryPlanner | None = None  # configured
        # The graph's e-stop, in every state: jtp stops planning and calls each controller's
        # own e-stop
        self.estop_engaged = False
        self.estop_confirmed: dict[str, bool | None] = {}  # controller -> its answer (None: due)
        self._estop_clients = {
            c: self.create_client(SetBool, names.controller_estop(c)) for c in names.CONTROLLERS
        }
        self.create_service(SetBool, names.ESTOP, self._on_estop)
        # An answer that never comes (DDS can lose a service response, e.g. to a reply reader
        # not matched yet) is asked for again: SetBool is idempotent
        self._estop_sent: dict[str, float] = {}  # controller -> steady time of the last call
        self.estop_resends = 0
        self.create_timer(
            ESTOP_ANSWER_TIMEOUT_S / 2,
            self._resend_estop,
            clock=RosClock(clock_type=ClockType.STEADY_TIME),
        )
        self.create_timer(
            1.0, self._publish_diagnostics, clock=RosClock(clock_type=ClockType.STEADY_TIME)
        )
        self.auto_start = self.node_config.auto_start
        self.get_logger().info("jtp unconfigured: waiting for configure (lifecycle)")

    # --- lifecycle -------------------------------------------------------------------------
    def load(self) -> str | None:
        config = self.node_config.planner
        self.planner = JointTrajectoryPlanner(config)
        pub = self.create_lifecycle_publisher
        self.arm_pub = pub(JointTrajectory, names.ARM_TRAJECTORY, RELIABLE)
        self.leg_pub = pub(JointTrajectory, names.LEG_TRAJECTORY, RELIABLE)
        # The jaw as a stamped gripper trajectory (not /gripper/command): it takes effect at the
        # state after the one it answers, however fast it reaches the arm controller.
        self.gripper_pub = pub(JointTrajectory, names.GRIPPER_TRAJECTORY, RELIABLE)
        self.visibility_pub = pub(Float64, names.JTP_VISIBILITY, RELIABLE)
        self.phase_pub = pub(String, names.JTP_PHASE, LATCHED)
        self.phase_event_pub = pub(Header, names.JTP_PHASE_EVENT, LATCHED)
        # RViz (in base_link): the planned EE path, the target, d_min and the camera frustum
        self.visuals = PlanVisuals(
            self.planner.kin, camera_fovy_deg(), config.plan.visibility.image_aspect
        )
        self.path_pub = pub(Path, names.JTP_PLANNED_PATH, MARKERS)
        self.markers_pub = pub(MarkerArray, names.JTP_MARKERS, MARKERS)
        self._target_arm: np.ndarray | None = None  # the newest finite G_r received
        # A grasp as a request: start, cancel, reset (std_srvs/Trigger; no custom actions on
        # the PyPI graph) and its result, latched: succeeded, failed: why, canceled
        self.armed = False  # poses are planned on only while armed (auto_start: once active)
        self.result_pub = pub(String, names.JTP_RESULT, LATCHED)
        self.create_configured_service(Trigger, names.JTP_START, self._on_start)
        self.create_configured_service(Trigger, names.JTP_CANCEL, self._on_cancel)
        self.create_configured_service(Trigger, names.JTP_RESET, self._on_reset)
        self._handling = time_msg(0.0)  # the stamp of the message being handled
        stamped = self.node_config.cmd_vel_stamped
        self.cmd_vel_pub = pub(TwistStamped if stamped else Twist, names.CMD_VEL, RELIABLE)
        self._walk_commanded = False
        # clearing bags: the memory, the choice sent to gdc, start / abort / status
        targets = self.node_config.targets
        self.clearing = Clearing(
            targets,
            config.walk,
            clearing=self.node_config.clearing,
            obstacles=ObstacleMemory(self.node_config.obstacles, targets),
        )
        # the walks kept off what is not a bag (jtp_planner.obstacles); gdc's target type is
        # the bags' class, every other class an obstacle
        self.avoidance = ObstacleAvoidance(self.node_config.obstacles)
        self.bag_class = DEFAULT_TARGET_TYPE
        self.selection_pub = pub(PointStamped, names.GDC_SELECTION, RELIABLE)
        self.drop_box_hint_pub = pub(PoseStamped, names.GDC_DROP_BOX_HINT, RELIABLE)
        self._hint_sent: float | None = None  # joint-state time of the last hint (None: clear)
        self.clear_status_pub = pub(DiagnosticStatus, names.JTP_CLEAR_STATUS, LATCHED)
        self.create_configured_service(Trigger, names.JTP_CLEAR_START, self._on_clear_start)
        self.create_configured_service(Trigger, names.JTP_CLEAR_ABORT, self._on_clear_abort)
        self._selection_sent = -float("inf")  # joint-state time of the last gdc/selection
        self._state_stamp = float("nan")  # the newest valid joint state's time
        self._selected = False  # gdc was sent a bag (a clear is sent when there is none)
        self._last_status: dict[str, str] | None = None
        # Algorithm 1's ticks follow the joint-state stamps (sim time in simulation, the
        # robot's clock on hardware): no timer, so the plan depends on the states it saw, not on
        # when a timer happened to fire.
        self.ticks = TickClock(1.0 / self.node_config.update_rate_hz)
        self.ack_pub = (
            pub(Header, names.LOCKSTEP_ACK, RELIABLE) if self.node_config.lockstep_ack else None
        )
        self._last_phase: str | None = None
        self._result_sent = False
        self._last_event: PlannerEvent | None = None
        self._last_failure: PlannerEvent | RejectionKind | None = None
        self.last_rejection = ""  # the reason of the last rejected grasp pose (also logged)
        self.get_logger().info(
            f"jtp configured: FOV {config.plan.visibility.resolved_fov_deg:.1f} deg "
            f"({config.plan.visibility.fov_kind.value}), d_min {config.plan.d_min:.2f} m, "
            f"{config.plan.policy.alpha} waypoints, replan every "
            f"{config.plan.policy.waypoints_before_replan}"
        )
        return None

    def start(self) -> None:
        self.armed = self.auto_start
        self._connected = False
        self._state_sub = self.subscribe(
            JointState, names.JOINT_STATES, self._on_joint_state, RELIABLE
        )
        self._pose_sub = self.subscribe(
            PoseStamped, names.GDC_GRASP_POSE, self._on_grasp_pose, RELIABLE
        )
        # walking to a far target (issue 18): gdc's target points in, base velocity out
        self.subscribe(PointStamped, names.GDC_TARGET_POINT, self._on_target_point, RELIABLE)
        # the bag memory (issue 33): every bag gdc saw, placed in odom
        self.subscribe(Detection3DArray, names.GDC_DETECTIONS, self._on_detections, RELIABLE)
        self.subscribe(String, names.GDC_TARGET_TYPE, self._on_target_type, RELIABLE)
        self.subscribe(Odometry, names.ODOM, self._on_odom, RELIABLE)
        self._last_phase = None  # the phase once more, for who joined while jtp was inactive
        self._publish_phase(self.planner.phase)
        self.get_logger().info("jtp active: planning on grasp poses")

    def stop(self) -> None:
        """Deactivate: the arm held where it is, no walking, a running grasp canceled, the
        planner idle. Callbacks and transitions run one at a time on the node's executor, so
        a plan (arm, legs, jaw) is always out whole before this."""
        running = self._grasp_running()
        self._stop_motion()
        if running:
            self._publish_result("canceled")
        self.armed = False
        self.get_logger().info("jtp inactive: the arm holds, no planning")

    def release(self) -> None:
        self.planner = None

    # --- callbacks -----------------------------------------------------------------------
    def _on_joint_state(self, msg: JointState) -> None:
        self._handle_state(msg)
        if self._wired():  # after all this state led to is out
            self._ack(msg.header.stamp)

    def _ack(self, stamp, suffix: str = "") -> None:
        """Lockstep: this node handled the state (or, with a suffix, the pose or target
        point) of ``stamp`` and published what it led to."""
        if self.ack_pub is not None:
            self.ack_pub.publish(Header(stamp=stamp, frame_id=self.get_name() + suffix))

    def _wired(self) -> bool:
        """In lockstep time starts with jtp's first ack: not before gdc's poses reach it and its
        trajectories reach both controllers (a plan sent before would be lost)."""
        if not self._connected:
            self._connected = (
                self._pose_sub.get_publisher_count() > 0
                and self.arm_pub.get_subscription_count() > 0
                and self.leg_pub.get_subscription_count() > 0
                and self.gripper_pub.get_subscription_count() > 0
            )
        return self._connected

    def _handle_state(self, msg: JointState) -> None:
        self._handling = msg.header.stamp
        self.planner.scan_allowed = self.armed  # no scan while no grasp is requested
        stamp = stamp_seconds(msg.header.stamp)
        out = self.planner.on_joint_state(msg.name, msg.position, stamp, msg.velocity)
        if out is not None:
            self._emit(out)
            if out.event is PlannerEvent.STATE_REJECTED:
                return
            if out.event is PlannerEvent.RESET:
                self.ticks = TickClock(self.ticks.period)
        self.clearing.camera.add_joints(stamp, msg.name, msg.position)  # validated above
        self._state_stamp = stamp  # the clearing status's time
        self.planner.on_joint_efforts(msg.name, msg.position, msg.effort, stamp)
        for decision in self.clearing.apply_due(stamp):  # the detections before this state
            self._apply(decision)
        if self.ticks.due(stamp) and not self.estop_engaged:
            self.planner.place_in(self.clearing.drop_box())
            decision = self.clearing.tick(stamp)  # a search that found nothing ends, ...
            if decision.stop or decision.grasp:
                self._apply(decision)
            self._emit(self.planner.update(stamp))
            search = self.clearing.search_velocity()
            if search is not None and self.planner.phase is Phase.IDLE:
                self._publish_cmd_vel(search)  # turning in place, the camera looking
            fov = self.node_config.planner.plan.visibility.resolved_fov_deg
            self.clearing.count_view(
                self.planner.phase, self.planner.visibility_angle(), np.radians(fov) / 2
            )
            self._send_selection(stamp)
            self._send_drop_box_hint(stamp)
            self._publish_clear_status()  # sent when it changed (the phase, the bag's mass)
            theta = self.planner.joints.arm  # this state's, validated by the planner
            if self.markers_pub.get_subscription_count() > 0 and theta is not None:
                self.markers_pub.publish(self._markers(theta, msg.header.stamp))

    def _on_grasp_pose(self, msg: PoseStamped) -> None:
        p, o = msg.pose.position, msg.pose.orientation
        self._handling = msg.header.stamp
        stamp = stamp_seconds(msg.header.stamp) or self._now()
        off = self._off_target(msg.header.frame_id, (p.x, p.y, p.z))
        if self.estop_engaged or not self.armed:  # the pose is not planned on: counted, said
            self._log(self.planner.ignore_input("grasp pose", self._not_planning()))
        elif off is not None:
            self._log(self.planner.ignore_input("grasp pose", off))
        else:
            self._report(msg.header.frame_id, (p.x, p.y, p.z), stamp)
            out = self.planner.on_grasp_pose(
                (p.x, p.y, p.z), (o.x, o.y, o.z, o.w), stamp, msg.header.frame_id
            )
            self._emit(out)
        if all(np.isfinite(v) for v in (p.x, p.y, p.z)):
            self._target_arm = np.array([p.x, p.y, p.z])
        self._ack(msg.header.stamp, names.POSE_ACK_SUFFIX)  # the plan it led to is out

    def _on_target_point(self, msg: PointStamped) -> None:
        self._handling = msg.header.stamp
        stamp = stamp_seconds(msg.header.stamp) or self._now()
        p = msg.point
        off = self._off_target(msg.header.frame_id, (p.x, p.y, p.z))
        if self.estop_engaged or not self.armed:
            self._log(self.planner.ignore_input("target point", self._not_planning()))
        elif off is not None:
            self._log(self.planner.ignore_input("target point", off))
        else:
            self._report(msg.header.frame_id, (p.x, p.y, p.z), stamp)
            out = self.planner.on_target_point((p.x, p.y, p.z), stamp, msg.header.frame_id)
            if out is not None:
                self._emit(out)
        self._ack(msg.header.stamp, names.TARGET_ACK_SUFFIX)  # what it led to is out

    def _report(self, frame_id: str, point, stamp: float) -> None:
        """A gated pose or point of the chosen bag in arm_base_link, not stamped after the joint
        state (another clock's stamp would hold the look off): gdc sees the bag."""
        known = self.planner.joints.stamp + self.planner.config.target.stamp_tolerance
        if frame_id != names.ARM_BASE_FRAME or not all(np.isfinite(v) for v in point):
            return
        if np.isfinite(known) and stamp <= known:
            self.clearing.report(stamp)

    def _off_target(self, frame_id: str, point) -> str | None:
        """Why a pose or point from gdc is not the chosen bag's (clearing), or None; one in
        another frame is left to the planner's frame check."""
        if frame_id != names.ARM_BASE_FRAME:
            return None
        return self.clearing.off_target(np.asarray(point, dtype=float))

    def _on_odom(self, msg: Odometry) -> None:
        p, o = msg.pose.pose.position, msg.pose.pose.orientation
        self.clearing.camera.add_odom(
            stamp_seconds(msg.header.stamp), (p.x, p.y, p.z), (o.x, o.y, o.z, o.w)
        )

    def _on_detections(self, msg: Detection3DArray) -> None:
        """gdc's objects of a frame: of its target type the bags, the drop box's fit, and
        every other class an obstacle (point and extents)."""
        points, boxes, others = [], [], []
        for det in msg.detections:
            if det.results:
                pose = det.results[0].pose.pose
                q, o = pose.position, pose.orientation
                kind = det.results[0].hypothesis.class_id
                if kind == names.DROP_BOX_CLASS:
                    boxes.append(((q.x, q.y, q.z), (o.x, o.y, o.z, o.w)))
                elif kind == self.bag_class:
                    points.append((q.x, q.y, q.z))
                else:
                    others.append(((q.x, q.y, q.z), (det.bbox.size.x, det.bbox.size.y)))
        stamp = stamp_seconds(msg.header.stamp)
        self.clearing.queue_detections(stamp, msg.header.frame_id, points, boxes, others)
        self._ack(msg.header.stamp, names.DETECTIONS_ACK_SUFFIX)  # received: placed at a state

    def _on_target_type(self, msg: String) -> None:
        """gdc's target type (gdc/target_type, as gdc takes it): the class of the bags."""
        kind = msg.data.strip()
        if kind and kind != self.bag_class:
            self.get_logger().info(f"bags are now gdc's '{kind}' (were '{self.bag_class}')")
            self.bag_class = kind

    def _on_clear_start(self, request: Trigger.Request, response: Trigger.Response):
        """The next pick by the bag memory's choice (``jtp_planner.clearing``)."""
        if self._refused_inactive(response):
            return response
        if self.estop_engaged:
            response.success, response.message = False, "e-stop engaged"
            return response
        clearing = (ClearingState.PICKING, ClearingState.CARRYING)
        if self.clearing.state not in clearing and self._grasp_running():
            response.success = False
            response.message = f"a grasp is running ({self.planner.phase.value}): abort it"
            return response
        decision = self.clearing.start(self.planner.joints.stamp)
        self._apply(decision)
        searching = self.clearing.state is ClearingState.SEARCHING
        response.success, response.message = decision.grasp or searching, decision.message
        return response

    def _on_clear_abort(self, request: Trigger.Request, response: Trigger.Response):
        """The pick under way stopped where the robot is (the cancel path: the arm held, no
        walking, the planner idle) and no new grasp until the next start."""
        if self._refused_inactive(response):
            return response
        decision = self.clearing.abort()
        self._apply(decision)
        response.success, response.message = decision.stop, decision.message
        return response

    def _apply(self, decision: Decision) -> None:
        """Carry out what the clearing task decided: a (new) grasp armed on the chosen bag, or
        the robot stopped and held, the planner not armed until the next start."""
        if decision.message:
            self.get_logger().info(f"clearing: {decision.message}")
        if decision.stop:
            if self._grasp_running():
                self._stop_motion()
                self._publish_result("canceled")
            self.armed = False
        if decision.grasp:
            if self.planner.phase is not Phase.IDLE:
                self._to_idle()
            self.armed, self._result_sent = True, False
        if decision.stop or decision.grasp:
            self._send_selection(self.planner.joints.stamp, now=True)
        self._publish_clear_status()

    def _send_selection(self, stamp: float, now: bool = False) -> None:
        """gdc/selection: the chosen bag in arm_base_link as the robot stands now, every
        ``selection_period`` of joint-state time (the robot moves under it); once an empty
        frame_id (the selection cleared) when none is chosen any more."""
        point = self.clearing.selection()
        if point is None and not self._selected:
            return
        if not now and stamp - self._selection_sent < self.node_config.targets.selection_period:
            return
        self._look(stamp)
        msg = PointStamped()
        msg.header.stamp = time_msg(stamp if np.isfinite(stamp) else 0.0)
        if point is not None:
            msg.header.frame_id = names.ARM_BASE_FRAME
            msg.point.x, msg.point.y, msg.point.z = (float(v) for v in point)
        self.selection_pub.publish(msg)
        self._selection_sent, self._selected = stamp, point is not None
        self._publish_clear_status()

    def _send_drop_box_hint(self, stamp: float) -> None:
        """gdc/drop_box_hint while a bag is placed (the box in the wrist camera's view): the
        box where jtp expects it, every ``selection_period``; once cleared after."""
        hint = self.clearing.drop_box_hint() if self.planner.phase is Phase.PLACE else None
        if hint is None and self._hint_sent is None:
            return
        period = self.node_config.targets.selection_period
        if hint is not None and self._hint_sent is not None and stamp - self._hint_sent < period:
            return
        msg = PoseStamped()
        msg.header.stamp = time_msg(stamp if np.isfinite(stamp) else 0.0)
        if hint is not None:
            (x, y, z), yaw = hint
            msg.header.frame_id = names.ARM_BASE_FRAME
            msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (
                float(x),
                float(y),
                float(z),
            )
            msg.pose.orientation.z, msg.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        self.drop_box_hint_pub.publish(msg)
        self._hint_sent = stamp if hint is not None else None

    def _look(self, stamp: float) -> None:
        """The chosen bag unseen for a while (after a place, behind the robot): its remembered
        place is the walk's target, so the robot turns and walks to see it again."""
        point = self.clearing.look_at(stamp)
        if point is not None and self.armed and self.planner.phase in (Phase.IDLE, Phase.WALK):
            # near but outside the view: walk (turn to it, gazing), or nothing would move the
            # camera (a real-time clear run stood 900 s so)
            force = self.planner.phase is Phase.IDLE and self.clearing.out_of_view(stamp)
            out = self.planner.on_target_point(point, stamp, force=force)
            if out is not None:
                self._emit(out)

    def _publish_clear_status(self) -> None:
        """On a change (not of the view counts alone), stamped with the joint-state time."""
        values = self.clearing.status(self.planner.phase, self.planner.carry.mass)
        values["walks_steered"] = str(self.avoidance.steered)
        values["walks_held"] = str(self.avoidance.stopped)
        values["walks_let_through"] = str(self.avoidance.let_through)
        changed = {k: v for k, v in values.items() if k not in VOLATILE_STATUS}
        if changed == self._last_status:
            return
        self._last_status = changed
        stamp = self._state_stamp  # the planner's own forgets its joints on a reset
        values["stamp"] = f"{stamp if np.isfinite(stamp) else 0.0:.6f}"
        level = DiagnosticStatus.WARN if values["state"] == "aborted" else DiagnosticStatus.OK
        self.clear_status_pub.publish(
            DiagnosticStatus(
                level=level,
                name=f"{names.JTP_NODE}: clearing",
                message=f"{values['state']}: {values['bags_left']} bags left ({values['mode']})",
                hardware_id=names.ROBOT_HARDWARE_ID,
                values=[KeyValue(key=k, value=v) for k, v in values.items()],
            )
        )

    def _not_planning(self) -> str:
        return "e-stop engaged" if self.estop_engaged else "no grasp requested (jtp/start)"

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_estop(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        """Engage: no more trajectories from jtp, the planner back to idle, and each
        controller's ``<controller>/estop`` called (their answers arrive later: diagnostics
        show them). Release: the controllers' released, jtp waits for a new grasp pose."""
        engage = bool(request.data)
        self.estop_engaged = engage
        if self.planner is not None:
            self._to_idle()
        if engage and self.clearing.state is ClearingState.SEARCHING:
            self._apply(self.clearing.abort())  # a release must not start the base turning
        missing = [c for c, cl in self._estop_clients.items() if not cl.service_is_ready()]
        self.estop_confirmed = {}
        for controller in self._estop_clients:
            if controller not in missing:
                self._call_estop(controller)
        verb = "engaged" if engage else "released"
        text = f"graph e-stop {verb}: planner idle, requested from {sorted(self.estop_confirmed)}"
        text += f"; NOT reachable: {missing}" if missing else ""
        if engage:  # one call site per severity: rclpy refuses a site that changes it
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)
        response.success = not missing
        response.message = (
            f"e-stop {verb}: jtp idle; requested from "
            + ", ".join(sorted(self.estop_confirmed))
            + (f"; not reachable: {', '.join(missing)}" if missing else "")
        )
        return response

    def _on_start(self, request: Trigger.Request, response: Trigger.Response):
        """A grasp of the target gdc reports: from idle, done or failed (a new grasp); refused
        during one, under e-stop or while inactive."""
        if self._refused_inactive(response):
            return response
        if self.estop_engaged:
            response.success, response.message = False, "e-stop engaged"
            return response
        phase = self.planner.phase
        if self.armed and self._grasp_running():
            response.success, response.message = False, f"a grasp is running ({phase.value})"
            return response
        if phase is not Phase.IDLE:
            self._to_idle()
        self.armed = True
        self._result_sent = False
        response.success, response.message = True, "grasp started: planning on the next pose"
        return response

    def _on_cancel(self, request: Trigger.Request, response: Trigger.Response):
        """Stop the grasp where the arm is: a hold trajectory to the measured arm joints, the
        planner idle, result ``canceled``."""
        if self._refused_inactive(response):
            return response
        phase = self.planner.phase
        if not self._grasp_running():
            response.success, response.message = False, f"no grasp running ({phase.value})"
            return response
        self._hold_arm()
        self.armed = self.auto_start
        self._to_idle()
        self._publish_result("canceled")
        response.success, response.message = True, f"canceled in {phase.value}: holding"
        return response

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response):
        """Back to idle after a grasp (done or failed), ready for the next start."""
        if self._refused_inactive(response):
            return response
        phase = self.planner.phase
        if self._grasp_running():
            response.success, response.message = (
                False,
                f"a grasp is running ({phase.value}): cancel it",
            )
            return response
        self.armed = self.auto_start
        self._result_sent = False
        self._to_idle()
        response.success, response.message = True, "idle"
        return response

    def _refused_inactive(self, response: Trigger.Response) -> bool:
        """A grasp request while inactive is refused, as nav2's inactive action servers refuse
        goals."""
        if self.is_active:
            return False
        response.success = False
        response.message = f"jtp is {self.lifecycle_state}: activate it first (lifecycle)"
        return True

    def _hold_arm(self) -> None:
        """A hold trajectory to the measured arm joints (the arm stops where it is)."""
        theta, stamp = self.planner.joints.arm, self.planner.joints.stamp
        if theta is not None and np.isfinite(stamp) and not self.estop_engaged:
            hold = PlannedTrajectory(
                names.ARM_JOINTS,
                float(stamp),
                np.array([0.05]),
                np.asarray(theta, dtype=float)[None, :],
            )
            self.arm_pub.publish(trajectory_msg(hold))

    def enter_safe_state(self, where: str) -> None:
        """After an unexpected error: the arm held where it is, no walking, the planner idle
        (a new grasp pose, or /jtp/start, begins again)."""
        if self.planner is not None:
            self._stop_motion()

    def _stop_motion(self) -> None:
        """The arm held where it is, no walking, the planner idle."""
        if self._walk_commanded:
            self._publish_cmd_vel(np.zeros(3))
        self._hold_arm()
        self._to_idle()

    def _grasp_running(self) -> bool:
        return self.planner.phase not in (Phase.IDLE, Phase.DONE, Phase.FAILED, Phase.PLACED)

    def _to_idle(self) -> None:
        """The planner back to idle (its plan and episode dropped), the phase published."""
        self.planner.reset()
        self._publish_phase(self.planner.phase)

    def _publish_result(self, text: str) -> None:
        self.result_pub.publish(String(data=text))
        self._result_sent = True

    def _call_estop(self, controller: str) -> None:
        """Ask ``controller`` to engage or release (the graph's state); its answer is due."""
        self.estop_confirmed[controller] = None
        self._estop_sent[controller] = time.monotonic()
        engage = self.estop_engaged
        future = self._estop_clients[controller].call_async(SetBool.Request(data=engage))
        future.add_done_callback(
            self.guard(
                f"{controller} e-stop answer",
                lambda f, c=controller, e=engage: self._estop_answered(c, f, e),
            )
        )

    def _resend_estop(self) -> None:
        now = time.monotonic()
        for controller, answer in list(self.estop_confirmed.items()):
            if answer is None and now - self._estop_sent[controller] > ESTOP_ANSWER_TIMEOUT_S:
                self.estop_resends += 1
                self.get_logger().warning(
                    f"no answer from {names.controller_estop(controller)} in "
                    f"{ESTOP_ANSWER_TIMEOUT_S:g} s: asked again ({self.estop_resends} so far)",
                    throttle_duration_sec=2.0,
                )
                self._call_estop(controller)

    def _estop_answered(self, controller: str, future, engage: bool) -> None:
        if engage != self.estop_engaged:
            return  # the answer to a request the operator has since reversed
        ok = future.exception() is None and future.result() is not None and future.result().success
        self.estop_confirmed[controller] = bool(ok)
        if not ok:
            self.get_logger().error(f"{names.controller_estop(controller)} did not confirm")

    # --- outputs -------------------------------------------------------------------------
    def _emit(self, out: PlannerOutput) -> None:
        if self.estop_engaged:
            return  # e-stop: nothing leaves the planner (it is held idle)
        if out.arm_trajectory is not None:
            self.arm_pub.publish(trajectory_msg(out.arm_trajectory))
            if self.path_pub.get_subscription_count() > 0:
                self.path_pub.publish(self._path(out.arm_trajectory))
        if out.leg_trajectory is not None:
            self.leg_pub.publish(trajectory_msg(out.leg_trajectory))
        if out.gripper_command is not None:
            self.gripper_pub.publish(self._gripper_msg(float(out.gripper_command)))
        if out.visibility is not None and np.isfinite(out.visibility):
            self.visibility_pub.publish(Float64(data=float(out.visibility)))
        if out.base_velocity is not None:
            self._publish_cmd_vel(out.base_velocity)
        elif self._walk_commanded and out.phase not in BASE_MOVING_PHASES:
            self._publish_cmd_vel(np.zeros(3))  # walking ended (a reset, a cancel): stop
        if out.reason:
            self._log(out)
        self._publish_phase(out.phase, out.rejection)

    def _publish_cmd_vel(self, v) -> None:
        """A walking command, kept off the obstacles (``jtp_planner.obstacles``), or a stop."""
        if np.any(np.asarray(v) != 0.0):
            v = self.avoidance.command(
                v,
                self.clearing.camera.robot_pose(),
                self.clearing.obstacles_now(),
                self._state_stamp,
            )
            if self.avoidance.note:  # the first of a run at once, then every 5 s
                self.get_logger().info(self.avoidance.note, throttle_duration_sec=5.0)
        twist = Twist()
        twist.linear.x, twist.linear.y, twist.angular.z = (float(c) for c in v)
        if not self.node_config.cmd_vel_stamped:
            self.cmd_vel_pub.publish(twist)
        else:
            # Stamped with the message this answers; in lockstep the bridge then waits until
            # the leg controller has it (names.CMD_VEL_SENT / CMD_VEL_RECEIVED).
            msg = TwistStamped(twist=twist)
            msg.header.stamp, msg.header.frame_id = self._handling, names.BASE_FRAME
            self.cmd_vel_pub.publish(msg)
            if self.ack_pub is not None:
                self.ack_pub.publish(Header(stamp=self._handling, frame_id=names.CMD_VEL_SENT))
        self._walk_commanded = bool(np.any(np.asarray(v) != 0.0))

    def _path(self, traj: PlannedTrajectory) -> Path:
        msg = Path()
        msg.header.stamp = time_msg(traj.start_time)
        msg.header.frame_id = names.BASE_FRAME
        for t, p in zip(traj.times_from_start, self.visuals.ee_path(traj.positions), strict=True):
            pose = PoseStamped()
            pose.header.stamp = time_msg(traj.start_time + float(t))
            pose.header.frame_id = names.BASE_FRAME
            pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = map(float, p)
            pose.pose.orientation.w = 1.0
            msg.poses.append(pose)
        return msg

    def _markers(self, theta: np.ndarray, stamp) -> MarkerArray:
        """Frustum (line list); target and d_min sphere once a grasp pose came."""
        out = MarkerArray()

        def marker(mid: int, kind: int, rgba) -> Marker:
            m = Marker(ns="jtp", id=mid, type=kind, action=Marker.ADD)
            m.header.stamp, m.header.frame_id = stamp, names.BASE_FRAME
            m.pose.orientation.w = 1.0
            m.color.r, m.color.g, m.color.b, m.color.a = rgba
            out.markers.append(m)
            return m

        frustum = marker(0, Marker.LINE_LIST, (0.2, 0.6, 1.0, 1.0))
        frustum.scale.x = 0.005
        frustum.points = [
            Point(x=float(a), y=float(b), z=float(c))
            for a, b, c in self.visuals.frustum_segments(theta)
        ]
        if self._target_arm is not None:
            x, y, z = map(float, self.visuals.to_base(self._target_arm))
            for mid, diameter, rgba in (
                (1, 0.03, (1.0, 0.2, 0.2, 1.0)),
                (2, 2 * self.planner.config.plan.d_min, (1.0, 0.6, 0.0, 0.2)),
            ):
                m = marker(mid, Marker.SPHERE, rgba)
                m.pose.position.x, m.pose.position.y, m.pose.position.z = x, y, z
                m.scale.x = m.scale.y = m.scale.z = diameter
        return out

    def _gripper_msg(self, opening: float) -> JointTrajectory:
        """The jaw opening (m) as a one-point trajectory of gripper_joint (one finger's
        travel, half the opening), stamped with the newest joint state's time."""
        msg = JointTrajectory(joint_names=[names.GRIPPER_JOINT])
        stamp = self.planner.joints.stamp
        msg.header.stamp = time_msg(stamp if np.isfinite(stamp) else 0.0)
        msg.points.append(
            JointTrajectoryPoint(
                positions=[gripper_travel_for_opening(opening)], time_from_start=duration_msg(0.0)
            )
        )
        return msg

    def _log(self, out: PlannerOutput) -> None:
        """One line per new kind of event, repeats throttled (one call site per filter setting:
        rclpy refuses to change them); the kind comes from the event, never from the prose."""
        log = self.get_logger()
        kind = out.rejection or out.event
        if out.event in (PlannerEvent.FAILED, PlannerEvent.POSE_REJECTED):
            repeated = kind == self._last_failure
            self.last_rejection, self._last_failure = out.reason, kind
            if out.event is PlannerEvent.FAILED:
                if repeated:
                    log.error(f"grasp failed: {out.reason}", throttle_duration_sec=2.0)
                else:
                    log.error(f"grasp failed: {out.reason}")
            elif repeated:
                log.warning(
                    f"grasp pose rejected ({self.planner.stats.rejected_poses} so far): "
                    f"{out.reason}",
                    throttle_duration_sec=2.0,
                )
            else:
                log.warning(f"grasp pose rejected: {out.reason}")
        elif out.event is PlannerEvent.STATE_REJECTED:
            stats = self.planner.stats
            log.warning(
                f"{out.reason} ({stats.rejected_joint_states} rejected, "
                f"{stats.old_joint_states} old so far)",
                throttle_duration_sec=2.0,
            )
        elif out.event is PlannerEvent.RESET:
            self._last_event = out.event
            log.warning(out.reason)
        elif out.event != self._last_event:  # a new kind of event: always
            self._last_event = out.event
            log.info(out.reason)
        else:  # the same again (pose updates, replans): throttled
            log.info(out.reason, throttle_duration_sec=2.0)

    def _publish_phase(self, phase: Phase, rejection: RejectionKind | None = None) -> None:
        if phase.value != self._last_phase:
            self._last_phase = phase.value
            self.phase_pub.publish(String(data=phase.value))
            self.phase_event_pub.publish(Header(stamp=self._handling, frame_id=phase.value))
            if phase is Phase.DONE and not self._result_sent:
                self._publish_result("succeeded")
                self.armed = self.auto_start  # one grasp per request
            elif phase is Phase.FAILED and not self._result_sent:
                self._publish_result(f"failed: {self.last_rejection or 'see the log'}")
            elif phase is Phase.APPROACH:
                self._result_sent = False  # a new grasp (auto_start: a new detection)
            self._apply(self.clearing.on_phase(phase, self.planner.joints.stamp, rejection))

    def _publish_diagnostics(self) -> None:
        estop = {
            "estop": str(self.estop_engaged),
            **{f"estop_{c}": str(v) for c, v in self.estop_confirmed.items()},
            "estop_resends": str(self.estop_resends),
        }
        refused = self.estop_engaged and any(v is False for v in self.estop_confirmed.values())
        if self.planner is None:  # unconfigured: the e-stop only
            level = DiagnosticStatus.ERROR if refused else DiagnosticStatus.WARN
            message = f"{self.lifecycle_state} (lifecycle): not planning"
            values = {"lifecycle_state": self.lifecycle_state, **estop}
            stamp = self.get_clock().now().to_msg()
            self.report(names.JTP_DIAGNOSTIC_STATUS, message, values, stamp, level)
            return
        stats = self.planner.stats
        values = {
            "lifecycle_state": self.lifecycle_state,
            "phase": self.planner.phase.value,
            "plans": str(stats.plans),
            "rejected_poses": str(stats.rejected_poses),
            "ignored_poses": str(stats.ignored_poses),
            "outlier_poses": str(stats.outlier_poses),
            "failures": str(stats.failures),
            "walks": str(stats.walks),
            "walks_arrived": str(stats.walks_arrived),
            "scans": str(stats.scans),
            "leans": str(stats.leans),
            "replan_failures": str(stats.replan_failures),
            "torso_gazes": str(stats.torso_gazes),
            "target_points": str(stats.target_points),
            "rejected_target_points": str(stats.rejected_target_points),
            "rejected_joint_states": str(stats.rejected_joint_states),
            "old_joint_states": str(stats.old_joint_states),
            "time_resets": str(stats.time_resets),
            "last_rejection": self.last_rejection,
            **estop,
        }
        values.update({f"visibility_{k}": str(v) for k, v in vars(stats.visibility).items()})
        # diagnostic_updater's levels: OK working, WARN degraded or holding, ERROR not working
        level, message = DiagnosticStatus.OK, self.planner.phase.value
        if self.estop_engaged:
            level, message = DiagnosticStatus.WARN, "e-stop engaged: planner idle"
            if refused:
                level, message = DiagnosticStatus.ERROR, "e-stop engaged, a controller refused"
        elif not self.is_active:
            level, message = DiagnosticStatus.WARN, "inactive (lifecycle): not planning, arm held"
        elif self.planner.phase is Phase.FAILED:
            level, message = DiagnosticStatus.WARN, f"failed: {self.last_rejection or 'see log'}"
        self.report(
            names.JTP_DIAGNOSTIC_STATUS, message, values, self.get_clock().now().to_msg(), level
        )


def main(args: list[str] | None = None) -> None:
    spin_node(JtpNode, args)


if __name__ == "__main__":
    main()
