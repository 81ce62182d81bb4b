"""Draw one state's RViz MarkerArray with matplotlib (RViz itself is not available here).

``python -m grasp_eval.draw_markers --scenario dts --seed 0 -o results/markers.png`` sets up the
scenario's first state, builds exactly the MarkerArray sim_bridge publishes on ``sim/markers``
(sim_bridge.markers.marker_array) and the camera frustum jtp publishes on ``jtp/markers``
(jtp_planner.visuals), and draws the messages' cubes, spheres, cylinders and line lists in
base_link. README "RViz" shows the picture.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from quadruped_grasp import names
from quadruped_grasp.frames import matrix_from_quaternion_xyzw


def _pose(marker) -> tuple[np.ndarray, np.ndarray]:
    p, o = marker.pose.position, marker.pose.orientation
    return np.array([p.x, p.y, p.z]), matrix_from_quaternion_xyzw([o.x, o.y, o.z, o.w])


def draw(ax, markers, limits: float = 1.6) -> int:
    """Draw visualization_msgs Markers (CUBE, SPHERE, CYLINDER, LINE_LIST) on a 3-D axis;
    markers farther than ``limits`` from the origin are left out (the ground's 20 m box is
    drawn clipped). Returns how many were drawn."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection
    from visualization_msgs.msg import Marker

    drawn = 0
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 16), np.linspace(0, np.pi, 9))
    for m in markers:
        pos, rot = _pose(m)
        colour = (m.color.r, m.color.g, m.color.b, max(m.color.a, 0.15))
        scale = np.array([m.scale.x, m.scale.y, m.scale.z]) / 2.0
        if m.type == Marker.CUBE:
            if scale.max() > limits:  # the ground, a 20 m slab: clipped, see-through
                scale = np.minimum(scale, limits)
                colour = (*colour[:3], 0.12)
            corners = (
                np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
                * scale
            )
            pts = pos + corners @ rot.T
            faces = [
                [0, 1, 3, 2],
                [4, 5, 7, 6],
                [0, 1, 5, 4],
                [2, 3, 7, 6],
                [0, 2, 6, 4],
                [1, 3, 7, 5],
            ]
            ax.add_collection3d(
                Poly3DCollection(
                    [pts[f] for f in faces], facecolor=colour, edgecolor="k", linewidth=0.2
                )
            )
        elif m.type in (Marker.SPHERE, Marker.CYLINDER):
            if m.type == Marker.SPHERE:
                local = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], -1)
            else:
                z = np.linspace(-1, 1, 9)[:, None] * np.ones_like(u)
                local = np.stack([np.cos(u), np.sin(u), z], -1)
            pts = pos + (local * scale) @ rot.T
            ax.plot_surface(pts[..., 0], pts[..., 1], pts[..., 2], color=colour, linewidth=0)
        elif m.type == Marker.LINE_LIST:
            pts = np.array([[p.x, p.y, p.z] for p in m.points])
            for a, b in zip(pts[0::2], pts[1::2], strict=True):
                ax.plot(*np.stack([a, b]).T, color=colour[:3], linewidth=1.0)
        else:
            continue
        drawn += 1
    return drawn


def main(argv=None) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import mujoco
    from builtin_interfaces.msg import Time
    from visualization_msgs.msg import Marker

    from jtp_planner.kinematics import ArmKinematics
    from jtp_planner.visuals import PlanVisuals
    from quadruped_grasp.camera import camera_fovy_deg
    from sim_bridge.markers import SceneMarkers, marker_array
    from sim_bridge.scenarios import make_scenario
    from sim_bridge.simulation import SimConfig, Simulation

    parser = argparse.ArgumentParser(prog="draw_markers", description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="dts")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("-o", "--output", type=Path, default=Path("results/markers.png"))
    args = parser.parse_args(argv)
    sim = Simulation(SimConfig())
    sim.reset(make_scenario(args.scenario, args.seed).layout)
    mujoco.mj_kinematics(sim.model, sim.data)
    scene = marker_array(SceneMarkers(sim.model).shapes(sim.data), Time())
    theta = np.array(
        [
            sim.joint_state().position[list(sim.joint_state().names).index(j)]
            for j in names.ARM_JOINTS
        ]
    )
    visuals = PlanVisuals(ArmKinematics(), camera_fovy_deg(), 4.0 / 3.0)
    frustum = Marker(type=Marker.LINE_LIST)
    frustum.pose.orientation.w = 1.0
    frustum.color.r, frustum.color.g, frustum.color.b, frustum.color.a = 0.2, 0.6, 1.0, 1.0
    for p in visuals.frustum_segments(theta):
        frustum.points.append(type(frustum.pose.position)(x=p[0], y=p[1], z=p[2]))
    fig = plt.figure(figsize=(8, 6))
    ax = fig.add_subplot(projection="3d")
    n = draw(ax, [*scene.markers, frustum])
    ax.set_xlim(-1.0, 2.0)
    ax.set_ylim(-1.5, 1.5)
    ax.set_zlim(-1.0, 1.0)
    ax.set_box_aspect((3, 3, 2))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.view_init(elev=22, azim=-130)
    ax.set_title(
        f"sim/markers + jtp frustum, {args.scenario} seed {args.seed}, t = 0, in base_link "
        f"({n} markers)",
        fontsize=9,
    )
    args.output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.output, dpi=110, bbox_inches="tight")
    print(f"wrote {args.output} ({n} markers)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
