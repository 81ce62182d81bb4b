"""QoS profiles of the topic contract (README "Topics"), written once.

Cameras use rclpy's ``qos_profile_sensor_data`` (best effort); everything else is reliable.
"""

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

# Joint states, commands, trajectories, grasp poses, ground truth, diagnostics.
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
# The newest sample only, for a 200 Hz control input: a reader that fell behind (a loaded
# machine) acts on the present state, not on a queue of old ones. Reliable, so lockstep (one
# state at a time) loses nothing; matches the RELIABLE publishers.
LATEST = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
# State a late subscriber must still get (/jtp/phase): the last sample is kept.
LATCHED = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)
# Camera topics when a lost frame matters (lockstep with perception in the loop): reliable,
# shallow. Matches best-effort subscribers as well as reliable ones.
CAMERA_RELIABLE = QoSProfile(depth=2, reliability=ReliabilityPolicy.RELIABLE)
# A camera reader that works on the newest frame only, never a queue of old ones (gdc): each of
# colour, depth and info keeps one sample. Reliable: whole frames from the simulator (a lost
# fragment of a best-effort 1 MB image loses the image; squeezed, most frames came unmatched);
# best effort: a RealSense driver's sensor-data QoS.
CAMERA_NEWEST = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
CAMERA_NEWEST_BEST_EFFORT = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
# A stream read whole at 50 Hz (the legs' odometry): 2 s of history, so a reader that pauses
# (a lockstep harness, whose barrier lets time run at most a few states ahead of it) loses none.
STREAM = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
# The simulator's IMU (200 Hz, one sample with each joint state): reliable, 0.25 s deep, so the
# legs' odometry, which pairs each state with the IMU sample of its stamp, loses none in lockstep
# under load (a lost sample dropped that odometry update: the record changed with the load).
# Matches the best-effort (sensor-data) readers a robot's IMU driver is read with, too.
IMU_RELIABLE = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
# RViz markers: reliable (RViz's default), the newest only.
MARKERS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
# tf2's broadcasters: /tf reliable and 100 deep; /tf_static reliable and transient local, one
# message holding every fixed transform (a late listener still gets it).
TF_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
TF_STATIC_QOS = LATCHED
