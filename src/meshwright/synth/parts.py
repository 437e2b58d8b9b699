"""Analytic scene parts: the ground disc, a sphere and a box (the face relief is in ``face``).

World frame of every scene: metres, z up, the ground at ``z = height`` (0 by default). Each part
is a small frozen, hashable dataclass of floats and answers, vectorised over (n, 3) float64
arrays: exact ray intersection (``intersect``), outward unit normals, the distance to its surface,
the signed distance to its solid (negative inside; used to hide surface hidden inside another
part), uniform surface sampling, a triangulation and its albedo (linear RGB in [0, 1]).

The ray/sphere, ray/slab and ray/plane formulas are the textbook closed forms, written here
because they are three lines each and must stay in float64 (Embree and Open3D cast in float32).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from meshwright.core.checks import check_positive
from meshwright.core.errors import ValidationError
from meshwright.core.linalg import rows_times
from meshwright.synth.texture import PartNoise, mix

#: Rays start counting hits beyond this distance (metres) so that a ray leaving a surface
#: does not hit that surface again.
T_MIN = 1e-9


def as_tuple(value: Any, name: str, n: int) -> tuple[float, ...]:
    """``value`` as a tuple of ``n`` finite floats, or a ValidationError naming ``name``."""
    try:
        arr = np.asarray(value, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        raise ValidationError(f"`{name}` must be {n} numbers, got {value!r}") from None
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ValidationError(f"`{name}` must be {n} finite numbers, got {value!r}")
    return tuple(float(x) for x in arr)


def as_color(value: Any, name: str) -> tuple[float, float, float]:
    """A linear RGB colour with components in [0, 1]."""
    rgb = as_tuple(value, name, 3)
    if min(rgb) < 0.0 or max(rgb) > 1.0:
        raise ValidationError(f"`{name}` components must lie in [0, 1], got {rgb}")
    return rgb[0], rgb[1], rgb[2]


def grid_triangles(xy: np.ndarray) -> np.ndarray:
    """Triangulate a structured (rows, cols, 2) grid; returns (m, 3) int64 indices.

    Vertex ``(i, j)`` has index ``i * cols + j``. Each quad is split along its shorter diagonal;
    triangles are counter-clockwise when columns run along +x and rows along +y.
    """
    rows, cols = xy.shape[:2]
    idx = np.arange(rows * cols).reshape(rows, cols)
    p00, p01 = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    p10, p11 = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    flat = xy.reshape(-1, 2)
    d_main = np.linalg.norm(flat[p11] - flat[p00], axis=1)
    d_anti = np.linalg.norm(flat[p10] - flat[p01], axis=1)
    main = d_main <= d_anti
    tri_a = np.where(main[:, None], np.stack([p00, p01, p11], 1), np.stack([p00, p01, p10], 1))
    tri_b = np.where(main[:, None], np.stack([p00, p11, p10], 1), np.stack([p01, p11, p10], 1))
    return np.concatenate([tri_a, tri_b]).astype(np.int64)


def _rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class Ground:
    """The floor: a horizontal disc ``z = height`` of ``radius`` around ``center`` (x, y).

    Albedo: grey-blue tiles of ``tile`` metres (alternating brightness) with fine noise.
    """

    center: tuple[float, float] = (0.0, 0.0)
    radius: float = 0.6
    height: float = 0.0
    tile: float = 0.08
    color: tuple[float, float, float] = (0.60, 0.63, 0.70)
    kind: ClassVar[str] = "ground"

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", as_tuple(self.center, "center", 2))
        object.__setattr__(self, "radius", check_positive(self.radius, "radius"))
        object.__setattr__(self, "height", as_tuple(self.height, "height", 1)[0])
        object.__setattr__(self, "tile", check_positive(self.tile, "tile"))
        object.__setattr__(self, "color", as_color(self.color, "color"))

    def _rho(self, p: np.ndarray) -> np.ndarray:
        return np.hypot(p[:, 0] - self.center[0], p[:, 1] - self.center[1])

    def intersect(self, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ray hits: (n,) distance along the unit direction (inf: miss), (n, 3) normals."""
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (self.height - o[:, 2]) / d[:, 2]
            p = o + t[:, None] * d
            ok = np.isfinite(t) & (t > T_MIN) & (self._rho(p) <= self.radius)
        t = np.where(ok, t, np.inf)
        return t, self.normals_at(o)

    def normals_at(self, points: np.ndarray) -> np.ndarray:
        """(n, 3) outward normals: +z everywhere."""
        return np.tile([0.0, 0.0, 1.0], (len(points), 1))

    def surface_distance(self, points: np.ndarray) -> np.ndarray:
        """(n,) distance from each point to the disc."""
        excess = np.maximum(self._rho(points) - self.radius, 0.0)
        return np.hypot(points[:, 2] - self.height, excess)

    def solid_sdf(self, points: np.ndarray) -> np.ndarray:
        """(n,) height above the disc inside its footprint, +inf outside (the solid below it)."""
        inside = self._rho(points) <= self.radius
        return np.where(inside, points[:, 2] - self.height, np.inf)

    def area(self) -> float:
        return math.pi * self.radius**2

    def bounds(self) -> np.ndarray:
        cx, cy = self.center
        r = self.radius
        return np.array([[cx - r, cy - r, self.height], [cx + r, cy + r, self.height]])

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """(n, 3) points uniform on the disc."""
        r = self.radius * np.sqrt(rng.uniform(size=n))
        a = rng.uniform(0.0, 2.0 * np.pi, size=n)
        return np.column_stack(
            [
                self.center[0] + r * np.cos(a),
                self.center[1] + r * np.sin(a),
                np.full(n, self.height),
            ]
        )

    def albedo(self, points: np.ndarray, noise: PartNoise) -> np.ndarray:
        """(n, 3) linear RGB in [0, 1]."""
        x = (points[:, 0] - self.center[0]) / self.tile
        y = (points[:, 1] - self.center[1]) / self.tile
        checker = (np.floor(x) + np.floor(y)) % 2 == 0
        base = mix(self.color, (0.72, 0.62, 0.50), 0.5 + 0.5 * noise.hue(points))
        shade = np.where(checker, 1.0, 0.8) * (0.78 + 0.22 * noise.fine(points))
        shade *= 0.92 + 0.08 * noise.coarse(points)
        return np.clip(base * shade[:, None], 0.0, 1.0)


