"""Hypothesis strategies for any ROS message or service request, built from the message type.

``message(cls)`` reads the rosidl type description of ``cls`` (its fields' types, bounds and
array sizes) and draws any value the type allows: any names, lengths, empty arrays, NaN and
infinities, huge and negative numbers, any stamp and frame_id. A value the type's own checks
would refuse (an int out of range, a wrong array size) is never drawn: those cannot be sent.

Random strings and lengths alone rarely reach deep code (a joint state naming random joints is
refused at the first check), so for the types the graph reads there are *domain* strategies too
(``DOMAIN``): messages that are almost right, built from the robot's own names, the clock's
neighbourhood and the shapes the nodes expect, with one thing wrong or unusual at a time
(position-only joint states, another clock's stamps, a permuted or duplicated name list, an
image whose step disagrees with its width). Every field of a domain-built message is still
drawn from the type's full range some of the time.
"""

from __future__ import annotations

import importlib
import math

import hypothesis.strategies as st
import rosidl_parser.definition as rd

from quadruped_grasp import names

# The neighbourhood of the clock the fuzzed nodes run on: the harness feeds valid states at
# VALID_T and after, so stamps near it are on time, others late, ahead or from another clock.
VALID_T = 100.0

NAME_WORDS = (
    *names.ALL_JOINTS, "gripper_mimic_joint", "", " ", "arm_joint_6", "lf_haa ", "LF_HAA",
    names.WORLD_FRAME, names.ODOM_FRAME, names.BASE_FRAME, names.ARM_BASE_FRAME, names.EE_FRAME,
    names.CAMERA_FRAME, names.CAMERA_OPTICAL_FRAME, "map", "/base_link",
    names.JTP_NODE, names.GDC_NODE, names.SIM_BRIDGE_NODE, *names.CONTROLLERS,
    f"{names.JTP_NODE}{names.POSE_ACK_SUFFIX}", f"{names.JTP_NODE}{names.TARGET_ACK_SUFFIX}",
    names.FRAME_DONE_WITH_POSE, names.FRAME_DONE_WITH_TARGET, "scenario_recorder",
    "supply_bag", "toolbox", "bottle", "ball", "crate", "person",
    "idle", "approach", "blind_approach", "done", "failed",
    "rgb8", "bgr8", "rgba8", "bgra8", "mono8", "mono16", "16UC1", "32FC1", "16SC1", "8UC3",
    "yuv422", "bayer_rggb8", "plumb_bob", "rational_polynomial", "equidistant",
    "x" * 5000, "\u00e9\u4e2d\U0001f600", "\x00",
)  # fmt: skip

SPECIAL_FLOATS = (
    0.0,
    -0.0,
    1.0,
    -1.0,
    1e-300,
    1e300,
    -1e300,
    5e-324,
    math.nan,
    math.inf,
    -math.inf,
    1e9,
    3.0e38,
)

INT_BOUNDS = {
    "int8": (-(2**7), 2**7 - 1), "uint8": (0, 2**8 - 1), "char": (0, 2**8 - 1),
    "int16": (-(2**15), 2**15 - 1), "uint16": (0, 2**16 - 1),
    "int32": (-(2**31), 2**31 - 1), "uint32": (0, 2**32 - 1),
    "int64": (-(2**63), 2**63 - 1), "uint64": (0, 2**64 - 1),
    "short": (-(2**15), 2**15 - 1), "unsigned short": (0, 2**16 - 1),
    "long": (-(2**31), 2**31 - 1), "unsigned long": (0, 2**32 - 1),
    "long long": (-(2**63), 2**63 - 1), "unsigned long long": (0, 2**64 - 1),
}  # fmt: skip

MAX_SEQUENCE = 8  # generic sequences: 0..8 items (domain strategies go to the real sizes)


def floats(width: int = 64) -> st.SearchStrategy[float]:
    special = [v for v in SPECIAL_FLOATS if width == 64 or abs(v) < 3.4e38 or not math.isfinite(v)]
    return st.one_of(
        st.sampled_from(special),
        st.floats(-10.0, 10.0, width=width),
        st.floats(allow_nan=True, allow_infinity=True, width=width),
    )


def integers(lo: int, hi: int) -> st.SearchStrategy[int]:
    edges = sorted({lo, hi, 0 if lo <= 0 <= hi else lo, min(max(1, lo), hi), max(min(-1, hi), lo)})
    return st.one_of(st.sampled_from(edges), st.integers(lo, hi))


def text() -> st.SearchStrategy[str]:
    return st.one_of(st.sampled_from(NAME_WORDS), st.text(max_size=24))


