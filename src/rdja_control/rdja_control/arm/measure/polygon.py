"""The measured force polygon and its |FSmin| ([1m2b] Fig. 2-3).

The maximum forces measured along directions d_k (:mod:`rdja_control.arm.measure.yielding`) are points
F_k = f_k d_k of the boundary of the set of forces the arm's actuators can hold. That set is symmetric (the
actuator limits are: :mod:`rdja_control.arm.measure.planning`), and the directions are measured over the
half circle where the loaded arm stays stable, so the polygon is the convex hull of the points and their
mirror images −F_k. Its edge nearest the origin lies on the facet of the weakest joint actuator (the
analysis's polygon is a parallelogram, one pair of facets per joint actuator), and that edge's normal is the
direction of FSmin. |FSmin| is then measured along it (a yield measured in that direction, on the stable
side of the normal). The hull's distance is reported beside it: it is the measurement's own |FSmin| when two
measured points lie on the weakest facet.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = ["MeasuredPolygon", "convex_hull", "directions"]

Vec = npt.NDArray[np.float64]


def directions(n: int, offset_deg: float = 0.0) -> list[tuple[float, float]]:
    """``n`` unit directions evenly around the circle, the first at ``offset_deg`` from +x."""
    if n < 3:
        raise ValueError(f"directions: need at least 3, got {n}")
    out = []
    for k in range(n):
        a = math.radians(offset_deg) + 2.0 * math.pi * k / n
        out.append((math.cos(a), math.sin(a)))
    return out


def convex_hull(points: Vec) -> Vec:
    """The convex hull of 2-D points (n, 2), counter-clockwise, without collinear points (monotone chain)."""
    pts = sorted({(float(x), float(y)) for x, y in np.asarray(points, dtype=float)})
    if len(pts) < 3:
        return np.array(pts)

    def cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0.0:
            lower.pop()
        lower.append(p)
    upper: list[tuple[float, float]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0.0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


@dataclass(frozen=True)
class MeasuredPolygon:
    """The points F_k (N) of the measured boundary, and the hull (of them and, ``mirrored``, of −F_k too)."""

    points: Vec                  # (n, 2), in the order measured
    hull: Vec                    # (m, 2), counter-clockwise
    mirrored: bool = False

    @classmethod
    def of(cls, dirs: list[tuple[float, float]], forces: list[float], mirrored: bool = False) -> MeasuredPolygon:
        """The polygon of forces ``forces`` (N) measured along the unit ``dirs``, ``mirrored`` through the
        origin (a symmetric set measured over half the circle)."""
        least = 2 if mirrored else 3
        if len(dirs) != len(forces) or len(dirs) < least:
            raise ValueError(f"a polygon needs at least {least} directions with one force each, got {len(dirs)}, "
                             f"{len(forces)}")
        pts = np.array([[f * d[0], f * d[1]] for d, f in zip(dirs, forces, strict=True)])
        if not np.all(np.isfinite(pts)):
            raise ValueError(f"forces must be finite, got {forces}")
        return cls(points=pts, hull=convex_hull(np.vstack([pts, -pts]) if mirrored else pts), mirrored=mirrored)

    def nearest_edge(self) -> tuple[float, Vec]:
        """(distance N, unit outward normal) of the hull's edge (its line) nearest the origin."""
        h = self.hull
        best = (math.inf, np.array([1.0, 0.0]))
        for a, b in zip(h, np.roll(h, -1, axis=0), strict=True):
            e = b - a
            n = np.array([e[1], -e[0]]) / float(np.hypot(*e))     # outward for a counter-clockwise hull
            dist = float(n @ a)
            if dist < best[0]:
                best = (dist, n)
        return best

    def contains_origin(self) -> bool:
        return self.nearest_edge()[0] > 0.0

    def as_json(self) -> dict[str, Any]:
        dist, n = self.nearest_edge()
        return {"points": self.points.tolist(), "mirrored": self.mirrored, "hull": self.hull.tolist(),
                "nearest_edge_distance": dist,
                "nearest_edge_normal_deg": math.degrees(math.atan2(n[1], n[0]))}