@dataclass(frozen=True)
class Sphere:
    """A sphere of ``radius`` around ``center`` (x, y, z), metres.

    Albedo: orange and teal bands in latitude/longitude with fine noise.
    """

    center: tuple[float, float, float] = (0.0, 0.0, 0.06)
    radius: float = 0.06
    color_a: tuple[float, float, float] = (0.95, 0.55, 0.15)
    color_b: tuple[float, float, float] = (0.10, 0.55, 0.60)
    kind: ClassVar[str] = "sphere"

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", as_tuple(self.center, "center", 3))
        object.__setattr__(self, "radius", check_positive(self.radius, "radius"))
        object.__setattr__(self, "color_a", as_color(self.color_a, "color_a"))
        object.__setattr__(self, "color_b", as_color(self.color_b, "color_b"))

    def intersect(self, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ray hits: (n,) distance along the unit direction (inf: miss), (n, 3) normals."""
        oc = o - np.asarray(self.center)
        b = np.einsum("ij,ij->i", d, oc)
        c = np.einsum("ij,ij->i", oc, oc) - self.radius**2
        disc = b * b - c
        root = np.sqrt(np.maximum(disc, 0.0))
        t1, t2 = -b - root, -b + root
        t = np.where(t1 > T_MIN, t1, np.where(t2 > T_MIN, t2, np.inf))
        t = np.where(disc >= 0.0, t, np.inf)
        p = o + np.where(np.isfinite(t), t, 0.0)[:, None] * d
        return t, self.normals_at(p)

    def normals_at(self, points: np.ndarray) -> np.ndarray:
        v = points - np.asarray(self.center)
        return v / np.linalg.norm(v, axis=1, keepdims=True)

    def surface_distance(self, points: np.ndarray) -> np.ndarray:
        return np.abs(self.solid_sdf(points))

    def solid_sdf(self, points: np.ndarray) -> np.ndarray:
        return np.linalg.norm(points - np.asarray(self.center), axis=1) - self.radius

    def area(self) -> float:
        return 4.0 * math.pi * self.radius**2

    def bounds(self) -> np.ndarray:
        c = np.asarray(self.center)
        return np.stack([c - self.radius, c + self.radius])

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        v = rng.normal(size=(n, 3))
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        return np.asarray(self.center) + self.radius * v

    def albedo(self, points: np.ndarray, noise: PartNoise) -> np.ndarray:
        n = self.normals_at(points)
        lat = np.arcsin(np.clip(n[:, 2], -1.0, 1.0))
        lon = np.arctan2(n[:, 1], n[:, 0])
        bands = 0.5 + 0.5 * np.sin(8.0 * lat + 3.0 * lon)
        base = mix(self.color_a, self.color_b, bands * bands * (3.0 - 2.0 * bands))
        shade = (0.8 + 0.2 * noise.fine(points)) * (0.93 + 0.07 * noise.coarse(points))
        return np.clip(base * shade[:, None], 0.0, 1.0)

    def mesh(self, resolution: float) -> tuple[np.ndarray, np.ndarray]:
        """Icosphere with edges of about ``resolution`` metres: (v, 3) vertices, (m, 3) faces."""
        import trimesh

        level = int(np.clip(math.ceil(math.log2(max(1.1 * self.radius / resolution, 1.0))), 1, 7))
        ico = trimesh.creation.icosphere(subdivisions=level, radius=1.0)
        unit = np.asarray(ico.vertices, dtype=np.float64)
        unit /= np.linalg.norm(unit, axis=1, keepdims=True)
        return np.asarray(self.center) + self.radius * unit, np.asarray(ico.faces, dtype=np.int64)


#: Per-face colours of the box, in the order +x, -x, +y, -y, +z, -z of its own frame.
BOX_FACE_COLORS = np.array(
    [
        [0.80, 0.20, 0.20],
        [0.20, 0.68, 0.30],
        [0.22, 0.35, 0.85],
        [0.90, 0.80, 0.20],
        [0.75, 0.30, 0.75],
        [0.50, 0.50, 0.50],
    ]
)


@dataclass(frozen=True)
class Box:
    """A box of ``size`` (sx, sy, sz) around ``center``, turned by ``yaw`` radians about +z.

    Albedo: one saturated colour per face (see ``BOX_FACE_COLORS``) with fine noise.
    """

    center: tuple[float, float, float] = (0.0, 0.0, 0.04)
    size: tuple[float, float, float] = (0.10, 0.08, 0.08)
    yaw: float = 0.0
    kind: ClassVar[str] = "box"

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", as_tuple(self.center, "center", 3))
        size = as_tuple(self.size, "size", 3)
        if min(size) <= 0:
            raise ValidationError(f"`size` must be three lengths > 0 m, got {size}")
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "yaw", as_tuple(self.yaw, "yaw", 1)[0])

    @property
    def half(self) -> np.ndarray:
        return 0.5 * np.asarray(self.size)

    def to_local(self, points: np.ndarray) -> np.ndarray:
        """(n, 3) world points to the box frame (origin at the centre, axes along the edges)."""
        return rows_times(points - np.asarray(self.center), _rot_z(self.yaw))

    def _local_normals(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ratio = np.abs(q) / self.half
        axis = np.argmax(ratio, axis=1)
        sign = np.sign(q[np.arange(len(q)), axis])
        sign[sign == 0] = 1.0
        n_local = np.zeros_like(q)
        n_local[np.arange(len(q)), axis] = sign
        face = 2 * axis + (sign < 0)
        return n_local, face

    def intersect(self, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ray hits (slab method): (n,) distance (inf: miss), (n, 3) normals."""
        R = _rot_z(self.yaw)
        ol = rows_times(o - np.asarray(self.center), R)
        dl = rows_times(d, R)
        h = self.half
        lo = np.full(len(o), -np.inf)
        hi = np.full(len(o), np.inf)
        for k in range(3):
            parallel = dl[:, k] == 0.0
            with np.errstate(divide="ignore", invalid="ignore"):
                a = (-h[k] - ol[:, k]) / dl[:, k]
                b = (h[k] - ol[:, k]) / dl[:, k]
            inside = np.abs(ol[:, k]) <= h[k]
            lo = np.maximum(
                lo, np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(a, b))
            )
            hi = np.minimum(
                hi, np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(a, b))
            )
        t = np.where(lo > T_MIN, lo, hi)
        t = np.where((hi >= lo) & (t > T_MIN) & np.isfinite(t), t, np.inf)
        q = ol + np.where(np.isfinite(t), t, 0.0)[:, None] * dl
        n_local, _ = self._local_normals(q)
        return t, rows_times(n_local, R.T)

    def normals_at(self, points: np.ndarray) -> np.ndarray:
        n_local, _ = self._local_normals(self.to_local(points))
        return rows_times(n_local, _rot_z(self.yaw).T)

    def solid_sdf(self, points: np.ndarray) -> np.ndarray:
        q = np.abs(self.to_local(points)) - self.half
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
        return outside + np.minimum(q.max(axis=1), 0.0)

    def surface_distance(self, points: np.ndarray) -> np.ndarray:
        return np.abs(self.solid_sdf(points))

    def area(self) -> float:
        sx, sy, sz = self.size
        return 2.0 * (sx * sy + sy * sz + sx * sz)

    def bounds(self) -> np.ndarray:
        corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T * self.half
        world = corners @ _rot_z(self.yaw).T + np.asarray(self.center)
        return np.stack([world.min(axis=0), world.max(axis=0)])

    def _face_frames(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Per face (+x, -x, +y, -y, +z, -z): centre, in-plane axes e1, e2 (half extents)."""
        h = self.half
        out = []
        for axis in range(3):
            for sign in (1.0, -1.0):
                centre = np.zeros(3)
                centre[axis] = sign * h[axis]
                a1, a2 = [k for k in range(3) if k != axis]
                e1, e2 = np.zeros(3), np.zeros(3)
                e1[a1], e2[a2] = h[a1], h[a2]
                if sign * np.cross(e1, e2)[axis] < 0:  # make e1 x e2 point outwards
                    e1, e2 = e2, e1
                out.append((centre, e1, e2))
        return out

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        frames = self._face_frames()
        areas = np.array([4.0 * np.linalg.norm(np.cross(e1, e2)) for _, e1, e2 in frames])
        face = rng.choice(6, size=n, p=areas / areas.sum())
        s = rng.uniform(-1.0, 1.0, size=(n, 2))
        c = np.array([f[0] for f in frames])[face]
        e1 = np.array([f[1] for f in frames])[face]
        e2 = np.array([f[2] for f in frames])[face]
        local = c + s[:, :1] * e1 + s[:, 1:] * e2
        return rows_times(local, _rot_z(self.yaw).T) + np.asarray(self.center)

    def albedo(self, points: np.ndarray, noise: PartNoise) -> np.ndarray:
        _, face = self._local_normals(self.to_local(points))
        shade = (0.75 + 0.25 * noise.fine(points)) * (0.94 + 0.06 * noise.coarse(points))
        return np.clip(BOX_FACE_COLORS[face] * shade[:, None], 0.0, 1.0)

    def mesh(
        self, resolution: float, *, skip_bottom: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """Closed box (open at the bottom if ``skip_bottom``) with shared edge vertices."""
        verts, faces, offset = [], [], 0
        for k, (centre, e1, e2) in enumerate(self._face_frames()):
            if skip_bottom and k == 5:
                continue
            n1 = max(2, math.ceil(2.0 * np.linalg.norm(e1) / resolution) + 1)
            n2 = max(2, math.ceil(2.0 * np.linalg.norm(e2) / resolution) + 1)
            s1, s2 = np.meshgrid(np.linspace(-1, 1, n1), np.linspace(-1, 1, n2))
            pts = centre + s1.reshape(-1, 1) * e1 + s2.reshape(-1, 1) * e2
            verts.append(pts)
            faces.append(grid_triangles(np.stack([s1, s2], axis=2)) + offset)
            offset += len(pts)
        local = np.concatenate(verts)
        # Merge the vertices the faces share along the edges (exact grid coordinates).
        key = np.round(local / (1e-3 * resolution)).astype(np.int64)
        _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
        tri = inverse.ravel()[np.concatenate(faces)]
        world = local[first] @ _rot_z(self.yaw).T + np.asarray(self.center)
        return world, tri.astype(np.int64)
