"""The planner's configuration: Algorithm 1's plan, the target estimator, the grasp (closing to
search), the hold and the walk, and ``jtp_node``'s own parameters (``docs/jtp.md``).

The ROS parameters keep flat names (``max_attempts``, not ``grasp.max_attempts``): see
``quadruped_grasp.params``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from jtp_planner.algorithm1 import PlanConfig
from jtp_planner.clearing import ClearingConfig
from jtp_planner.obstacles import ObstacleConfig
from jtp_planner.place import PlaceConfig
from jtp_planner.target_estimator import TargetConfig
from jtp_planner.targets import TargetsConfig
from jtp_planner.walk_to import WalkToConfig
from quadruped_grasp import names
from quadruped_grasp.approach import D_MIN_MARGIN_M, RESUME_HYSTERESIS_M, ApproachDistances
from quadruped_grasp.params import build_config, param


@dataclass(frozen=True)
class GraspConfig:
    """Closing the jaw, the grasp check, the lift, the retry and the search."""

    gripper_open: float = names.GRIPPER_MAX_OPENING_M  # m, /gripper/command
    gripper_closed: float = 0.0
    close_duration: float = field(default=1.0, metadata=param("s for the jaw to close", min=0.0))
    arrival_tolerance: float = field(
        default=0.02, metadata=param("rad, largest joint error accepted as at the goal", min=0.0)
    )
    arrival_timeout: float = field(
        default=1.0,
        metadata=param("s after the plan before closing anyway (the arm is blocked)", min=0.0),
    )
    # Off by default: in the closed loop gdc's grasp spot on a still bag slides along it as
    # the camera closes in, which the fit reads as a drag (README "far seeds 107 and 109").
    blind_replan: bool = field(
        default=False,
        metadata=param(
            "within d_min, a target the last detections show moving is propagated by its fit "
            "and the plan made again (no eq. 22); false: the last plan followed (the paper)"
        ),
    )
    # After the plan's end, an arm whose joints moved less than stall_tolerance (rad) over the
    # last stall_window (s) has stopped short of the goal (a finger on the target): close now
    # rather than wait for arrival_timeout, blind. 0 tolerance: wait.
    stall_window: float = field(
        default=0.2, metadata=param("s: after the plan, joints that moved less than", min=1e-3)
    )
    stall_tolerance: float = field(
        default=0.005,
        metadata=param("rad over stall_window have stopped short: close now (0: wait)", min=0.0),
    )
    lift_height: float = field(
        default=0.20,
        metadata=param("m the closed gripper rises after the grasp (0: no lift)", min=0.0),
    )
    lift_duration: float = field(default=2.0, metadata=param("s for the lift", min=1e-3))
    # Grasp check and retry: a jaw closed to less than empty_opening (from the measured
    # gripper_joint) holds nothing; the tool then rises retreat_height with the jaw open (above
    # GDC's stop distance plus its hysteresis, so detection resumes) and approaches again, at
    # most max_attempts grasps in all (1: no retry).
    max_attempts: int = field(
        default=3, metadata=param("grasps per target: an empty jaw retreats and tries again", min=1)
    )
    empty_opening: float = field(
        default=0.03, metadata=param("m: a jaw closed further than this holds nothing", min=0.0)
    )
    retreat_height: float = field(
        default=0.35, metadata=param("m the open jaw rises before the next attempt", min=0.0)
    )
    retreat_duration: float = field(default=1.5, metadata=param("s for the retreat", min=1e-3))
    # After a retreat with no grasp pose for search_timeout, the arm goes back to where the
    # first approach started (the target was seen from there) and waits as long again; then the
    # target counts as lost (failed).
    search_timeout: float = field(
        default=3.0,
        metadata=param(
            "s without a pose after a retreat: back to the start pose, then failed", min=1e-3
        ),
    )

    def __post_init__(self) -> None:
        if self.stall_window <= 0.0 or self.stall_tolerance < 0.0:
            raise ValueError("stall_window > 0 and stall_tolerance >= 0 required")
        if self.max_attempts < 1:
            raise ValueError("max_attempts must be >= 1")
        if self.search_timeout <= 0.0:
            raise ValueError("search_timeout must be positive")
        if self.empty_opening < 0.0 or self.retreat_height < 0.0 or self.retreat_duration <= 0.0:
            raise ValueError("empty_opening, retreat_height >= 0 and retreat_duration > 0 required")


@dataclass(frozen=True)
class HoldConfig:
    """No fresh G_r for ``pose_timeout`` during the approach (GDC down, target out of view): hold
    the measured joints and replan as soon as a pose arrives (0: keep following the last plan);
    none for ``max_hold``: the target is lost."""

    pose_timeout: float = field(
        default=1.0,
        metadata=param(
            "s without a grasp pose during the approach: hold, resume on the next", min=0.0
        ),
    )
    max_hold: float = field(
        default=15.0,
        metadata=param(
            "s a hold waits for a grasp pose before the target counts as lost (failed; a new "
            "pose starts over); 0: hold until one comes",
            min=0.0,
        ),
    )
    # Where gdc stops and starts detecting (shared with gdc: quadruped_grasp.approach). The
    # approach holds for want of poses only beyond d_min + d_min_margin + resume_hysteresis
    # (0.30 m), measured to the last pose gdc sent: where gdc has stopped, jtp goes on.
    d_min_margin: float = field(
        default=D_MIN_MARGIN_M,
        metadata=param("m: gdc stops detecting at d_min + this (shared with gdc)", min=0.0),
    )
    resume_hysteresis: float = field(
        default=RESUME_HYSTERESIS_M,
        metadata=param(
            "m: gdc detects again beyond its stop + this; jtp holds only beyond it (shared)",
            min=0.0,
        ),
    )


@dataclass(frozen=True)
class PlannerConfig:
    plan: PlanConfig = PlanConfig()
    target: TargetConfig = TargetConfig()
    grasp: GraspConfig = GraspConfig()
    hold: HoldConfig = HoldConfig()
    walk: WalkToConfig = WalkToConfig()
    place: PlaceConfig = PlaceConfig()  # carry and place in a clearing run (issue 33)

    @classmethod
    def flat(cls, **values) -> PlannerConfig:
        """A config from flat parameter names (as in the YAML and ``-p``), e.g.
        ``PlannerConfig.flat(max_attempts=1, d_min=0.25)``."""
        return build_config(cls, values)

    @property
    def approach(self) -> ApproachDistances:
        """d_min and where gdc stops and resumes, as gdc has them (one definition)."""
        return ApproachDistances(
            self.plan.d_min, self.hold.d_min_margin, self.hold.resume_hysteresis
        )


@dataclass(frozen=True)
class JtpNodeConfig:
    """jtp_node's parameters: the planner's, the bag memory's, and the rate of the
    Algorithm-1 timer."""

    planner: PlannerConfig = PlannerConfig()
    targets: TargetsConfig = TargetsConfig()  # the bag memory and the choice (issue 33)
    clearing: ClearingConfig = ClearingConfig()  # the drop box, the time limit (issue 33)
    obstacles: ObstacleConfig = ObstacleConfig()  # what the walks keep off (issue 33)
    update_rate_hz: float = field(
        default=50.0, metadata=param("Algorithm 1 timer (node clock)", min=1e-3)
    )
    lockstep_ack: bool = field(
        default=False,
        metadata=param(
            "acknowledge each joint state on /lockstep/ack once handled (lockstep: the bridge "
            "waits for it, sim_bridge lockstep_acks)",
            read_only=True,
        ),
    )
    cmd_vel_stamped: bool = field(
        default=False,
        metadata=param(
            "publish cmd_vel as geometry_msgs/TwistStamped, stamped with the joint state it "
            "answers (nav2's enable_stamped_cmd_vel; the leg controller's cmd_vel_stamped must "
            "match); false: geometry_msgs/Twist",
            read_only=True,
        ),
    )
    auto_start: bool = field(
        default=True,
        metadata=param(
            "grasp on the first valid grasp pose (the paper's behaviour); false: only after a "
            "jtp/start request, one grasp per request",
            read_only=True,
        ),
    )
