"""sim_bridge_node's parameters (README "Parameters"), one dataclass: the one source of defaults."""

from __future__ import annotations

from dataclasses import dataclass, field

from quadruped_grasp import names
from quadruped_grasp.params import param
from sim_bridge.scenarios import SCENARIOS
from sim_bridge.simulation import COMMAND_GROUPS, SimConfig

MODES = ("realtime", "lockstep")


@dataclass(frozen=True)
class SimBridgeConfig:
    sim: SimConfig = field(default_factory=SimConfig)
    mode: str = field(
        default="realtime",
        metadata=param(
            "realtime (paced to the wall clock) | lockstep", choices=MODES, read_only=True
        ),
    )
    scenario: str = field(
        default="static", metadata=param("the world's layout", choices=SCENARIOS, read_only=True)
    )
    seed: int = field(default=0, metadata=param("scenario seed", read_only=True))
    distractors: int = field(
        default=0,
        metadata=param(
            "objects of the detector's other classes placed behind the target (0-4)",
            read_only=True,
            min=0,
            max=4,
        ),
    )
    camera_enabled: bool = field(default=True, metadata=param("render the wrist camera"))
    camera_rate_hz: float = field(default=15.0, metadata=param("Hz of sim time", min=0.1))
    frame_max_age: float = field(
        default=0.2,
        metadata=param(
            "s of sim time: real time drops a frame that is ready later than this after its "
            "capture (counted)",
            min=0.0,
        ),
    )
    # Fault injection: drop this share of camera frames (seeded), and hide the target from
    # the camera during [start, end] sim seconds (end <= start: never).
    camera_drop_rate: float = field(
        default=0.0,
        metadata=param("fault: share of frames never published, [0, 1)", min=0.0, max=0.999),
    )
    hide_target_interval: tuple[float, float] = field(
        default=(0.0, 0.0),
        metadata=param("fault: [start, end] sim s in which the camera does not see the target"),
    )
    ground_truth_rate_hz: float = field(
        default=50.0, metadata=param("Hz of /sim/target_pose and /sim/base_pose", min=0.1)
    )
    markers_rate_hz: float = field(
        default=10.0,
        metadata=param(
            "Hz (sim time) of the scene's RViz markers on sim/markers; 0 = off", min=0.0
        ),
    )
    lockstep_controllers: list[str] = field(
        default_factory=lambda: [names.LEG_CONTROLLER_NODE, names.ARM_CONTROLLER_NODE],
        metadata=param(
            "controllers that must answer each state in lockstep ([''] = none)", read_only=True
        ),
    )
    # Nodes whose outputs change the world but are no controllers (jtp; the harness's recorder)
    # acknowledge each state on /lockstep/ack once they have handled it (and published what it
    # led to); in lockstep the next step waits for them, and time starts once all are there.
    lockstep_acks: list[str] = field(
        default_factory=lambda: [""],
        metadata=param(
            "nodes that acknowledge each state on /lockstep/ack in lockstep ([''] = none)",
            read_only=True,
        ),
    )
    lockstep_timeout: float = field(
        default=2.0, metadata=param("wall s before the state is published again", min=1e-3)
    )
    # Perception in the loop (lockstep only): after a camera frame, wait until gdc reports it
    # processed that frame (/gdc/frame_done), so the closed loop sees every frame at the camera
    # rate in sim time whatever the machine's load. A perception node that does not answer
    # within perception_timeout (wall s) is waited for no more until it answers again. 3 s: on a
    # loaded 2-core machine gdc has missed 1 s a few times an episode (the simulation then ran on
    # without perception for ~0.5 s of sim time and the next poses arrived in a burst, up to
    # 0.9 s old).
    lockstep_perception: bool = field(
        default=False,
        metadata=param(
            "in lockstep, also wait after each camera frame for /gdc/frame_done", read_only=True
        ),
    )
    perception_timeout: float = field(
        default=3.0, metadata=param("wall s after which a silent gdc is not waited for", min=1e-3)
    )
    perception_startup_timeout: float = field(
        default=60.0,
        metadata=param("wall s lockstep_perception waits at t=0 for a perception node", min=0.0),
    )

    def __post_init__(self) -> None:
        # [''] (a ROS string array cannot be empty on the command line) means "none"
        object.__setattr__(
            self, "lockstep_controllers", [c for c in self.lockstep_controllers if c]
        )
        # (lockstep_acks keeps its [''] here: an empty list would declare as a byte array)
        unknown = set(self.lockstep_controllers) - set(COMMAND_GROUPS)
        if unknown:
            raise ValueError(f"lockstep_controllers names unknown controllers: {sorted(unknown)}")
        if len(self.hide_target_interval) != 2:
            raise ValueError(
                f"hide_target_interval must be [start, end], got {list(self.hide_target_interval)}"
            )

    @property
    def ack_nodes(self) -> list[str]:
        return [a for a in self.lockstep_acks if a]

    @property
    def perception_in_the_loop(self) -> bool:
        """Lockstep that also waits for perception (``lockstep_perception`` only counts there)."""
        return self.lockstep_perception and self.mode == "lockstep"
