"""The strings the graph puts on the wire and in results, as enums: written once, never parsed.

Each value is the exact string on the topic or in the JSON (a ``StrEnum`` compares equal to it),
so ``/jtp/phase`` carries ``Phase.APPROACH.value`` and a subscriber turns it back with
``Phase(msg.data)``. Code decides on the enum member, never on a message's prose.
"""

from __future__ import annotations

from enum import StrEnum


class Phase(StrEnum):
    """The JTP's phase (``/jtp/phase``, transient local): Algorithm 1 and the grasp around it."""

    IDLE = "idle"
    SCAN = "scan"  # nothing seen: the camera looks over the ground around the robot
    WALK = "walk"  # the target is beyond reach: the base walks to it, the camera on it
    WALK_STOP = "walk_stop"  # at the standoff: the gait squares up, then the arm goes home
    APPROACH = "approach"  # replanning towards the grasp (steps 1-12)
    BLIND_APPROACH = "blind_approach"  # within d_min: the last plan is followed (steps 13-19)
    CLOSING = "closing"
    LIFTING = "lifting"
    RETREAT = "retreat"  # an empty jaw: up and open, then approach again
    DONE = "done"
    FAILED = "failed"  # a planner-level failure (unreachable grasp, target lost)
    # clearing (issue 33): after the lift, the bag carried to the drop box and put in it
    CARRY = "carry"  # the arm tucked with the bag, the base walking to the drop box
    PLACE = "place"  # the bag lowered into the box, the jaw opened, the arm home
    PLACED = "placed"  # the bag is in the box: clearing chooses the next one


class PlannerEvent(StrEnum):
    """What one call of the planner did; the node logs and throttles by it."""

    NONE = "none"
    PLANNED = "planned"
    REPLANNED = "replanned"
    REPLAN_FAILED = "replan_failed"  # no new plan: the one under way goes on, retried soon
    POSE_UPDATED = "pose_updated"  # a new G_r, used at the next replanning
    POSE_IGNORED = "pose_ignored"  # valid but not used (phase, stamp, no joint state yet)
    POSE_REJECTED = "pose_rejected"  # malformed / non-finite / wrong frame / stamp: counted
    STATE_REJECTED = "state_rejected"  # a malformed /joint_states: counted, ignored
    RESET = "reset"  # time went back (a simulator reset): idle, everything forgotten
    OUTLIER = "outlier"
    HOLDING = "holding"  # no fresh pose: the arm holds where it is
    RESUMED = "resumed"
    BLIND = "blind"  # entered the blind final approach
    CLOSING = "closing"
    GRASP_CLOSED = "grasp_closed"
    LIFTING = "lifting"
    LIFTED = "lifted"
    RETREAT = "retreat"
    WALKING = "walking"  # started walking to a far target
    WALK_ARRIVED = "walk_arrived"  # at the standoff, standing: Algorithm 1 takes over
    SCANNING = "scanning"
    WAITING = "waiting"  # after a retreat, for a grasp pose
    SEARCHING = "searching"  # back to where the first approach started
    FAILED = "failed"  # the planner cannot go on (see RejectionKind)
    CARRYING = "carrying"  # the arm tucks with the bag, the base walks to the drop box
    PLACING = "placing"  # at the box: the bag lowered, the jaw opened
    PLACED = "placed"  # the bag released in the box, the arm home


class RejectionKind(StrEnum):
    """Why a grasp pose or a plan was refused."""

    WRONG_FRAME = "wrong_frame"
    MALFORMED = "malformed"
    NON_FINITE = "non_finite"
    FUTURE_STAMP = "future_stamp"  # stamped beyond the joint state + stamp_tolerance
    STALE = "stale"  # older than the joint state - max_pose_age
    UNREACHABLE = "unreachable"  # no IK solution (the reason names the IK status)
    SQUAT_IMPOSSIBLE = "squat_impossible"
    NO_LEG_STATE = "no_leg_state"
    TARGET_LOST = "target_lost"


class FrameRejection(StrEnum):
    """Why GDC published no grasp for a camera frame (its /diagnostics counter keys)."""

    NO_JOINT_STATE = "no_joint_state"
    SIZE_MISMATCH = "size_mismatch"
    BAD_IMAGE = "bad_image"
    NO_DEPTH = "no_depth"
    NO_TARGET = "no_target"
    TRUNCATED = "truncated"
    NO_GRASP = "no_grasp"
    IMPLAUSIBLE_POSE = "implausible_pose"  # outside the frustum, the depth range or the reach
    # the images' frame_id is no optical frame of the robot description (camera_frames)
    UNKNOWN_FRAME = "unknown_frame"
    # colour, depth and CameraInfo name different frames: the depth is not aligned to colour
    FRAME_MISMATCH = "frame_mismatch"


class EpisodeOutcome(StrEnum):
    """How a ``grasp_scenario`` episode ended (``outcome`` in the JSON: the value, then
    ``: <detail>`` for a failure)."""

    LIFTED = "lifted"  # the only success: lifted >= 10 cm and held 2 s
    DROPPED = "dropped"
    TIMEOUT = "timeout"
    FAILED = "failed"
    CLEARED = "cleared"  # a clear episode: clearing stopped (no bag left, or its time limit)

    def text(self, detail: str = "") -> str:
        """The outcome string of the JSON: ``failed: jtp phase failed (...)``."""
        return f"{self.value}: {detail}" if detail else self.value
