"""The geofence, as PX4 keeps one (``src/modules/navigator/geofence``): inclusion and exclusion
polygons and circles (the fence a ground station uploads, MAV_MISSION_TYPE_FENCE) and the
distance limits ``GF_MAX_HOR_DIST`` (horizontal, from home) and ``GF_MAX_VER_DIST`` (height
above home; 0 turns a limit off).

The vehicle is inside when it is inside at least one inclusion shape (when there is one), in no
exclusion shape, and within both limits. A breach is the first sample outside after being
inside; the commander acts on it once, by ``GF_ACTION`` (0 none, 1 warning, 2 hold, 3 return,
4 flight termination, 5 land), and again only after the vehicle has been back inside for a second
(a vehicle held at the edge crosses it back and forth with the noise of its estimate).

Shapes are in the local NED frame (m, about the origin; heights do not bound a shape, as
PX4's 2D fences); a polygon is inside by the even-odd rule (a crossing count of its edges).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FenceShape:
    """One polygon (``vertices``: (n, 2) north/east m) or circle (``center`` (2,), ``radius`` m)."""

    inclusion: bool
    vertices: tuple[tuple[float, float], ...] = ()
    center: tuple[float, float] | None = None
    radius: float = 0.0

    def contains(self, n: float, e: float) -> bool:
        if self.center is not None:
            return self.radius > 0 and math.hypot(n - self.center[0], e - self.center[1]) <= self.radius
        inside = False
        v = self.vertices
        j = len(v) - 1
        for i in range(len(v)):
            (ni, ei), (nj, ej) = v[i], v[j]
            if (ei > e) != (ej > e) and n < (nj - ni) * (e - ei) / (ej - ei) + ni:
                inside = not inside
            j = i
        return inside

    def describe(self) -> str:
        kind = "inclusion" if self.inclusion else "exclusion"
        if self.center is not None:
            return f"{kind} circle of {self.radius:g} m"
        return f"{kind} polygon of {len(self.vertices)} vertices"


@dataclass(frozen=True)
class Geofence:
    """The shapes and the distance limits (m; 0: off)."""

    shapes: tuple[FenceShape, ...] = ()
    max_horizontal_m: float = 0.0
    max_vertical_m: float = 0.0

    def violation(self, position, home) -> str | None:
        """Why ``position`` (NED m) is outside, or None; ``home`` (NED m, or None) for the limits."""
        n, e, d = (float(v) for v in position)
        inclusions = [s for s in self.shapes if s.inclusion]
        if inclusions and not any(s.contains(n, e) for s in inclusions):
            return ("outside every inclusion shape of the fence" if len(inclusions) > 1
                    else f"outside the fence's {inclusions[0].describe()}")
        for s in self.shapes:
            if not s.inclusion and s.contains(n, e):
                return f"inside the fence's {s.describe()}"
        if home is not None:
            h = np.asarray(home, float)
            dist = math.hypot(n - h[0], e - h[1])
            if self.max_horizontal_m > 0 and dist > self.max_horizontal_m:
                return f"{dist:.1f} m from home, over GF_MAX_HOR_DIST {self.max_horizontal_m:g} m"
            height = float(h[2]) - d
            if self.max_vertical_m > 0 and height > self.max_vertical_m:
                return f"{height:.1f} m above home, over GF_MAX_VER_DIST {self.max_vertical_m:g} m"
        return None

    def with_limits(self, max_horizontal_m: float, max_vertical_m: float) -> "Geofence":
        return Geofence(self.shapes, float(max_horizontal_m), float(max_vertical_m))


def nearest(points, position) -> np.ndarray | None:
    """The point of ``points`` (NED m) horizontally nearest ``position``, or None when there is none."""
    if not len(points):
        return None
    p = np.asarray(position, float)
    pts = np.asarray(points, float)
    return pts[int(np.argmin(np.hypot(pts[:, 0] - p[0], pts[:, 1] - p[1])))]
