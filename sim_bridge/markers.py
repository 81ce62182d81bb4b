"""The simulated world and robot as RViz markers (visualization_msgs/MarkerArray, ``sim/markers``).

Every geom the simulator collides or renders (the robot's links, the ground, the target and
the props) becomes a marker in ``base_link``: tf cannot be published from the PyPI graph
(tf2_msgs is not on PyPI), so a single frame lets RViz draw the scene with its fixed frame set
to ``base_link`` and nothing else. The shapes are the URDF's (sim_bridge.urdf_export.geom_shapes).
Ground truth, for visualisation only: no control node reads it.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from quadruped_grasp import names
from quadruped_grasp.frames import quaternion_xyzw_from_matrix
from sim_bridge.urdf_export import geom_rgba, geom_shapes

MARKER_NAMESPACES = ("robot", "world")


@dataclass(frozen=True)
class MarkerShape:
    """One marker: a shape of a geom, posed in base_link."""

    id: int
    ns: str  # "robot" (a body under base_link) or "world"
    geom: int  # MuJoCo geom id
    kind: str  # box, sphere, cylinder
    extents: np.ndarray  # full sizes along the shape's axes (m)
    position: np.ndarray  # in base_link
    rotation: np.ndarray  # in base_link
    rgba: np.ndarray


class SceneMarkers:
    """Marker shapes of every drawable geom of ``model``, posed from ``data``."""

    def __init__(self, model: mujoco.MjModel, base_body: str = names.BASE_FRAME):
        self.model = model
        self.base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, base_body)
        if self.base < 0:
            raise ValueError(f"no body named {base_body}")
        robot = {self.base}
        for b in range(model.nbody):  # bodies come after their parents
            if int(model.body_parentid[b]) in robot:
                robot.add(b)
        self._shapes = []  # (geom, ns, kind, extents, pos in geom's body, rot in body)
        for g in range(model.ngeom):
            ns = "robot" if int(model.geom_bodyid[g]) in robot else "world"
            for kind, extents, pos, rot in geom_shapes(model, g):
                self._shapes.append((g, ns, kind, extents, pos, rot))

    def shapes(self, data: mujoco.MjData) -> list[MarkerShape]:
        """The markers at ``data``'s state (its kinematics must be current: after a step or
        mj_kinematics)."""
        m = self.model
        base_p = data.xpos[self.base]
        base_r = data.xmat[self.base].reshape(3, 3)
        out = []
        for k, (g, ns, kind, extents, pos, rot) in enumerate(self._shapes):
            b = int(m.geom_bodyid[g])
            body_r = data.xmat[b].reshape(3, 3)
            world_p = data.xpos[b] + body_r @ pos
            world_r = body_r @ rot
            out.append(
                MarkerShape(
                    id=k,
                    ns=ns,
                    geom=g,
                    kind=kind,
                    extents=np.asarray(extents, dtype=float),
                    position=base_r.T @ (world_p - base_p),
                    rotation=base_r.T @ world_r,
                    rgba=np.asarray(geom_rgba(m, g), dtype=float),
                )
            )
        return out


def surface_points(shape: MarkerShape, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points on the surface of a marker shape, in the shape's parent frame."""
    e = shape.extents / 2.0
    if shape.kind == "sphere":
        d = rng.normal(size=(n, 3))
        local = d / np.linalg.norm(d, axis=1, keepdims=True) * e[0]
    elif shape.kind == "box":
        local = rng.uniform(-1, 1, size=(n, 3)) * e
        axis = rng.integers(0, 3, n)
        local[np.arange(n), axis] = np.sign(rng.uniform(-1, 1, n)) * e[axis]
    else:  # cylinder along z: side and caps by area
        side = 2 * np.pi * e[0] * 2 * e[2]
        caps = 2 * np.pi * e[0] ** 2
        on_side = rng.uniform(size=n) < side / (side + caps)
        phi = rng.uniform(0, 2 * np.pi, n)
        r = np.where(on_side, e[0], e[0] * np.sqrt(rng.uniform(size=n)))
        z = np.where(on_side, rng.uniform(-e[2], e[2], n), np.sign(rng.uniform(-1, 1, n)) * e[2])
        local = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)
    return shape.position + local @ shape.rotation.T


def marker_array(shapes: list[MarkerShape], stamp, frame_id: str = names.BASE_FRAME):
    """visualization_msgs/MarkerArray of ``shapes`` (ADD, so each id is replaced in place)."""
    from visualization_msgs.msg import Marker, MarkerArray

    kinds = {"box": Marker.CUBE, "sphere": Marker.SPHERE, "cylinder": Marker.CYLINDER}
    out = MarkerArray()
    for s in shapes:
        m = Marker()
        m.header.stamp = stamp
        m.header.frame_id = frame_id
        m.ns, m.id, m.type, m.action = s.ns, s.id, kinds[s.kind], Marker.ADD
        m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in s.position)
        qx, qy, qz, qw = quaternion_xyzw_from_matrix(s.rotation)
        m.pose.orientation.x, m.pose.orientation.y = float(qx), float(qy)
        m.pose.orientation.z, m.pose.orientation.w = float(qz), float(qw)
        m.scale.x, m.scale.y, m.scale.z = (float(v) for v in s.extents)
        m.color.r, m.color.g, m.color.b, m.color.a = (float(v) for v in s.rgba)
        m.frame_locked = True
        out.markers.append(m)
    return out
