"""Where and how a carried bag is put down (issue 33, "Place and carry"): the carry pose, the
standoff from the drop box, the heights of the place. The phases are ``phases/placing.py``."""

from __future__ import annotations

from dataclasses import dataclass, field

from quadruped_grasp.params import param


@dataclass(frozen=True)
class PlaceConfig:
    carry_x: float = field(
        default=0.5,
        metadata=param(
            "m (arm_base_link): the tool point's reach forward in the carry pose, the tool "
            "level and the jaw closing vertically (the bag lies on the lower finger; with "
            "carry_z the arm folded up: the bag moves the centre of mass 4 mm)",
            min=0.05,
        ),
    )
    carry_z: float = field(
        default=0.4,
        metadata=param(
            "m (arm_base_link): the tool point's height in the carry pose (the bag spans "
            "about 0.08 m around it, well above the torso's top)"
        ),
    )
    place_standoff: float = field(
        default=1.1,
        metadata=param(
            "m from the base origin to the drop box's centre where the carry walk stops "
            "(the arm base is 0.5 m ahead of it)",
            min=0.5,
        ),
    )
    place_height: float = field(
        default=0.26,
        metadata=param(
            "m above the ground: the tool point's height where the jaw opens (the bag's "
            "bottom about 0.12 m lower, inside the box's walls)",
            min=0.0,
        ),
    )
    above_height: float = field(
        default=0.25,
        metadata=param(
            "m above place_height where the bag is moved over the box before it is lowered",
            min=0.0,
        ),
    )
    release_duration: float = field(
        default=0.8, metadata=param("s the jaw is given to open before the arm leaves", min=0.0)
    )
    weigh_timeout: float = field(
        default=2.0,
        metadata=param(
            "s after the tuck the arm is given to stand still for the bag's mass (then the "
            "carry goes on unweighed)",
            min=0.0,
        ),
    )
    min_move_duration: float = field(
        default=1.0, metadata=param("s: the shortest arm move of carry and place", min=0.1)
    )
