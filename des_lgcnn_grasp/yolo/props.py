"""The objects of the detector's scenes: one mocap body per object slot of an MJCF scene.

The supply bag (the world's ``target_bag``: 0.25 x 0.15 x 0.12 m, ``camo.png``), the wheeled
sorting box, the labelled distractors (toolbox, bottle, ball, crate) and unlabelled clutter
(random primitives, some in the camouflage, so texture alone is not enough). Sizes are drawn
when the model is built; :class:`des_lgcnn_grasp.yolo.data.SceneGenerator` places, colours
and parks (out of view) the bodies per image.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadruped_grasp.world_model import (
    sorting_box_rest_height,
    sorting_box_top,
    target_half_size,
)

from ..datasets.scene import MjcfScene, fmt

BAG_HALF_SIZE = target_half_size()  # world.xml target_bag
SORTING_BOX_TOP = sorting_box_top()  # world.xml: lid height above the ground
CLUTTER = -1  # the class id of unlabelled objects
PARK = np.array([0.0, 0.0, -50.0])  # below the ground plane: never visible

# Colour schemes of the props (RGB bases, drawn from and jittered per image); other props
# take a random colour.
COLOURS: dict[str, np.ndarray] = {
    "toolbox": np.array(
        [[0.75, 0.1, 0.1], [0.1, 0.25, 0.7], [0.15, 0.15, 0.17], [0.85, 0.62, 0.05]]
        + [[0.5, 0.5, 0.53], [0.1, 0.45, 0.15], [0.9, 0.35, 0.05]]
    ),
    "bottle": np.array(
        [[0.15, 0.5, 0.2], [0.2, 0.4, 0.85], [0.8, 0.85, 0.9], [0.45, 0.25, 0.1], [0.9, 0.9, 0.9]]
    ),
    "crate": np.array(
        [[0.55, 0.38, 0.2], [0.62, 0.45, 0.26], [0.45, 0.3, 0.15], [0.1, 0.3, 0.6]]
        + [[0.2, 0.2, 0.2], [0.15, 0.45, 0.2], [0.7, 0.15, 0.1]]
    ),
    "sorting_box": np.array(
        [[0.15, 0.35, 0.65]] * 4 + [[0.35, 0.38, 0.33]] * 2 + [[0.2, 0.5, 0.3], [0.6, 0.2, 0.2]]
    ),
}


@dataclass(frozen=True)
class Instance:
    """One object slot of the model: a mocap body and the geoms that draw it."""

    name: str
    class_id: int  # index into data.CLASS_NAMES, CLUTTER for unlabelled
    radius: float  # footprint circle for non-overlapping placement
    rest_z: float  # body origin height when standing on the ground
    top_z: float  # highest point above the body origin (standing)
    lying_z: float | None = None  # origin height when lying on its side (bottles)
    colour: str = "random"  # colour scheme name, see COLOURS
    accent_geoms: tuple[str, ...] = ()  # coloured separately (handles, caps)
    geoms: tuple[str, ...] = ()


Geoms = list[tuple[str, dict[str, str]]]  # (geom name suffix, MJCF attributes)


class PropBuilder:
    """Adds the object slots to a scene, drawing their sizes from ``rng``."""

    def __init__(self, scene: MjcfScene, rng: np.random.Generator):
        self.scene = scene
        self.rng = rng
        self.instances: list[Instance] = []

    def u(self, lo: float, hi: float) -> float:
        return float(self.rng.uniform(lo, hi))

    def _body(self, name: str, geoms: Geoms, **inst) -> None:
        body = self.scene.body(name, mocap="true", pos=fmt(PARK, ".5g"))
        names = []
        for suffix, attrs in geoms:
            gname = f"{name}/{suffix}"
            names.append(gname)
            self.scene.geom(gname, body, contype="0", conaffinity="0", **attrs)
        accents = tuple(f"{name}/{s}" for s in inst.pop("accents", ()))
        self.instances.append(Instance(name, geoms=tuple(names), accent_geoms=accents, **inst))

    def supply_bag(self, k: int) -> None:
        hx, hy, hz = BAG_HALF_SIZE
        ridge = f"{-hx + 0.01} 0 {hz + 0.002} {hx - 0.01} 0 {hz + 0.002}"
        self._body(
            f"supply_bag{k}",
            [
                ("box", {"type": "box", "size": fmt(BAG_HALF_SIZE, ".5g"), "material": "camo"}),
                (
                    "ridge",
                    {"type": "capsule", "size": "0.012", "fromto": ridge, "material": "camo"},
                ),
            ],
            class_id=0,
            radius=math.hypot(hx, hy),
            rest_z=hz,
            top_z=hz + 0.014,
            colour="camo",
        )

    def sorting_box(self) -> None:
        geoms: Geoms = [
            (
                "body",
                {"type": "box", "size": "0.3 0.22 0.12", "pos": "0 0 0.03", "material": "plastic"},
            ),
        ]
        for i, (x, y) in enumerate([(0.25, 0.17), (0.25, -0.17), (-0.25, 0.17), (-0.25, -0.17)]):
            geoms.append((f"wheel{i}", {"type": "sphere", "size": "0.04", "pos": f"{x} {y} -0.12"}))
        self._body(
            "sorting_box",
            geoms,
            class_id=1,
            radius=math.hypot(0.3, 0.22),
            rest_z=sorting_box_rest_height(),
            top_z=SORTING_BOX_TOP - sorting_box_rest_height(),
            colour="sorting_box",
            accents=tuple(f"wheel{i}" for i in range(4)),
        )

    def toolbox(self, k: int) -> None:
        lx, ly, lz = self.u(0.15, 0.25), self.u(0.08, 0.13), self.u(0.06, 0.11)
        hh = self.u(0.03, 0.06)  # handle height above the lid
        mat = {"material": "plastic" if self.rng.random() < 0.5 else "matte"}
        box = {"type": "box"}
        geoms: Geoms = [
            (
                "body",
                {**box, "size": fmt([lx, ly, lz * 0.8], ".5g"), "pos": f"0 0 {-lz * 0.2}", **mat},
            ),
            (
                "lid",
                {
                    **box,
                    "size": fmt([lx * 1.02, ly * 1.02, lz * 0.2], ".5g"),
                    "pos": f"0 0 {lz * 0.8}",
                    **mat,
                },
            ),
            (
                "post0",
                {
                    "type": "cylinder",
                    "size": f"0.008 {hh / 2}",
                    "pos": f"{lx * 0.5} 0 {lz + hh / 2}",
                },
            ),
            (
                "post1",
                {
                    "type": "cylinder",
                    "size": f"0.008 {hh / 2}",
                    "pos": f"{-lx * 0.5} 0 {lz + hh / 2}",
                },
            ),
            (
                "handle",
                {
                    "type": "capsule",
                    "size": "0.012",
                    "fromto": f"{-lx * 0.5} 0 {lz + hh} {lx * 0.5} 0 {lz + hh}",
                },
            ),
            (
                "latch0",
                {**box, "size": "0.015 0.004 0.02", "pos": f"{lx * 0.5} {ly * 1.03} {lz * 0.6}"},
            ),
            (
                "latch1",
                {**box, "size": "0.015 0.004 0.02", "pos": f"{-lx * 0.5} {ly * 1.03} {lz * 0.6}"},
            ),
        ]
        self._body(
            f"toolbox{k}",
            geoms,
            class_id=2,
            radius=math.hypot(lx, ly),
            rest_z=lz,
            top_z=lz + hh + 0.012,
            colour="toolbox",
            accents=("post0", "post1", "handle", "latch0", "latch1"),
        )

    def bottle(self, k: int) -> None:
        r, h = self.u(0.028, 0.05), self.u(0.07, 0.13)  # body radius, half-length
        nr, nh = r * self.u(0.35, 0.5), self.u(0.015, 0.03)
        mat = {"material": "plastic"}
        geoms: Geoms = [
            ("body", {"type": "cylinder", "size": f"{r} {h}", **mat}),
            (
                "shoulder",
                {"type": "ellipsoid", "size": f"{r} {r} {r * 0.6}", "pos": f"0 0 {h}", **mat},
            ),
            (
                "neck",
                {"type": "cylinder", "size": f"{nr} {nh}", "pos": f"0 0 {h + r * 0.5 + nh}", **mat},
            ),
            (
                "cap",
                {
                    "type": "cylinder",
                    "size": f"{nr * 1.15} 0.01",
                    "pos": f"0 0 {h + r * 0.5 + 2 * nh}",
                },
            ),
        ]
        top = h + r * 0.5 + 2 * nh + 0.01
        self._body(
            f"bottle{k}",
            geoms,
            class_id=3,
            radius=top,
            rest_z=h,
            top_z=top,
            lying_z=r,
            colour="bottle",
            accents=("cap",),
        )

    def ball(self, k: int) -> None:
        r = self.u(0.035, 0.12)
        mat = {"material": "plastic" if self.rng.random() < 0.6 else "matte"}
        geoms: Geoms = [("ball", {"type": "sphere", "size": f"{r}", **mat})]
        if self.rng.random() < 0.5:  # a stripe, like a sports ball
            geoms.append(("stripe", {"type": "cylinder", "size": f"{r * 1.003} {r * 0.12}", **mat}))
        accents = ("stripe",) if len(geoms) == 2 else ()
        self._body(
            f"ball{k}",
            geoms,
            class_id=4,
            radius=r,
            rest_z=r,
            top_z=r,
            colour="random",
            accents=accents,
        )

    def crate(self, k: int) -> None:
        lx, ly, lz = self.u(0.17, 0.28), self.u(0.12, 0.2), self.u(0.09, 0.15)
        t, mat = 0.01, {"type": "box", "material": "matte"}
        geoms: Geoms = [("floor", {**mat, "size": f"{lx} {ly} {t}", "pos": f"0 0 {-lz + t}"})]
        nslat = int(self.rng.integers(2, 4))
        gap = 2 * lz / nslat
        for i in range(nslat):  # horizontal slats with gaps on all four walls
            z = -lz + gap * (i + 0.5)
            sh = gap * 0.32
            geoms += [
                (f"sx{i}a", {**mat, "size": f"{lx} {t} {sh}", "pos": f"0 {ly - t} {z}"}),
                (f"sx{i}b", {**mat, "size": f"{lx} {t} {sh}", "pos": f"0 {-ly + t} {z}"}),
                (f"sy{i}a", {**mat, "size": f"{t} {ly} {sh}", "pos": f"{lx - t} 0 {z}"}),
                (f"sy{i}b", {**mat, "size": f"{t} {ly} {sh}", "pos": f"{-lx + t} 0 {z}"}),
            ]
        for i, (sx, sy) in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)]):  # corner posts
            pos = f"{sx * (lx - 0.015)} {sy * (ly - 0.015)} 0"
            geoms.append((f"post{i}", {**mat, "size": f"0.015 0.015 {lz}", "pos": pos}))
        self._body(
            f"crate{k}",
            geoms,
            class_id=5,
            radius=math.hypot(lx, ly),
            rest_z=lz,
            top_z=lz,
            colour="crate",
        )

    def clutter(self, k: int) -> None:
        kind = self.rng.choice(["box", "cylinder", "capsule", "ellipsoid", "sheet", "sphere"])
        # Camouflage only on shapes unlike the bag: a camo box would be an unlabelled bag.
        camo = kind != "box" and self.rng.random() < 0.25
        mat = "camo" if camo else "matte"
        a, b, c = self.u(0.02, 0.15), self.u(0.02, 0.15), self.u(0.015, 0.1)
        if kind == "box":
            attrs, rz, rad = {"type": "box", "size": f"{a} {b} {c}"}, c, math.hypot(a, b)
        elif kind == "sheet":  # a flat mat or tarp on the ground
            a, b = self.u(0.1, 0.35), self.u(0.1, 0.35)
            attrs, rz, rad = {"type": "box", "size": f"{a} {b} 0.004"}, 0.004, math.hypot(a, b)
        elif kind == "cylinder":
            attrs, rz, rad = {"type": "cylinder", "size": f"{a * 0.7} {c}"}, c, a * 0.7
        elif kind == "capsule":  # lying along x
            attrs = {"type": "capsule", "size": f"{c * 0.6}", "fromto": f"{-a} 0 0 {a} 0 0"}
            rz, rad = c * 0.6, a + c * 0.6
        elif kind == "ellipsoid":
            attrs, rz, rad = {"type": "ellipsoid", "size": f"{a} {b} {c}"}, c, max(a, b)
        else:
            attrs, rz, rad = {"type": "sphere", "size": f"{c}"}, c, c
        self._body(
            f"clutter{k}",
            [("geom", {**attrs, "material": mat})],
            class_id=CLUTTER,
            radius=rad,
            rest_z=rz,
            top_z=rz,
            colour="camo" if camo else "random",
        )

    def add_all(self, bag_slots: int, slots: dict[str, int]) -> list[Instance]:
        """``bag_slots`` bags, the sorting box, then ``slots[kind]`` objects of each kind."""
        for k in range(bag_slots):
            self.supply_bag(k)
        self.sorting_box()
        makers = {
            "toolbox": self.toolbox,
            "bottle": self.bottle,
            "ball": self.ball,
            "crate": self.crate,
            "clutter": self.clutter,
        }
        for kind, n in slots.items():
            maker = makers.get(kind)
            if maker is None:
                raise ValueError(f"unknown slot kind '{kind}' (expected {', '.join(makers)})")
            for k in range(n):
                maker(k)
        return self.instances
