"""The catalogue of synthetic objects: primitive parts resting on the table (z = 0).

A fixed seed (:data:`CATALOGUE_SEED`) makes the catalogue the same for every generated set, so
the object-wise split holds out the same objects whatever ``--seed`` a set was generated with:
instance ``i`` of each family is held out when ``i % 5 == 4`` (20 %).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

CATALOGUE_SEED = 20240611
INSTANCES_PER_FAMILY = 15
HALF_PI = np.pi / 2


@dataclass(frozen=True)
class Part:
    """One MuJoCo geom: ``kind`` box/cylinder/capsule/sphere/ellipsoid, MuJoCo ``size``
    (half sizes), position in the object frame and ``euler`` (xyz, radians). ``group`` picks
    the colour (two-tone objects use 0 and 1)."""

    kind: str
    size: tuple[float, ...]
    pos: tuple[float, float, float]
    euler: tuple[float, float, float] = (0.0, 0.0, 0.0)
    group: int = 0


@dataclass(frozen=True)
class ObjectSpec:
    object_id: str
    family: str
    parts: tuple[Part, ...]
    heldout: bool

    @property
    def radius_xy(self) -> float:
        """Radius of a vertical cylinder around the object frame's z axis that holds it."""
        return max(
            float(np.hypot(abs(p.pos[0]) + hx, abs(p.pos[1]) + hy))
            for p in self.parts
            for hx, hy in [_footprint(p)]
        )

    @property
    def height(self) -> float:
        return max(_top(p) for p in self.parts)


def _lying(p: Part) -> bool:
    return p.euler != (0.0, 0.0, 0.0)


def _footprint(p: Part) -> tuple[float, float]:
    """Half extents in x and y of a part (parts are axis-aligned in the object frame)."""
    if p.kind == "box":
        return p.size[0], p.size[1]
    if p.kind in ("cylinder", "capsule"):
        r, hl = p.size[0], p.size[1] + (p.size[0] if p.kind == "capsule" else 0.0)
        if not _lying(p):
            return r, r
        return (hl, r) if p.euler == LYING_X else (r, hl)
    if p.kind == "ellipsoid":
        return p.size[0], p.size[1]
    return p.size[0], p.size[0]


def _top(p: Part) -> float:
    z = p.pos[2]
    if p.kind == "box":
        return z + p.size[2]
    if p.kind in ("cylinder", "capsule"):
        if _lying(p):
            return z + p.size[0]
        return z + p.size[1] + (p.size[0] if p.kind == "capsule" else 0.0)
    if p.kind == "ellipsoid":
        return z + p.size[2]
    return z + p.size[0]


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


LYING_X = (0.0, HALF_PI, 0.0)  # cylinder/capsule axis along the object's x
LYING_Y = (HALF_PI, 0.0, 0.0)


def _box(rng):
    a = _u(rng, 0.03, 0.12)
    b = _u(rng, 0.015, min(a, 0.09))
    c = _u(rng, 0.015, 0.07)
    return [Part("box", (a, b, c), (0, 0, c))]


def _cylinder(rng):
    r, hh = _u(rng, 0.02, 0.075), _u(rng, 0.02, 0.10)
    return [Part("cylinder", (r, hh), (0, 0, hh))]


def _roller(rng):
    r, hl = _u(rng, 0.015, 0.045), _u(rng, 0.04, 0.13)
    return [Part("cylinder", (r, hl), (0, 0, r), LYING_X)]


def _capsule(rng):
    r, hl = _u(rng, 0.015, 0.035), _u(rng, 0.03, 0.10)
    return [Part("capsule", (r, hl), (0, 0, r), LYING_X)]


def _ball(rng):
    r = _u(rng, 0.025, 0.06)
    return [Part("sphere", (r,), (0, 0, r))]


def _bag(rng):
    a, b, c = _u(rng, 0.08, 0.14), _u(rng, 0.05, 0.09), _u(rng, 0.025, 0.06)
    top = 2.2 * c
    hr = _u(rng, 0.008, 0.012)
    return [
        Part("box", (a, b, c), (0, 0, c)),
        Part("ellipsoid", (0.95 * a, 0.95 * b, 0.6 * c), (0, 0, 1.6 * c)),
        Part("capsule", (hr, 0.6 * a), (0, 0, top + 0.5 * hr), LYING_X, group=1),
    ]


