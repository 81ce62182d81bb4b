"""The props of the simulated world (``models/robot/world.xml``), read once from the description.

The target bag's size and the sorting box's lid height are properties of the world the simulator
loads; the ground truth, the scenarios and the detector's training scenes all read them here.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from quadruped_grasp.robot_model import mjcf_geom, mjcf_vector, world_mjcf_path

TARGET_BODY = "target_bag"
SORTING_BOX_BODY = "sorting_box"
DISTRACTOR_PREFIX = "distractor_"
# The clear world (models/robot/world_clear.xml, issue 33): world.xml with more supply bags,
# ``supply_bag_1`` .. ``supply_bag_<MAX_CLEAR_BAGS - 1>`` (copies of target_bag, parked until a
# layout places them), and a drop box standing at a known pose: an open box, its outer half
# extents DROP_BOX_HALF_SIZE, on a CLEAR_FLOOR_HALF_M x 2 square floor round the robot's start.
SUPPLY_BAG_PREFIX = "supply_bag_"
MAX_CLEAR_BAGS = 5
DROP_BOX_BODY = "drop_box"
DROP_BOX_XY_YAW = (-1.4, 1.4, 0.0)
DROP_BOX_HALF_SIZE = (0.3, 0.22, 0.12)
DROP_BOX_WALL_M = 0.01  # half the thickness of the drop box's floor and walls
CLEAR_FLOOR_HALF_M = 2.0
_SORTING_BOX_WHEELS = 4


def supply_bag_body(k: int) -> str:
    """The clear world's k-th bag body: target_bag for 0, then supply_bag_<k>."""
    return TARGET_BODY if k == 0 else f"{SUPPLY_BAG_PREFIX}{k}"


@lru_cache(maxsize=1)
def target_half_size() -> tuple[float, float, float]:
    """Half extents (x along the bag's long axis, y across it, z) of the target bag's box."""
    x, y, z = mjcf_vector(mjcf_geom(str(world_mjcf_path()), TARGET_BODY), "size")
    return x, y, z


def target_half_height() -> float:
    return target_half_size()[2]


@lru_cache(maxsize=1)
def sorting_box_geometry() -> tuple[float, float]:
    """(height of the box body's origin when it stands on its wheels, height of its lid)."""
    import xml.etree.ElementTree as ET

    root = ET.parse(world_mjcf_path()).getroot()
    body = next(b for b in root.iter("body") if b.get("name") == SORTING_BOX_BODY)
    lowest = []
    for g in body.findall("geom"):
        if g.get("type") == "sphere":  # the wheels
            z, r = float(g.get("pos").split()[2]), float(g.get("size").split()[0])
            lowest.append(z - r)
    if len(lowest) != _SORTING_BOX_WHEELS:
        raise ValueError(f"{SORTING_BOX_BODY} should stand on {_SORTING_BOX_WHEELS} wheels")
    rest = -min(lowest)
    box = mjcf_geom(str(world_mjcf_path()), SORTING_BOX_BODY)
    lid = rest + mjcf_vector(box, "pos")[2] + mjcf_vector(box, "size")[2]
    return round(rest, 9), round(lid, 9)


def sorting_box_rest_height() -> float:
    return sorting_box_geometry()[0]


def sorting_box_top() -> float:
    """Height of the sorting box's lid above the ground (where the bag lies in static / dts)."""
    return sorting_box_geometry()[1]


@lru_cache(maxsize=1)
def distractor_geometry() -> dict[str, tuple[float, float]]:
    """Per distractor body (``distractor_*``, in the world's order): (height of its origin when
    it rests on the ground, radius of a vertical cylinder round its origin that holds it)."""
    import xml.etree.ElementTree as ET

    root = ET.parse(world_mjcf_path()).getroot()
    out: dict[str, tuple[float, float]] = {}
    for body in root.iter("body"):
        name = body.get("name", "")
        if not name.startswith(DISTRACTOR_PREFIX):
            continue
        lowest, radius = [], []
        for g in body.findall("geom"):
            kind, size = g.get("type", "sphere"), [float(v) for v in g.get("size").split()]
            if g.get("fromto"):  # a capsule between two points
                f = [float(v) for v in g.get("fromto").split()]
                lowest.append(min(f[2], f[5]) - size[0])
                radius.append(max(np.hypot(f[0], f[1]), np.hypot(f[3], f[4])) + size[0])
                continue
            x, y, z = (float(v) for v in g.get("pos", "0 0 0").split())
            if kind in ("box", "ellipsoid"):
                hx, hy, hz = size
            elif kind in ("cylinder", "capsule"):
                hx = hy = size[0]
                hz = size[1] + (size[0] if kind == "capsule" else 0.0)
            else:  # sphere
                hx = hy = hz = size[0]
            lowest.append(z - hz)
            radius.append(float(np.hypot(abs(x) + hx, abs(y) + hy)))
        out[name] = (round(-min(lowest), 9), round(max(radius), 9))
    return out
