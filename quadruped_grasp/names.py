"""One source of truth for node, topic, joint and frame names (README "Topics and services", docs/architecture.md)."""

from __future__ import annotations

# Node names (executable -> node name is in setup.py / the README).
SIM_BRIDGE_NODE = "sim_bridge"
LEG_CONTROLLER_NODE = "leg_controller"
ARM_CONTROLLER_NODE = "arm_controller"
GDC_NODE = "gdc"
JTP_NODE = "jtp"
# The URDF's frames on tf / tf_static (state_publisher; robot_state_publisher's name and role)
ROBOT_STATE_PUBLISHER_NODE = "robot_state_publisher"

# Topics and services: relative, so ``-r __ns:=/robot1`` (grasp_launch --namespace) moves the
# whole graph, as in ros2_control and nav2; a node's own outputs under its name
# (gdc/grasp_pose). Only /clock and /diagnostics are absolute, by ROS convention.
# The wrist camera's topics as realsense-ros 4.x names them with its defaults (camera_namespace
# "camera", camera_name "camera", align_depth.enable): a D435's driver and sim_bridge alike.
CAMERA_PREFIX = "camera/camera"
COLOR_IMAGE = f"{CAMERA_PREFIX}/color/image_raw"
COLOR_CAMERA_INFO = f"{CAMERA_PREFIX}/color/camera_info"
DEPTH_IMAGE = f"{CAMERA_PREFIX}/aligned_depth_to_color/image_raw"
DEPTH_CAMERA_INFO = f"{CAMERA_PREFIX}/aligned_depth_to_color/camera_info"
CAMERA_TOPICS = (COLOR_IMAGE, COLOR_CAMERA_INFO, DEPTH_IMAGE, DEPTH_CAMERA_INFO)
# The names before realsense-ros 4.x (its 3.x and ROS 1 drivers, and bags recorded with them):
# one ``camera/`` less. A remap gives them back (``legacy_camera_remaps``).
LEGACY_CAMERA_PREFIX = "camera"
JOINT_STATES = "joint_states"
CLOCK = "/clock"
GDC_TARGET_TYPE = "gdc/target_type"
# the class gdc grasps until gdc/target_type changes it (jtp: the bags' class)
DEFAULT_TARGET_TYPE = "supply_bag"
GDC_DETECTION = "gdc/detection"
GDC_GRASP_POSE = "gdc/grasp_pose"
# geometry_msgs/PointStamped (arm_base_link): where the target is, for every frame it was seen
# in with depth, also beyond the arm's reach (what jtp walks to; issue 18)
GDC_TARGET_POINT = "gdc/target_point"
# vision_msgs/Detection3DArray (the image's optical frame and stamp): every object of the target
# type a whole-frame search showed, each with its class, score and 3-D position from the depth
# (issue 33); not sent for frames where gdc searched only the window around the tracked target
GDC_DETECTIONS = "gdc/detections"
# geometry_msgs/PointStamped (arm_base_link, as the robot stands at its stamp): the bag the
# planner chose; gdc takes the detection nearest it as the target (an empty frame_id clears it:
# the best-scoring detection again). jtp sends it while it follows its bag memory's choice.
GDC_SELECTION = "gdc/selection"
# jtp -> gdc while it places a bag (geometry_msgs/PoseStamped in arm_base_link: the drop box's
# expected centre on the floor, its x axis; an empty frame_id clears it): gdc fits the box's
# walls to the depth there and reports the box in gdc/detections (class DROP_BOX_CLASS)
GDC_DROP_BOX_HINT = "gdc/drop_box_hint"
DROP_BOX_CLASS = "drop_box"
GDC_GRASP_RECT = "gdc/grasp_rect"
GDC_DEBUG_IMAGE = "gdc/debug_image"
LOCKSTEP_ACK = "lockstep/ack"  # std_msgs/Header: stamp = the state handled, frame_id = the node
POSE_ACK_SUFFIX = ":pose"  # frame_id "<node>:pose": the grasp pose of that stamp was handled
FRAME_DONE_WITH_POSE = "grasp_pose"  # /gdc/frame_done frame_id when a pose was published
# ... when a target point was (gdc sends one or the other per frame): its "<node>:target" ack
FRAME_DONE_WITH_TARGET = "target_point"
# A stamped cmd_vel in lockstep: "jtp:cmd_vel" (one sent, stamped with the state it answers)
# and "leg_controller:cmd_vel" (one received, the same stamp); the bridge steps on only when
# every command sent was received, so the gait starts at the same state whatever DDS's order.
CMD_VEL_SENT = "jtp:cmd_vel"
CMD_VEL_RECEIVED = "leg_controller:cmd_vel"
TARGET_ACK_SUFFIX = ":target"  # frame_id "<node>:target": the target point of that stamp
# appended to the /gdc/frame_done frame_id when gdc/detections went out for the frame too: a
# lockstep bridge then waits for the planner's "<node>:detections" ack of that stamp as well
FRAME_DONE_DETECTIONS = "+detections"
DETECTIONS_ACK_SUFFIX = ":detections"
GDC_FRAME_DONE = "gdc/frame_done"  # std_msgs/Header: stamp of each colour frame gdc finished
ARM_TRAJECTORY = "arm_controller/joint_trajectory"
LEG_TRAJECTORY = "leg_controller/joint_trajectory"
GRIPPER_COMMAND = "gripper/command"
# trajectory_msgs/JointTrajectory naming gripper_joint (one finger's travel, m): the gripper's
# own trajectory controller, as in ros2_control; stamped, so it takes effect at a known state
GRIPPER_TRAJECTORY = "gripper/joint_trajectory"
# Effort commands (sensor_msgs/JointState: name, effort; header.stamp = the stamp of the
# /joint_states message they answer): the controllers' output, the drives' input.
ARM_COMMANDS = "arm_controller/effort_command"
LEG_COMMANDS = "leg_controller/effort_command"
# The drive interface (sim_bridge.drives; the default): sensor_msgs/JointState per state with
# position, velocity = the set-points and effort = the feed-forward (header.stamp = the state
# they answer), and the drives' loop, transient local, sent when it changes: position =
# stiffness (N*m/rad), velocity = damping (N*m*s/rad), effort = the effort limit.
DRIVE_COMMAND_SUFFIX = "drive_command"
DRIVE_GAINS_SUFFIX = "drive_gains"
JTP_VISIBILITY = "jtp/visibility"
JTP_PHASE = "jtp/phase"
# std_msgs/Header: each phase change, frame_id = the phase, stamp = the state (or grasp pose)
# jtp was handling: when it happened in the robot's time, whenever it is received
JTP_PHASE_EVENT = "jtp/phase_event"
SIM_TARGET_POSE = "sim/target_pose"
SIM_BASE_POSE = "sim/base_pose"
# geometry_msgs/PoseArray (world): the clear world's bags and distractors, in the order of
# sim_bridge.scenarios.clear_bodies (ground truth for the episode recorder; clear only)
SIM_OBJECT_POSES = "sim/object_poses"
SIM_RESET = "sim/reset"
CMD_VEL = "cmd_vel"  # geometry_msgs/Twist, base_link: the walking command (leg_controller)
ODOM = "odom"  # nav_msgs/Odometry, odom -> base_link: the legs' odometry (leg_controller)
IMU = "imu/data"  # sensor_msgs/Imu at base_link, with every joint state (sim_bridge; a robot's IMU)
SIM_MARKERS = "sim/markers"  # visualization_msgs/MarkerArray: the scene's geoms in base_link
ROBOT_DESCRIPTION = "robot_description"  # std_msgs/String, transient local: the URDF
# tf2_msgs/TFMessage, as tf2 reads them: the moving frames (robot_state_publisher from the joint
# states; odom -> base_link from leg_controller) and the fixed ones (transient local). Relative
# like every topic here: /tf without a namespace, <ns>/tf under one (Nav2's namespaced robots).
TF = "tf"
TF_STATIC = "tf_static"
JTP_PLANNED_PATH = "jtp/planned_path"  # nav_msgs/Path: the EE path of the newest plan
# <controller>/controller_state (JointTrajectoryControllerState) and its aliases
# <controller>/controller_state/{reference,feedback,error} (JointState)
CONTROLLER_STATE = "controller_state"
JTP_MARKERS = "jtp/markers"
# A grasp request (std_srvs/Trigger services) and its result (std_msgs/String, latched):
# succeeded, failed: <why>, canceled
JTP_START = "jtp/start"
JTP_CANCEL = "jtp/cancel"
JTP_RESET = "jtp/reset"
JTP_RESULT = "jtp/result"  # MarkerArray: grasp target, d_min sphere, camera frustum
# Clearing bags (issue 33; docs/running.md "Clearing bags"): std_srvs/Trigger to start (the next
# pick by the bag memory's choice) and to abort (the arm held where it is, no walking), and the
# status, diagnostic_msgs/DiagnosticStatus (latched, on change): message = the state, values =
# state, phase, bags_left, bags_seen, picked, skipped, target, target_odom, policy, mode
JTP_CLEAR_START = "jtp/clear/start"
JTP_CLEAR_ABORT = "jtp/clear/abort"
JTP_CLEAR_STATUS = "jtp/clear/status"
# std_srvs/SetBool e-stops: one per controller, and the graph's (served by jtp), which stops
# the planner and calls both controllers' own.
ESTOP = "estop"


