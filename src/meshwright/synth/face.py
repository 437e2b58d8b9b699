"""``FaceRelief``: a face-like height field lying on the ground, facing up (+z).

Shape, in the face's own coordinates ``u = x'/a, v = y'/b`` (``x', y'`` turned by ``yaw`` about
the centre; +v towards the forehead, +u towards the face's left, i.e. image right when seen
from above with +y up), ``r² = u² + v²``::

    h(u, v) = H * (base(r²) + (1 - r²)² * sum_k A_k exp(-(u-u_k)²/2σu_k² - (v-v_k)²/2σv_k²))
    base(r²) = (sqrt(1 - s r²) - sqrt(1 - s)) / (1 - sqrt(1 - s)),  s = 0.9

for ``r² < 1`` and 0 outside: an ellipsoid cap cut off above its equator (sides at ~68 deg to
the ground, like the side of a head) carrying smooth bumps for the nose, eyes, brows, lips, chin
and cheeks. ``h`` and its gradient are analytic; ray intersection uses a fine triangulation
(Open3D's ``RaycastingScene``, float32) for the first guess and Newton's method on the analytic
``h`` (float64) to ~1e-12 m.

Albedo: skin tone with fine noise, darker brows and eyes, red lips.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, ClassVar

import numpy as np

from meshwright.core.checks import check_positive
from meshwright.synth.parts import T_MIN, as_tuple, grid_triangles
from meshwright.synth.texture import PartNoise, mix

_S = 0.9
_SQ = math.sqrt(1.0 - _S)

#: Bumps: u, v, amplitude (fraction of the height H), sigma_u, sigma_v.
FEATURES = np.array(
    [
        [0.00, 0.05, 0.36, 0.09, 0.28],  # nose ridge
        [0.00, -0.12, 0.24, 0.12, 0.10],  # nose tip
        [-0.36, 0.25, -0.20, 0.15, 0.10],  # eye sockets
        [0.36, 0.25, -0.20, 0.15, 0.10],
        [-0.36, 0.42, 0.10, 0.20, 0.06],  # brows
        [0.36, 0.42, 0.10, 0.20, 0.06],
        [0.00, -0.45, 0.10, 0.22, 0.05],  # upper lip
        [0.00, -0.56, 0.08, 0.18, 0.05],  # lower lip
        [0.00, -0.78, 0.12, 0.25, 0.12],  # chin
        [-0.48, -0.15, 0.10, 0.18, 0.20],  # cheeks
        [0.48, -0.15, 0.10, 0.18, 0.20],
    ]
)

#: Named landmarks (u, v) for control points (seed 002 marks 18 on a face).
LANDMARKS: dict[str, tuple[float, float]] = {
    "nose_tip": (0.0, -0.12),
    "nose_bridge": (0.0, 0.30),
    "eye_right": (-0.36, 0.25),
    "eye_left": (0.36, 0.25),
    "brow_right": (-0.36, 0.45),
    "brow_left": (0.36, 0.45),
    "mouth_right": (-0.22, -0.50),
    "mouth_left": (0.22, -0.50),
    "upper_lip": (0.0, -0.45),
    "lower_lip": (0.0, -0.57),
    "chin": (0.0, -0.78),
    "cheek_right": (-0.50, -0.15),
    "cheek_left": (0.50, -0.15),
    "forehead": (0.0, 0.65),
    "temple_right": (-0.68, 0.32),
    "temple_left": (0.68, 0.32),
    "jaw_right": (-0.55, -0.60),
    "jaw_left": (0.55, -0.60),
}

SKIN = (0.87, 0.65, 0.53)
LIPS = (0.70, 0.24, 0.27)
EYES = (0.24, 0.18, 0.15)
BROWS = (0.36, 0.25, 0.18)


@dataclass(frozen=True)
class FaceRelief:
    """A face-like relief on the ground (see the module docstring for the formula).

    Attributes:
        center: (x, y) of the face centre on the ground, metres.
        semi_axes: (a, b) half width and half length of the footprint ellipse, metres.
        height: ``H``, the height of the dome, metres (the nose adds ~0.55 H on top).
        base: z of the footprint (the ground height), metres.
        yaw: rotation of the face about +z, radians (0: forehead towards +y).
    """

    center: tuple[float, float] = (0.0, 0.0)
    semi_axes: tuple[float, float] = (0.10, 0.13)
    height: float = 0.05
    base: float = 0.0
    yaw: float = 0.0
    kind: ClassVar[str] = "face"

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", as_tuple(self.center, "center", 2))
        a, b = as_tuple(self.semi_axes, "semi_axes", 2)
        object.__setattr__(
            self, "semi_axes", (check_positive(a, "semi_axes"), check_positive(b, "semi_axes"))
        )
        object.__setattr__(self, "height", check_positive(self.height, "height"))
        object.__setattr__(self, "base", as_tuple(self.base, "base", 1)[0])
        object.__setattr__(self, "yaw", as_tuple(self.yaw, "yaw", 1)[0])

    # -- coordinates --------------------------------------------------------------------------
    def _uv(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        dx, dy = x - self.center[0], y - self.center[1]
        a, b = self.semi_axes
        return (c * dx + s * dy) / a, (-s * dx + c * dy) / b

    def uv_to_xy(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Face coordinates (u, v) to world (x, y), metres."""
        a, b = self.semi_axes
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        xl, yl = a * np.asarray(u), b * np.asarray(v)
        return self.center[0] + c * xl - s * yl, self.center[1] + s * xl + c * yl

    def footprint_radius(self, points: np.ndarray) -> np.ndarray:
        """(n,) elliptical radius ``r`` of each point's (x, y): < 1 inside the footprint."""
        u, v = self._uv(points[:, 0], points[:, 1])
        return np.hypot(u, v)

    # -- the height field ---------------------------------------------------------------------
    def height_and_gradient(
        self, x: np.ndarray, y: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Height above ``base`` (m) and its gradient (dh/dx, dh/dy) at world (x, y), each (n,).

        Zero (flat) outside the footprint ellipse.
        """
        u, v = self._uv(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
        r2 = u * u + v * v
        inside = r2 < 1.0
        r2c = np.minimum(r2, 1.0)
        root = np.sqrt(1.0 - _S * r2c)
        base = (root - _SQ) / (1.0 - _SQ)
        dbase = -0.5 * _S / (root * (1.0 - _SQ))
        w = (1.0 - r2c) ** 2
        dw = -2.0 * (1.0 - r2c)
        du = u[:, None] - FEATURES[:, 0]
        dv = v[:, None] - FEATURES[:, 1]
        g = FEATURES[:, 2] * np.exp(
            -0.5 * (du / FEATURES[:, 3]) ** 2 - 0.5 * (dv / FEATURES[:, 4]) ** 2
        )
        bump = g.sum(axis=1)
        bu = -(g * du / FEATURES[:, 3] ** 2).sum(axis=1)
        bv = -(g * dv / FEATURES[:, 4] ** 2).sum(axis=1)
        H = self.height
        h = H * (base + w * bump)
        hu = H * (2.0 * u * (dbase + dw * bump) + w * bu)
        hv = H * (2.0 * v * (dbase + dw * bump) + w * bv)
        a, b = self.semi_axes
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        gx = c * hu / a - s * hv / b
        gy = s * hu / a + c * hv / b
        zero = np.zeros_like(h)
        return np.where(inside, h, zero), np.where(inside, gx, zero), np.where(inside, gy, zero)

    def surface_point(self, x: Any, y: Any) -> np.ndarray:
        """(n, 3) surface points above world (x, y)."""
        x = np.atleast_1d(np.asarray(x, dtype=np.float64))
        y = np.atleast_1d(np.asarray(y, dtype=np.float64))
        h, _, _ = self.height_and_gradient(x, y)
        return np.column_stack([x, y, self.base + h])

    def landmarks(self) -> dict[str, np.ndarray]:
        """Named surface points (nose tip, eye centres, mouth corners, ...): (3,) each, metres."""
        names = list(LANDMARKS)
        uv = np.array([LANDMARKS[k] for k in names])
        x, y = self.uv_to_xy(uv[:, 0], uv[:, 1])
        pts = self.surface_point(x, y)
        return {k: pts[i] for i, k in enumerate(names)}

    # -- part interface -----------------------------------------------------------------------
    def normals_at(self, points: np.ndarray) -> np.ndarray:
        _, gx, gy = self.height_and_gradient(points[:, 0], points[:, 1])
        n = np.column_stack([-gx, -gy, np.ones_like(gx)])
        return n / np.linalg.norm(n, axis=1, keepdims=True)

    def solid_sdf(self, points: np.ndarray) -> np.ndarray:
        """(n,) vertical height above the relief inside the footprint, +inf outside."""
        h, _, _ = self.height_and_gradient(points[:, 0], points[:, 1])
        inside = self.footprint_radius(points) <= 1.0 + 1e-12
        return np.where(inside, points[:, 2] - self.base - h, np.inf)

    def surface_distance(self, points: np.ndarray) -> np.ndarray:
        """(n,) vertical distance to the relief (exact on it), +inf outside the footprint."""
        return np.abs(self.solid_sdf(points))

    def area(self) -> float:
        v, f = self.grid(0.002)
        tri = v[f]
        return float(
            0.5
            * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
        )

    def bounds(self) -> np.ndarray:
        a, b = self.semi_axes
        r = max(a, b)
        cx, cy = self.center
        top = self.base + self.height * (1.0 + FEATURES[:, 2].clip(0).sum())
        return np.array([[cx - r, cy - r, self.base], [cx + r, cy + r, top]])

    def grid(self, resolution: float) -> tuple[np.ndarray, np.ndarray]:
        """Triangulation of the relief: (v, 3) vertices on the surface, (m, 3) faces (cached).

        A structured n x n grid mapped from the square onto the footprint ellipse; the last
        ``4 (n - 1)`` vertices are the rim, counter-clockwise from below (see ``rim``).
        """
        return _face_grid(self, float(resolution))

    def rim(self, resolution: float) -> np.ndarray:
        """(4 (n - 1),) int64 indices of the rim vertices of ``grid(resolution)``, CCW."""
        n = _grid_size(self, float(resolution))
        idx = np.arange(n * n).reshape(n, n)
        return np.concatenate([idx[0, :-1], idx[:-1, -1], idx[-1, :0:-1], idx[:0:-1, 0]]).astype(
            np.int64
        )

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """(n, 3) points on the relief, area-weighted on a fine triangulation, lifted onto h."""
        v, f = self.grid(0.002)
        tri = v[f]
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        pick = rng.choice(len(f), size=n, p=area / area.sum())
        r1, r2 = rng.uniform(size=n), rng.uniform(size=n)
        s1 = np.sqrt(r1)
        w = np.column_stack([1.0 - s1, s1 * (1.0 - r2), s1 * r2])
        xy = np.einsum("nk,nkj->nj", w, tri[pick][:, :, :2])
        return self.surface_point(xy[:, 0], xy[:, 1])

    def intersect(self, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ray hits: (n,) distance along the unit direction (inf: miss), (n, 3) normals."""
        import open3d as o3d

        t = np.full(len(o), np.inf)
        if len(o) == 0:
            return t, np.zeros((0, 3))
        # Shift to the face centre so that float32 keeps ~1e-8 m.
        shift = np.array([self.center[0], self.center[1], self.base])
        rays = np.hstack([o - shift, d]).astype(np.float32)
        hit = _raycasting_scene(self).cast_rays(o3d.core.Tensor.from_numpy(rays))
        t0 = hit["t_hit"].numpy().astype(np.float64)
        cand = np.flatnonzero(np.isfinite(t0))
        if len(cand):
            t_ref, ok = self._newton(o[cand], d[cand], t0[cand])
            t[cand[ok]] = t_ref[ok]
        normals = np.full((len(o), 3), np.nan)
        fin = np.isfinite(t)
        normals[fin] = self.normals_at(o[fin] + t[fin, None] * d[fin])
        return t, normals

    def _newton(
        self, o: np.ndarray, d: np.ndarray, t0: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Refine mesh hits on the analytic surface; returns t and a mask of accepted hits."""
        t = t0.copy()
        active = np.arange(len(t))
        converged = np.zeros(len(t), dtype=bool)
        for _ in range(20):
            if not len(active):
                break
            p = o[active] + t[active, None] * d[active]
            h, gx, gy = self.height_and_gradient(p[:, 0], p[:, 1])
            g = p[:, 2] - self.base - h
            dg = d[active, 2] - gx * d[active, 0] - gy * d[active, 1]
            with np.errstate(divide="ignore", invalid="ignore"):
                step = np.clip(g / dg, -1e-3, 1e-3)
            step[~np.isfinite(step)] = 0.0
            t[active] -= step
            done = np.abs(step) < 1e-13
            converged[active[done]] = True
            active = active[~done]
        p = o + t[:, None] * d
        inside = self.footprint_radius(p) < 1.0
        h, _, _ = self.height_and_gradient(p[:, 0], p[:, 1])
        on = np.abs(p[:, 2] - self.base - h) < 1e-9
        ok = converged & inside & on & (t > T_MIN) & (np.abs(t - t0) < 5e-3)
        # Where Newton failed or jumped to another crossing (grazing rays at a silhouette),
        # keep the mesh hit; a ray that converged outside the rim passes the face.
        slid_off = converged & ~inside
        keep_mesh = ~ok & ~slid_off & (self.footprint_radius(o + t0[:, None] * d) < 1.0)
        t = np.where(keep_mesh, t0, t)
        return t, ok | keep_mesh

    def albedo(self, points: np.ndarray, noise: PartNoise) -> np.ndarray:
        u, v = self._uv(points[:, 0], points[:, 1])

        def blob(u0: float, v0: float, su: float, sv: float) -> np.ndarray:
            return np.exp(-0.5 * ((u - u0) / su) ** 2 - 0.5 * ((v - v0) / sv) ** 2)

        skin = mix(SKIN, (0.80, 0.55, 0.48), 0.5 + 0.5 * noise.hue(points))
        col = mix(skin, LIPS, 1.3 * blob(0.0, -0.5, 0.2, 0.07))
        eyes = blob(-0.36, 0.25, 0.06, 0.05) + blob(0.36, 0.25, 0.06, 0.05)
        brows = blob(-0.36, 0.45, 0.16, 0.035) + blob(0.36, 0.45, 0.16, 0.035)
        col = mix(col, EYES, 1.2 * eyes)
        col = mix(col, BROWS, 1.1 * brows)
        shade = (0.82 + 0.18 * noise.fine(points)) * (0.95 + 0.05 * noise.coarse(points))
        return np.clip(col * shade[:, None], 0.0, 1.0)


def _grid_size(face: FaceRelief, resolution: float) -> int:
    check_positive(resolution, "resolution")
    return max(9, math.ceil(2.0 * max(face.semi_axes) / resolution) + 1)


@lru_cache(maxsize=16)
def _face_grid(face: FaceRelief, resolution: float) -> tuple[np.ndarray, np.ndarray]:
    n = _grid_size(face, resolution)
    s = np.linspace(-1.0, 1.0, n)
    U, V = np.meshgrid(s, s)
    # Square to disc ("elliptical grid mapping"): the square's edges land on the unit circle.
    X = U * np.sqrt(1.0 - 0.5 * V * V)
    Y = V * np.sqrt(1.0 - 0.5 * U * U)
    x, y = face.uv_to_xy(X.ravel(), Y.ravel())
    faces = grid_triangles(np.stack([X, Y], axis=2))
    verts = face.surface_point(x, y)
    rim = face.rim(resolution)
    verts[rim, 2] = face.base  # exactly on the ground
    verts.flags.writeable = False
    faces.flags.writeable = False
    return verts, faces


@lru_cache(maxsize=8)
def _raycasting_scene(face: FaceRelief) -> Any:
    import open3d as o3d

    v, f = face.grid(min(face.semi_axes) / 120.0)
    shift = np.array([face.center[0], face.center[1], face.base])
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor.from_numpy(np.ascontiguousarray(v - shift, dtype=np.float32)),
        o3d.core.Tensor.from_numpy(np.ascontiguousarray(f, dtype=np.uint32)),
    )
    return scene