def _basic(type_name: str) -> st.SearchStrategy:
    if type_name == "boolean":
        return st.booleans()
    if type_name == "octet":
        return st.binary(min_size=1, max_size=1)
    if type_name in ("float", "double", "long double"):
        return floats(32 if type_name == "float" else 64)
    if type_name in INT_BOUNDS:
        return integers(*INT_BOUNDS[type_name])
    raise TypeError(f"no strategy for rosidl basic type {type_name!r}")


def _element(t, path: str) -> st.SearchStrategy:
    if isinstance(t, rd.BasicType):
        return _basic(t.typename)
    if isinstance(t, rd.AbstractGenericString):
        if isinstance(t, rd.BoundedString | rd.BoundedWString):
            return text().map(lambda s, n=t.maximum_size: s[:n])
        return text()
    if isinstance(t, rd.NamespacedType):
        return message(_message_class(t), path)
    raise TypeError(f"no strategy for rosidl type {t!r} at {path}")


def _field(t, path: str) -> st.SearchStrategy:
    if isinstance(t, rd.AbstractNestedType):
        value = t.value_type
        if isinstance(t, rd.Array):
            n = t.size
            lo = hi = n
        else:
            lo, hi = 0, MAX_SEQUENCE
            if isinstance(t, rd.BoundedSequence):
                hi = min(hi, t.maximum_size)
        if isinstance(value, rd.BasicType) and value.typename in ("uint8", "octet"):
            return st.binary(min_size=lo, max_size=max(hi, 64) if lo != hi else hi)
        return st.lists(_element(value, path), min_size=lo, max_size=hi)
    return _element(t, path)


def _message_class(t: rd.NamespacedType):
    module = importlib.import_module(".".join(t.namespaces))
    return getattr(module, t.name)


def full_name(cls) -> str:
    """``pkg/msg/Name`` of a message class."""
    return f"{cls.__module__.split('.')[0]}/{cls.__module__.split('.')[1]}/{cls.__name__}"


def generic(cls, path: str = "") -> st.SearchStrategy:
    """Any value of message type ``cls`` the type allows, field by field."""
    fields = list(cls.get_fields_and_field_types())
    parts = {
        name: _field(t, f"{path}.{name}" if path else name)
        for name, t in zip(fields, cls.SLOT_TYPES, strict=True)
    }
    return st.fixed_dictionaries(parts).map(lambda kw: cls(**kw))


def message(cls, path: str = "") -> st.SearchStrategy:
    """Any value of ``cls``: generic, or (where the graph reads the type) domain-built."""
    domain = DOMAIN.get(full_name(cls))
    base = generic(cls, path)
    return base if domain is None else st.one_of(base, domain(), domain())


# --- domain strategies: almost right, one thing unusual -----------------------------------------


def stamps() -> st.SearchStrategy:
    """builtin_interfaces/Time near the clock (on time, late, slightly or far ahead), at the
    epoch, in the wall clock's era, or anything; nanosec may exceed a second."""
    from builtin_interfaces.msg import Time

    offsets = st.sampled_from(
        [0.0, 0.004, 0.005, -0.005, 0.3, -0.3, 0.6, -0.6, 4.9, 5.1, -10.0, -99.0, 60.0, 1e6]
    )
    near = offsets.map(lambda o: VALID_T + o)
    era = st.sampled_from([0.0, 1.0, 1.7e9, 1.8e9, 2.0**31 - 1])
    seconds = st.one_of(near, era, st.floats(0.0, 2.0**31 - 1))
    normal = seconds.map(lambda t: Time(sec=int(t), nanosec=int(round((t % 1.0) * 1e9)) % 10**9))
    odd = st.builds(Time, sec=integers(-(2**31), 2**31 - 1), nanosec=integers(0, 2**32 - 1))
    return st.one_of(normal, odd)


def headers() -> st.SearchStrategy:
    from std_msgs.msg import Header

    return st.builds(Header, stamp=stamps(), frame_id=text())


def _names_like(joints: tuple[str, ...]) -> st.SearchStrategy[list[str]]:
    """The expected names, permuted, with one dropped, one doubled, one unknown, or none."""
    full = st.permutations(list(joints))
    dropped = full.flatmap(lambda p: st.integers(0, len(p) - 1).map(lambda k: p[:k] + p[k + 1 :]))
    doubled = full.flatmap(lambda p: st.sampled_from(p).map(lambda j: [*p, j]))
    unknown = full.flatmap(lambda p: text().map(lambda s: [*p, s]))
    strangers = ["x", "arm_joint_6", "wheel", "", *(f"joint_{k}" for k in range(18))]
    only_unknown = st.lists(st.sampled_from(strangers), min_size=1, max_size=18, unique=True)
    return st.one_of(
        st.just(list(joints)), full, dropped, doubled, unknown, only_unknown, st.just([])
    )


