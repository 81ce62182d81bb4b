"""The robot's URDF, generated from the MJCF the simulator runs (one description of the robot).

``python -m sim_bridge.urdf_export [-o models/robot/sdu150.urdf]`` writes it; the shipped file is
checked against a fresh export and its forward kinematics against MuJoCo's
(test/test_urdf.py), so a real-ROS user can run robot_state_publisher on ``/joint_states`` with
it. sim_bridge publishes that file as ``robot_description`` (transient local).

What the export does: every body under ``base_link`` becomes a link, joined to its parent by its
MJCF joint (hinge -> revolute, slide -> prismatic, with axis, range, the actuator's force range
as effort and the ``velocity_limit/JOINT`` numeric as velocity) or by a fixed joint; the
free joint of ``base_link`` is the URDF root (not a joint). Sites become fixed links (ee_link,
wrist_camera, the feet); below wrist_camera hang the camera's frames as realsense-ros names
them: ``camera_link`` (REP-103 body frame, +X forward) and under it
``camera_color_optical_frame`` and ``camera_depth_optical_frame`` (REP-103 optical), one pose
in the sim, whose depth is rendered with the colour.
The mirrored finger mimics ``gripper_joint``. Geoms become visuals: box, sphere, cylinder, and
a capsule as its cylinder plus two end spheres (URDF has no capsule).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from xml.sax.saxutils import quoteattr

import mujoco
import numpy as np

from quadruped_grasp import names
from quadruped_grasp.frames import BODY_R_OPTICAL, WRIST_CAMERA_R_CAMERA_LINK
from quadruped_grasp.leg_kinematics import rpy_from_rotation
from quadruped_grasp.robot_model import mjcf_velocity_limits, robot_mjcf_path, robot_urdf_path

ROBOT_NAME = "sdu150"
DEFAULT_URDF = robot_urdf_path()  # the shipped export (source or share)
MIMIC = {"gripper_mimic_joint": "gripper_joint"}  # the MJCF's equality constraint


def _num(x: float) -> str:
    return f"{float(x):.9g}" if abs(x) > 1e-12 else "0"


def _origin(position, rotation) -> str:
    xyz = " ".join(_num(v) for v in position)
    rpy = " ".join(_num(v) for v in rpy_from_rotation(rotation))
    return f'<origin xyz="{xyz}" rpy="{rpy}"/>'


def _quat_matrix(wxyz) -> np.ndarray:
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.asarray(wxyz, dtype=float))
    return m.reshape(3, 3)


def geom_rgba(model: mujoco.MjModel, g: int) -> np.ndarray:
    rgba = model.geom_rgba[g]
    if model.geom_matid[g] >= 0 and np.allclose(rgba, [0.5, 0.5, 0.5, 1.0]):
        rgba = model.mat_rgba[model.geom_matid[g]]
    return rgba


def geom_shapes(
    model: mujoco.MjModel, g: int
) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
    """Shapes of geom ``g`` that URDF and RViz markers can draw: (kind, extents, position,
    rotation) in its body; kind box (extents: full sizes), sphere (diameter x 3) or cylinder
    (diameter, diameter, length), a capsule as its cylinder and two end spheres, a plane as a
    1 mm box. Empty for meshes and heightfields."""
    kind, size = int(model.geom_type[g]), model.geom_size[g]
    pos, rot = model.geom_pos[g].copy(), _quat_matrix(model.geom_quat[g])
    t = mujoco.mjtGeom
    if kind == t.mjGEOM_BOX:
        return [("box", 2.0 * size, pos, rot)]
    if kind == t.mjGEOM_PLANE:  # size 0: infinite; drawn 20 m across
        half = [v if v > 0 else 10.0 for v in size[:2]]
        return [("box", np.array([2 * half[0], 2 * half[1], 0.001]), pos - rot[:, 2] * 5e-4, rot)]
    if kind == t.mjGEOM_SPHERE:
        return [("sphere", np.full(3, 2.0 * size[0]), pos, rot)]
    if kind in (t.mjGEOM_CYLINDER, t.mjGEOM_CAPSULE):
        shapes = [("cylinder", np.array([2 * size[0], 2 * size[0], 2 * size[1]]), pos, rot)]
        if kind == t.mjGEOM_CAPSULE:
            for end in (-1.0, 1.0):
                centre = pos + rot[:, 2] * size[1] * end
                shapes.append(("sphere", np.full(3, 2.0 * size[0]), centre, rot))
        return shapes
    return []


def _urdf_geometry(kind: str, extents: np.ndarray) -> str:
    if kind == "box":
        return f'<box size="{" ".join(_num(v) for v in extents)}"/>'
    if kind == "sphere":
        return f'<sphere radius="{_num(extents[0] / 2)}"/>'
    return f'<cylinder radius="{_num(extents[0] / 2)}" length="{_num(extents[2])}"/>'


def _actuator_force(model: mujoco.MjModel, j: int) -> float | None:
    if model.jnt_actfrclimited[j]:
        return float(max(abs(v) for v in model.jnt_actfrcrange[j]))
    return None


def mjcf_to_urdf(mjcf_path: str | Path | None = None) -> str:
    """The URDF text of the robot in ``mjcf_path`` (default: the shipped MJCF)."""
    path = Path(mjcf_path or robot_mjcf_path())
    model = mujoco.MjModel.from_xml_path(str(path))
    velocity = mjcf_velocity_limits(str(path))
    root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, names.BASE_FRAME)
    if root < 0:
        raise ValueError(f"{path}: no body named {names.BASE_FRAME}")
    out = [
        '<?xml version="1.0"?>',
        f"<!-- Generated by python -m sim_bridge.urdf_export from {path.name}; do not edit. -->",
        f'<robot name="{ROBOT_NAME}">',
    ]
    materials: dict[tuple, str] = {}

    def body_name(b: int) -> str:
        return mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)

    def link(name: str, body: int | None, frame_offset: np.ndarray) -> None:
        """A link; ``frame_offset``: the link frame's origin in the body (a joint's anchor)."""
        out.append(f"  <link name={quoteattr(name)}>")
        if body is not None:
            for g in range(model.ngeom):
                if model.geom_bodyid[g] != body:
                    continue
                rgba = tuple(round(float(c), 4) for c in geom_rgba(model, g))
                mat = materials.setdefault(rgba, f"mat_{len(materials)}")
                if int(model.geom_type[g]) == mujoco.mjtGeom.mjGEOM_PLANE:
                    continue  # the robot has none; a plane is the world's
                for kind, extents, pos, rot in geom_shapes(model, g):
                    out.extend(
                        [
                            "    <visual>",
                            f"      {_origin(pos - frame_offset, rot)}",
                            f"      <geometry>{_urdf_geometry(kind, extents)}</geometry>",
                            f'      <material name="{mat}"><color rgba="'
                            + " ".join(_num(c) for c in rgba)
                            + '"/></material>',
                            "    </visual>",
                        ]
                    )
            mass = float(model.body_mass[body])
            if mass > 0:
                inertia = model.body_inertia[body]
                ipos = model.body_ipos[body] - frame_offset
                irot = _quat_matrix(model.body_iquat[body])
                out.extend(
                    [
                        "    <inertial>",
                        f"      {_origin(ipos, irot)}",
                        f'      <mass value="{_num(mass)}"/>',
                        f'      <inertia ixx="{_num(inertia[0])}" ixy="0" ixz="0" '
                        f'iyy="{_num(inertia[1])}" iyz="0" izz="{_num(inertia[2])}"/>',
                        "    </inertial>",
                    ]
                )
        out.append("  </link>")

    def fixed(parent: str, child: str, pos, rot) -> None:
        out.extend(
            [
                f'  <joint name={quoteattr(child + "_fixed")} type="fixed">',
                f"    <parent link={quoteattr(parent)}/><child link={quoteattr(child)}/>",
                f"    {_origin(pos, rot)}",
                "  </joint>",
            ]
        )

    offsets = {root: np.zeros(3)}  # each body's link-frame origin in the body

    def sites(body: int) -> None:
        for s in range(model.nsite):
            if model.site_bodyid[s] != body:
                continue
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SITE, s)
            link(name, None, np.zeros(3))
            rot = _quat_matrix(model.site_quat[s])
            fixed(body_name(body), name, model.site_pos[s] - offsets[body], rot)
            if name == names.WRIST_CAMERA_FRAME:
                link(names.CAMERA_FRAME, None, np.zeros(3))
                fixed(name, names.CAMERA_FRAME, np.zeros(3), WRIST_CAMERA_R_CAMERA_LINK)
                for optical in (names.CAMERA_OPTICAL_FRAME, names.DEPTH_OPTICAL_FRAME):
                    link(optical, None, np.zeros(3))
                    fixed(names.CAMERA_FRAME, optical, np.zeros(3), BODY_R_OPTICAL)

    link(names.BASE_FRAME, root, offsets[root])
    sites(root)
    for b in range(model.nbody):
        # bodies in tree order: a parent is always written before its children
        parent = int(model.body_parentid[b])
        if b == root or parent not in offsets:
            continue
        joints = [j for j in range(model.njnt) if model.jnt_bodyid[j] == b]
        if len(joints) > 1:
            raise ValueError(f"{path}: body {body_name(b)} has {len(joints)} joints (URDF: one)")
        anchor = model.jnt_pos[joints[0]].copy() if joints else np.zeros(3)
        offsets[b] = anchor
        name = body_name(b)
        link(name, b, anchor)
        rot = _quat_matrix(model.body_quat[b])
        origin = model.body_pos[b] - offsets[parent] + rot @ anchor
        if not joints:
            fixed(body_name(parent), name, origin, rot)
        else:
            j = joints[0]
            jname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
            kinds = {
                int(mujoco.mjtJoint.mjJNT_HINGE): "revolute",
                int(mujoco.mjtJoint.mjJNT_SLIDE): "prismatic",
            }
            kind = kinds.get(int(model.jnt_type[j]))
            if kind is None:
                raise ValueError(f"{path}: joint {jname} is neither a hinge nor a slide")
            lo, hi = model.jnt_range[j] if model.jnt_limited[j] else (-np.pi, np.pi)
            effort = _actuator_force(model, j)
            effort = effort if effort is not None else 0.0
            vel = velocity.get(jname, velocity.get(MIMIC.get(jname, ""), 0.0))
            out.extend(
                [
                    f'  <joint name={quoteattr(jname)} type="{kind}">',
                    f"    <parent link={quoteattr(body_name(parent))}/><child link={quoteattr(name)}/>",
                    f"    {_origin(origin, rot)}",
                    f'    <axis xyz="{" ".join(_num(v) for v in model.jnt_axis[j])}"/>',
                    f'    <limit lower="{_num(lo)}" upper="{_num(hi)}" effort="{_num(effort)}" '
                    f'velocity="{_num(vel)}"/>',
                ]
            )
            if jname in MIMIC:
                out.append(f'    <mimic joint="{MIMIC[jname]}" multiplier="1" offset="0"/>')
            out.append("  </joint>")
        sites(b)
    out.append("</robot>")
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="urdf_export", description=__doc__.split("\n\n")[0])
    parser.add_argument("--mjcf", type=Path, help="MJCF file (default: the shipped robot)")
    parser.add_argument("-o", "--output", type=Path, help=f"write here (e.g. {DEFAULT_URDF})")
    args = parser.parse_args(argv)
    text = mjcf_to_urdf(args.mjcf)
    if args.output:
        args.output.write_text(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