def legacy_camera_remaps() -> list[str]:
    """ROS arguments that move a node's camera topics to the pre-4.x names
    (``-r camera/camera/color/image_raw:=camera/color/image_raw`` and so on): for sim_bridge
    they rename what it publishes, for gdc what it reads (docs/running.md "Attach a real D435")."""
    args = []
    for topic in CAMERA_TOPICS:
        args += ["-r", f"{topic}:={LEGACY_CAMERA_PREFIX}{topic[len(CAMERA_PREFIX) :]}"]
    return args


def controller_estop(controller: str) -> str:
    """A controller's own e-stop service, ``<controller>/estop``."""
    return f"{controller}/estop"


def drive_command(controller: str) -> str:
    """A controller's drive-interface set-points, ``<controller>/drive_command``."""
    return f"{controller}/{DRIVE_COMMAND_SUFFIX}"


def drive_gains(controller: str) -> str:
    """A controller's drive loop (stiffness, damping, effort limit), ``<controller>/drive_gains``."""
    return f"{controller}/{DRIVE_GAINS_SUFFIX}"


CONTROLLERS = (LEG_CONTROLLER_NODE, ARM_CONTROLLER_NODE)
DIAGNOSTICS = "/diagnostics"  # diagnostic_msgs/DiagnosticArray: per-node counters, 1 Hz
JTP_DIAGNOSTIC_STATUS = f"{JTP_NODE}: planner"  # jtp's DiagnosticStatus name on DIAGNOSTICS