def _values_for(n: int, nominal: float = 0.0) -> st.SearchStrategy[list[float]]:
    """n values near ``nominal`` (the right length), or another length, or with specials."""
    near = st.lists(st.floats(nominal - 0.3, nominal + 0.3), min_size=n, max_size=n)
    special = st.lists(floats(), min_size=n, max_size=n)
    other = st.lists(floats(), max_size=n + 2)
    return st.one_of(near, near, special, other, st.just([]))


def joint_states() -> st.SearchStrategy:
    """Position-only, effort-only, any name list, values near a standing robot or anything."""
    from sensor_msgs.msg import JointState

    from quadruped_grasp.standing import standing_joint_positions

    pose = standing_joint_positions()

    @st.composite
    def build(draw):
        joint_names = draw(_names_like(names.ALL_JOINTS))
        n = len(joint_names)
        base = [pose.get(j, 0.0) for j in joint_names]
        positions = draw(
            st.one_of(
                st.just(base),
                st.lists(st.floats(-0.05, 0.05), min_size=n, max_size=n).map(
                    lambda d: [b + e for b, e in zip(base, d, strict=True)]
                ),
                _values_for(n),
            )
        )
        velocities = draw(st.one_of(st.just([]), st.just([0.0] * n), _values_for(n)))
        efforts = draw(st.one_of(st.just([]), _values_for(n)))
        return JointState(
            header=draw(headers()),
            name=joint_names,
            position=positions,
            velocity=velocities,
            effort=efforts,
        )

    return build()


def joint_trajectories() -> st.SearchStrategy:
    """Trajectories for either controller or the gripper: any subset or permutation of their
    names, points of the right or wrong shape, times in or out of order, any stamp."""
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from quadruped_grasp.standing import standing_joint_positions

    pose = standing_joint_positions()
    groups = st.sampled_from(
        [
            names.ARM_JOINTS,
            names.LEG_JOINTS,
            (names.GRIPPER_JOINT,),
            names.ARM_CONTROLLER_JOINTS,
            names.ALL_JOINTS,
        ]
    )
    times = st.one_of(st.floats(0.0, 5.0), st.sampled_from([0.0, -1.0, 1e6, math.nan]))

    @st.composite
    def build(draw):
        joint_names = draw(groups.flatmap(_names_like))
        n = len(joint_names)
        base = [pose.get(j, 0.0) for j in joint_names]
        points = []
        for _ in range(draw(st.integers(0, 4))):
            t = draw(times)
            sec = int(t) if math.isfinite(t) and abs(t) < 2**31 else 0
            frac = t % 1.0 if math.isfinite(t) else 0.0
            points.append(
                JointTrajectoryPoint(
                    positions=draw(st.one_of(st.just(base), _values_for(n, 0.0))),
                    velocities=draw(st.one_of(st.just([]), _values_for(n))),
                    time_from_start=Duration(sec=sec, nanosec=int(frac * 1e9) % 10**9),
                )
            )
        return JointTrajectory(header=draw(headers()), joint_names=joint_names, points=points)

    return build()


ENCODINGS = (
    "rgb8",
    "bgr8",
    "rgba8",
    "bgra8",
    "mono8",
    "mono16",
    "16UC1",
    "32FC1",
    "16SC1",
    "8UC3",
    "yuv422",
    "bayer_rggb8",
    "",
    "RGB8",
    "rgb16",
)