def _hammer(rng):
    hl, hw, hh = _u(rng, 0.08, 0.14), _u(rng, 0.010, 0.018), _u(rng, 0.010, 0.016)
    hx, hy, hz = _u(rng, 0.015, 0.025), _u(rng, 0.035, 0.07), _u(rng, 0.015, 0.025)
    return [
        Part("box", (hl, hw, hh), (-hx, 0, hh)),
        Part("box", (hx, hy, hz), (hl, 0, hz), group=1),
    ]


def _screwdriver(rng):
    rh, lh = _u(rng, 0.012, 0.02), _u(rng, 0.04, 0.06)
    rs, ls = _u(rng, 0.003, 0.006), _u(rng, 0.04, 0.08)
    return [
        Part("cylinder", (rh, lh), (-ls, 0, rh), LYING_X),
        Part("cylinder", (rs, ls), (lh, 0, rh), LYING_X, group=1),
    ]


def _wrench(rng):
    hl, hw, hh = _u(rng, 0.06, 0.12), _u(rng, 0.008, 0.014), _u(rng, 0.004, 0.007)
    r1, r2 = _u(rng, 0.016, 0.026), _u(rng, 0.014, 0.024)
    return [
        Part("box", (hl, hw, hh), (0, 0, hh)),
        Part("cylinder", (r1, hh), (-hl, 0, hh)),
        Part("cylinder", (r2, hh), (hl, 0, hh)),
    ]


def _lshape(rng):
    a1, a2 = _u(rng, 0.05, 0.12), _u(rng, 0.04, 0.10)
    b, c = _u(rng, 0.015, 0.035), _u(rng, 0.015, 0.05)
    return [
        Part("box", (a1, b, c), (0, 0, c)),
        Part("box", (b, a2, c), (a1 - b, a2 - b, c), group=1),
    ]


def _tshape(rng):
    a1, a2 = _u(rng, 0.05, 0.11), _u(rng, 0.04, 0.09)
    b, c = _u(rng, 0.015, 0.03), _u(rng, 0.015, 0.05)
    return [
        Part("box", (a1, b, c), (0, 0, c)),
        Part("box", (b, a2, c), (0, -(a2 + b), c), group=1),
    ]


def _cross(rng):
    a1, a2 = _u(rng, 0.05, 0.11), _u(rng, 0.05, 0.11)
    b, c = _u(rng, 0.012, 0.03), _u(rng, 0.015, 0.04)
    return [Part("box", (a1, b, c), (0, 0, c)), Part("box", (b, a2, c), (0, 0, c))]


def _mug(rng):
    r, hh = _u(rng, 0.03, 0.05), _u(rng, 0.035, 0.06)
    out, t = _u(rng, 0.012, 0.022), _u(rng, 0.005, 0.009)
    return [
        Part("cylinder", (r, hh), (0, 0, hh)),
        Part("box", (out, t, 0.6 * hh), (r + out * 0.8, 0, hh), group=1),
    ]


def _bottle(rng):
    r, hh = _u(rng, 0.025, 0.045), _u(rng, 0.06, 0.11)
    rn, hn = r * _u(rng, 0.35, 0.5), _u(rng, 0.015, 0.03)
    return [
        Part("cylinder", (r, hh), (0, 0, hh)),
        Part("cylinder", (rn, hn), (0, 0, 2 * hh + hn), group=1),
    ]


def _dumbbell(rng):
    rs, half = _u(rng, 0.025, 0.045), _u(rng, 0.05, 0.10)
    rb = _u(rng, 0.008, 0.015)
    return [
        Part("sphere", (rs,), (-half, 0, rs)),
        Part("sphere", (rs,), (half, 0, rs)),
        Part("cylinder", (rb, half), (0, 0, rs), LYING_X, group=1),
    ]


FAMILIES: dict[str, Callable[[np.random.Generator], list[Part]]] = {
    "box": _box,
    "cylinder": _cylinder,
    "roller": _roller,
    "capsule": _capsule,
    "ball": _ball,
    "bag": _bag,
    "hammer": _hammer,
    "screwdriver": _screwdriver,
    "wrench": _wrench,
    "lshape": _lshape,
    "tshape": _tshape,
    "cross": _cross,
    "mug": _mug,
    "bottle": _bottle,
    "dumbbell": _dumbbell,
}