# Joints, in the order every controller uses for its command vector.
LEGS = ("lf", "rf", "lh", "rh")
LEG_JOINT_SUFFIXES = ("haa", "hfe", "kfe")
LEG_JOINTS = tuple(f"{leg}_{j}" for leg in LEGS for j in LEG_JOINT_SUFFIXES)
ARM_JOINTS = tuple(f"arm_joint_{i}" for i in range(1, 6))
GRIPPER_JOINT = "gripper_joint"
# The arm controller's command vector: the five arm joints, then the gripper.
ARM_CONTROLLER_JOINTS = (*ARM_JOINTS, GRIPPER_JOINT)
# Joints the simulator reports in /joint_states (actuated joints only; the mimic finger is
# constrained to follow gripper_joint and is not reported).
ALL_JOINTS = (*LEG_JOINTS, *ARM_CONTROLLER_JOINTS)

# Frames.
WORLD_FRAME = "world"
ODOM_FRAME = "odom"  # where the legs' odometry starts (REP-105)
BASE_FRAME = "base_link"
ARM_BASE_FRAME = "arm_base_link"
EE_FRAME = "ee_link"
# The wrist camera's frames as realsense-ros names them. camera_link is REP-103's body frame
# (+X forward, +Y left, +Z up); the optical frames are REP-103's "_optical" ones (+Z forward,
# +X right, +Y down): colour, and the depth sensor's (the colour's too in the sim, which renders
# both from one camera). The colour and the aligned depth images carry the colour's.
CAMERA_FRAME = "camera_link"
CAMERA_OPTICAL_FRAME = "camera_color_optical_frame"
DEPTH_OPTICAL_FRAME = "camera_depth_optical_frame"
# The MJCF's camera and its site: MuJoCo's camera convention (looks along -Z, +X right, +Y up),
# the paper's camera frame of eq. 16; camera_link and the optical frames hang below it.
WRIST_CAMERA_FRAME = "wrist_camera"
FOOT_FRAMES = tuple(f"{leg}_foot" for leg in LEGS)

# hardware_id of every /diagnostics status about the robot (the drives, the controllers).
ROBOT_HARDWARE_ID = "sdu150"

# Gripper: the opening is twice the gripper_joint travel (two symmetric fingers).
GRIPPER_MAX_OPENING_M = 0.30