def images() -> st.SearchStrategy:
    """Images of any encoding, size and step; data of the size they claim, or not."""
    from sensor_msgs.msg import Image

    bpp = {
        "rgb8": 3,
        "bgr8": 3,
        "8UC3": 3,
        "rgba8": 4,
        "bgra8": 4,
        "mono8": 1,
        "mono16": 2,
        "16UC1": 2,
        "16SC1": 2,
        "32FC1": 4,
        "yuv422": 2,
        "bayer_rggb8": 1,
    }

    @st.composite
    def build(draw):
        encoding = draw(st.one_of(st.sampled_from(ENCODINGS), text()))
        w = draw(st.sampled_from([0, 1, 2, 3, 17, 64, 640, 2**31 - 1, 2**32 - 1]))
        h = draw(st.sampled_from([0, 1, 2, 3, 13, 48, 480, 2**32 - 1]))
        row = w * bpp.get(encoding, 1)
        step = draw(
            st.sampled_from([row, row + 1, max(row - 1, 0), 0, 2**32 - 1]).filter(
                lambda s: 0 <= s < 2**32
            )
        )
        want = step * h
        size = draw(
            st.sampled_from([want, want - 1, want + 1, 0, 1]).filter(
                lambda n: 0 <= n <= 640 * 480 * 4 + 1
            )
        )
        fill = draw(st.sampled_from([b"\x00", b"\xff", b"\x10\x27", b"\x80"]))
        data = (fill * (size // len(fill) + 1))[:size]
        return Image(
            header=draw(headers()),
            height=h,
            width=w,
            encoding=encoding,
            is_bigendian=draw(integers(0, 255)),
            step=step,
            data=data,
        )

    return build()


def camera_infos() -> st.SearchStrategy:
    from sensor_msgs.msg import CameraInfo

    from quadruped_grasp.camera import PinholeIntrinsics
    from quadruped_grasp.ros.camera_info import camera_info_msg

    good = list(camera_info_msg(PinholeIntrinsics.from_vertical_fov(42.5, 640, 480)).k)

    @st.composite
    def build(draw):
        k = draw(st.one_of(st.just(good), st.lists(floats(), min_size=9, max_size=9)))
        return CameraInfo(
            header=draw(headers()),
            width=draw(st.sampled_from([640, 0, 1, 64, 2**32 - 1])),
            height=draw(st.sampled_from([480, 0, 1, 48, 2**32 - 1])),
            distortion_model=draw(text()),
            d=draw(_values_for(5)),
            k=k,
        )

    return build()


def poses() -> st.SearchStrategy:
    """Grasp poses: reachable ones, beyond reach, behind the robot, any quaternion, any frame."""
    from geometry_msgs.msg import Point, Pose, PoseStamped, Quaternion

    points = st.one_of(
        st.builds(Point, x=st.floats(0.4, 1.1), y=st.floats(-0.4, 0.4), z=st.floats(-0.6, 0.0)),
        st.builds(Point, x=floats(), y=floats(), z=floats()),
    )
    quats = st.one_of(
        st.just(Quaternion(x=0.0, y=0.7071068, z=0.0, w=0.7071068)),
        st.builds(Quaternion, x=floats(), y=floats(), z=floats(), w=floats()),
        st.just(Quaternion(x=0.0, y=0.0, z=0.0, w=0.0)),
    )
    frames = st.one_of(st.sampled_from([names.ARM_BASE_FRAME, names.BASE_FRAME, ""]), text())
    return st.builds(
        PoseStamped,
        header=st.builds(lambda h, f: (setattr(h, "frame_id", f), h)[1], headers(), frames),
        pose=st.builds(Pose, position=points, orientation=quats),
    )


def point_stampeds() -> st.SearchStrategy:
    from geometry_msgs.msg import Point, PointStamped

    points = st.one_of(
        st.builds(Point, x=st.floats(-3.0, 3.0), y=st.floats(-3.0, 3.0), z=st.floats(-1.0, 0.5)),
        st.builds(Point, x=floats(), y=floats(), z=floats()),
    )
    return st.builds(PointStamped, header=headers(), point=points)


def twists() -> st.SearchStrategy:
    from geometry_msgs.msg import Twist, Vector3

    small = st.builds(
        Vector3, x=st.floats(-0.1, 0.1), y=st.floats(-0.1, 0.1), z=st.floats(-0.1, 0.1)
    )
    wild = st.builds(Vector3, x=floats(), y=floats(), z=floats())
    return st.builds(Twist, linear=st.one_of(small, wild), angular=st.one_of(small, wild))


def change_state_requests() -> st.SearchStrategy:
    """A lifecycle request naming a real transition (by id or by label), the state's or not."""
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState

    ids = [v for k, v in vars(Transition).items() if k.startswith("TRANSITION_")]
    labels = ["configure", "activate", "deactivate", "cleanup", "shutdown", "create", "destroy"]
    by_id = st.builds(Transition, id=st.sampled_from(ids), label=st.just(""))
    by_label = st.builds(Transition, id=st.just(0), label=st.sampled_from(labels))
    return st.builds(ChangeState.Request, transition=st.one_of(by_id, by_label))


DOMAIN = {
    "lifecycle_msgs/srv/ChangeState_Request": change_state_requests,
    "sensor_msgs/msg/JointState": joint_states,
    "trajectory_msgs/msg/JointTrajectory": joint_trajectories,
    "sensor_msgs/msg/Image": images,
    "sensor_msgs/msg/CameraInfo": camera_infos,
    "geometry_msgs/msg/PoseStamped": poses,
    "geometry_msgs/msg/PointStamped": point_stampeds,
    "geometry_msgs/msg/Twist": twists,
    "std_msgs/msg/Header": headers,
    "builtin_interfaces/msg/Time": stamps,
}