def _centred(parts: list[Part]) -> tuple[Part, ...]:
    """Shift parts so the object's xy footprint is centred on the body origin."""
    lo = np.min([[p.pos[0] - _footprint(p)[0], p.pos[1] - _footprint(p)[1]] for p in parts], axis=0)
    hi = np.max([[p.pos[0] + _footprint(p)[0], p.pos[1] + _footprint(p)[1]] for p in parts], axis=0)
    c = (lo + hi) / 2
    return tuple(
        Part(
            p.kind,
            p.size,
            (float(p.pos[0] - c[0]), float(p.pos[1] - c[1]), float(p.pos[2])),
            p.euler,
            p.group,
        )
        for p in parts
    )


def build_catalogue(
    seed: int = CATALOGUE_SEED, per_family: int = INSTANCES_PER_FAMILY
) -> dict[str, ObjectSpec]:
    """All objects, keyed by id ``<family>-<nnn>``; deterministic for a seed."""
    catalogue: dict[str, ObjectSpec] = {}
    for f_idx, (family, make) in enumerate(FAMILIES.items()):
        rng = np.random.default_rng((seed, f_idx))
        for i in range(per_family):
            oid = f"{family}-{i:03d}"
            catalogue[oid] = ObjectSpec(oid, family, _centred(make(rng)), heldout=(i % 5 == 4))
    return catalogue


# --- The hard ("v3") catalogue ------------------------------------------------------------------
# Extra families used only by the hard preset (:func:`build_hard_catalogue`); :data:`FAMILIES`
# and :func:`build_catalogue` (the v2 catalogue) do not change.


def _thin(rng):
    kind = int(rng.integers(3))
    if kind == 0:  # pen
        r, hl = _u(rng, 0.004, 0.008), _u(rng, 0.06, 0.09)
        return [Part("cylinder", (r, hl), (0, 0, r), LYING_X)]
    if kind == 1:  # ruler
        a, b, c = _u(rng, 0.08, 0.15), _u(rng, 0.01, 0.02), _u(rng, 0.0015, 0.003)
        return [Part("box", (a, b, c), (0, 0, c))]
    a, b, c = _u(rng, 0.04, 0.09), _u(rng, 0.03, 0.06), _u(rng, 0.002, 0.004)  # thin plate
    return [Part("box", (a, b, c), (0, 0, c))]


def _concave(rng):
    if rng.random() < 0.5:  # bowl: a base disc and a ring of wall segments
        r, t = _u(rng, 0.04, 0.08), _u(rng, 0.003, 0.006)
        hh, n = _u(rng, 0.015, 0.04), int(rng.integers(10, 15))
        half_len = r * np.tan(np.pi / n) + t
        parts = [Part("cylinder", (r, t), (0, 0, t))]
        for k in range(n):
            a = 2 * np.pi * k / n
            parts.append(
                Part(
                    "box",
                    (t, half_len, hh),
                    (float(r * np.cos(a)), float(r * np.sin(a)), hh),
                    (0.0, 0.0, float(a)),
                    group=1,
                )
            )
        return parts
    a, b = _u(rng, 0.05, 0.12), _u(rng, 0.025, 0.06)  # U channel
    t, hh = _u(rng, 0.003, 0.008), _u(rng, 0.015, 0.045)
    return [
        Part("box", (a, b, t), (0, 0, t)),
        Part("box", (a, t, hh), (0, b - t, hh), group=1),
        Part("box", (a, t, hh), (0, -(b - t), hh), group=1),
    ]


def _handled(rng):
    if rng.random() < 0.5:  # pan: a wide short body and a long raised handle
        r, hh = _u(rng, 0.05, 0.09), _u(rng, 0.015, 0.03)
        hl, hw, ht = _u(rng, 0.06, 0.11), _u(rng, 0.008, 0.014), _u(rng, 0.005, 0.009)
        return [
            Part("cylinder", (r, hh), (0, 0, hh)),
            Part("box", (hl, hw, ht), (r + hl - 0.005, 0, 2 * hh - ht), group=1),
        ]
    rb = _u(rng, 0.025, 0.045)  # ladle: a cup and a long thin handle
    hl, hr = _u(rng, 0.07, 0.12), _u(rng, 0.004, 0.008)
    return [
        Part("ellipsoid", (rb, rb, 0.7 * rb), (0, 0, 0.7 * rb)),
        Part("capsule", (hr, hl), (rb + hl, 0, 1.2 * rb), LYING_X, group=1),
    ]


def _flat(rng):
    if rng.random() < 0.5:  # disc
        r, hh = _u(rng, 0.04, 0.11), _u(rng, 0.004, 0.01)
        return [Part("cylinder", (r, hh), (0, 0, hh))]
    a, b, c = _u(rng, 0.05, 0.12), _u(rng, 0.04, 0.1), _u(rng, 0.004, 0.01)  # plate
    return [Part("box", (a, b, c), (0, 0, c))]


def _tall(rng):
    hh = _u(rng, 0.08, 0.15)
    if rng.random() < 0.5:
        r = _u(rng, 0.02, 0.045)
        return [Part("cylinder", (r, hh), (0, 0, hh))]
    a, b = _u(rng, 0.02, 0.05), _u(rng, 0.015, 0.04)
    return [Part("box", (a, b, hh), (0, 0, hh))]


def _sack(rng):
    """A lumpy, deformable-looking sack: several overlapping ellipsoids and spheres."""
    n = int(rng.integers(4, 8))
    spread = _u(rng, 0.02, 0.05)
    parts = []
    for k in range(n):
        a, b, c = _u(rng, 0.025, 0.055), _u(rng, 0.02, 0.05), _u(rng, 0.015, 0.04)
        x, y = (float(v) for v in rng.normal(0, spread, 2))
        if rng.random() < 0.3:
            parts.append(Part("sphere", (c,), (x, y, 0.9 * c), group=k % 2))
        else:
            parts.append(Part("ellipsoid", (a, b, c), (x, y, 0.9 * c), group=k % 2))
    return parts


HARD_FAMILIES: dict[str, Callable[[np.random.Generator], list[Part]]] = {
    "thin": _thin,
    "concave": _concave,
    "handled": _handled,
    "flat": _flat,
    "tall": _tall,
    "sack": _sack,
}
HELDOUT_FAMILY_FRACTION = 0.2
MIN_HELDOUT_FAMILIES = 3


def hard_catalogue_seed(seed: int) -> int:
    """The hard preset's default catalogue seed for a set generated with ``--seed seed``."""
    return int((CATALOGUE_SEED + 1_000_003 * (int(seed) + 1)) % (2**31 - 1))


def heldout_families(seed: int, families: list[str] | None = None) -> list[str]:
    """A seeded ~20 % (at least 3) of the families, held out whole by the hard preset."""
    names = sorted(families if families is not None else [*FAMILIES, *HARD_FAMILIES])
    n = max(MIN_HELDOUT_FAMILIES, int(round(HELDOUT_FAMILY_FRACTION * len(names))))
    rng = np.random.default_rng((seed, 424_242))
    return sorted(names[j] for j in rng.permutation(len(names))[:n])


def build_hard_catalogue(
    seed: int, per_family: int = INSTANCES_PER_FAMILY
) -> dict[str, ObjectSpec]:
    """The v2 families plus :data:`HARD_FAMILIES`; whole families held out
    (:func:`heldout_families`). Deterministic for a seed."""
    held = set(heldout_families(seed))
    catalogue: dict[str, ObjectSpec] = {}
    for f_idx, (family, make) in enumerate({**FAMILIES, **HARD_FAMILIES}.items()):
        rng = np.random.default_rng((seed, f_idx))
        for i in range(per_family):
            oid = f"{family}-{i:03d}"
            catalogue[oid] = ObjectSpec(oid, family, _centred(make(rng)), heldout=family in held)
    return catalogue


def footprint_polygons(spec: ObjectSpec) -> list[np.ndarray]:
    """The xy footprint of each part in the object frame, as (K, 2) polygons (metres)."""
    polys = []
    for p in spec.parts:
        x, y = p.pos[0], p.pos[1]
        if p.kind in ("box",) or (p.kind in ("cylinder", "capsule") and _lying(p)):
            hx, hy = (p.size[0], p.size[1]) if p.kind == "box" else _footprint(p)
            yaw = p.euler[2] if p.kind == "box" else 0.0
            c, s = np.cos(yaw), np.sin(yaw)
            corners = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
            polys.append(corners @ np.array([[c, s], [-s, c]]) + [x, y])
        else:
            hx, hy = _footprint(p)
            a = np.linspace(0, 2 * np.pi, 16, endpoint=False)
            polys.append(np.column_stack([x + hx * np.cos(a), y + hy * np.sin(a)]))
    return polys
