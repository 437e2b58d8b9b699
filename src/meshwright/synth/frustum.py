"""An open truncated cone standing on its small end (a bucket, seed 001's object 2).

A scene part like those of :mod:`meshwright.synth.parts`: a frustum with a vertical axis
through ``center`` (x, y), its wall from ``z = base`` (radius ``bottom_radius``) to the open
rim (radius ``top_radius``) at ``z = base + height``, and its bottom disc raised by
``bottom_height`` inside the wall (as a bucket's is; a disc level with the floor would tie with
it). The surface is the conical wall (zero thickness: both its outside and inside can be seen)
and the bottom disc; the solid used to hide other parts' surface (the ground under the bucket)
is the filled frustum.

Ray/cone intersection is the textbook quadratic of ``x² + y² = (r0 + k z)²`` in float64; the
distances work in the meridian half-plane ``(rho, z)``, where the surface is two segments.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from meshwright.core.checks import check_positive
from meshwright.core.errors import ValidationError
from meshwright.synth.parts import T_MIN, as_color, as_tuple, grid_triangles
from meshwright.synth.texture import PartNoise, mix


def _segment_distance(
    rho: np.ndarray, z: np.ndarray, a: tuple[float, float], b: tuple[float, float]
) -> np.ndarray:
    """(n,) distance from the meridian points (rho, z) to the segment a-b of that half-plane."""
    ax, az = a
    dx, dz = b[0] - ax, b[1] - az
    length2 = dx * dx + dz * dz
    s = np.clip(((rho - ax) * dx + (z - az) * dz) / length2, 0.0, 1.0)
    return np.asarray(np.hypot(rho - ax - s * dx, z - az - s * dz))


@dataclass(frozen=True)
class Frustum:
    """An open-topped truncated cone (bucket): wall and bottom disc, axis along +z.

    Attributes:
        center: (x, y) of the axis, metres.
        base: height of the bottom disc, metres.
        bottom_radius, top_radius: radii at the bottom and at the rim, metres (> 0).
        height: from the wall's foot to the rim, metres (> 0).
        bottom_height: height of the bottom disc above the wall's foot, metres (>= 0, below
            ``height``).
        color: linear RGB base colour of the wall (bands and noise are added).
    """

    center: tuple[float, float] = (0.0, 0.0)
    base: float = 0.0
    bottom_radius: float = 0.1524
    top_radius: float = 0.1829
    height: float = 0.3658
    bottom_height: float = 0.01
    color: tuple[float, float, float] = (0.80, 0.22, 0.16)
    kind: ClassVar[str] = "bucket"

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", as_tuple(self.center, "center", 2))
        object.__setattr__(self, "base", as_tuple(self.base, "base", 1)[0])
        for name in ("bottom_radius", "top_radius", "height"):
            object.__setattr__(self, name, check_positive(getattr(self, name), name))
        object.__setattr__(self, "color", as_color(self.color, "color"))
        zb = as_tuple(self.bottom_height, "bottom_height", 1)[0]
        if not 0.0 <= zb < self.height:
            raise ValidationError(
                f"`bottom_height` must be in [0, height = {self.height:g}) m, got {zb:g}"
            )
        object.__setattr__(self, "bottom_height", zb)

    # -- geometry helpers -------------------------------------------------------------------
    @property
    def slope(self) -> float:
        """dr/dz of the wall."""
        return (self.top_radius - self.bottom_radius) / self.height

    def _meridian(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(rho, z - base) of points (n, 3)."""
        rho = np.hypot(p[:, 0] - self.center[0], p[:, 1] - self.center[1])
        return rho, p[:, 2] - self.base

    @property
    def disc_radius(self) -> float:
        """Radius of the bottom disc (the wall's radius at ``bottom_height``)."""
        return self.bottom_radius + self.slope * self.bottom_height

    def _wall_distance(self, rho: np.ndarray, z: np.ndarray) -> np.ndarray:
        return _segment_distance(rho, z, (self.bottom_radius, 0.0), (self.top_radius, self.height))

    def _disc_distance(self, rho: np.ndarray, z: np.ndarray) -> np.ndarray:
        zb = self.bottom_height
        return _segment_distance(rho, z, (0.0, zb), (self.disc_radius, zb))

    # -- part interface ---------------------------------------------------------------------
    def intersect(self, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ray hits: (n,) distance along the unit direction (inf: miss), (n, 3) normals."""
        k, r0, h = self.slope, self.bottom_radius, self.height
        qx, qy = o[:, 0] - self.center[0], o[:, 1] - self.center[1]
        qz = o[:, 2] - self.base
        dx, dy, dz = d[:, 0], d[:, 1], d[:, 2]
        a = dx * dx + dy * dy - k * k * dz * dz
        r_o = r0 + k * qz
        b = 2.0 * (qx * dx + qy * dy - k * dz * r_o)
        c = qx * qx + qy * qy - r_o * r_o
        best = np.full(len(o), np.inf)
        with np.errstate(divide="ignore", invalid="ignore"):
            disc = b * b - 4.0 * a * c
            root = np.sqrt(np.maximum(disc, 0.0))
            linear = np.abs(a) < 1e-14
            t_lin = np.where(linear & (b != 0), -c / b, np.inf)
            for sign in (-1.0, 1.0):
                t = np.where(linear, t_lin, (-b + sign * root) / (2.0 * a))
                t = np.where(linear | (disc >= 0), t, np.inf)
                z = qz + t * dz
                ok = np.isfinite(t) & (t > T_MIN) & (z >= 0.0) & (z <= h) & (r0 + k * z >= 0)
                best = np.where(ok & (t < best), t, best)
            t_bot = (self.bottom_height - qz) / dz
            px, py = qx + t_bot * dx, qy + t_bot * dy
            rb = self.disc_radius
            ok = np.isfinite(t_bot) & (t_bot > T_MIN) & (px * px + py * py <= rb * rb)
        best = np.where(ok & (t_bot < best), t_bot, best)
        p = o + np.where(np.isfinite(best), best, 0.0)[:, None] * d
        return best, self.normals_at(p)

    def normals_at(self, points: np.ndarray) -> np.ndarray:
        """(n, 3) outward normals of the solid: the wall's, or -z on the bottom disc."""
        rho, z = self._meridian(points)
        wall = self._wall_distance(rho, z)
        bottom = self._disc_distance(rho, z)
        safe = np.where(rho > 0, rho, 1.0)
        n = np.column_stack(
            [
                (points[:, 0] - self.center[0]) / safe,
                (points[:, 1] - self.center[1]) / safe,
                np.full(len(points), -self.slope),
            ]
        )
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        n[bottom < wall] = [0.0, 0.0, -1.0]
        return n

    def surface_distance(self, points: np.ndarray) -> np.ndarray:
        """(n,) distance from each point to the wall or the bottom disc."""
        rho, z = self._meridian(points)
        return np.minimum(self._wall_distance(rho, z), self._disc_distance(rho, z))

    def solid_sdf(self, points: np.ndarray) -> np.ndarray:
        """(n,) signed distance to the filled frustum (negative inside)."""
        rho, z = self._meridian(points)
        top = _segment_distance(rho, z, (0.0, self.height), (self.top_radius, self.height))
        foot = _segment_distance(rho, z, (0.0, 0.0), (self.bottom_radius, 0.0))
        dist = np.minimum(np.minimum(self._wall_distance(rho, z), top), foot)
        inside = (z >= 0) & (z <= self.height) & (rho <= self.bottom_radius + self.slope * z)
        return np.where(inside, -dist, dist)

    def area(self) -> float:
        slant = math.hypot(self.top_radius - self.bottom_radius, self.height)
        return math.pi * (self.bottom_radius + self.top_radius) * slant + math.pi * (
            self.disc_radius**2
        )

    def bounds(self) -> np.ndarray:
        cx, cy = self.center
        r = max(self.top_radius, self.bottom_radius)
        return np.array([[cx - r, cy - r, self.base], [cx + r, cy + r, self.base + self.height]])

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """(n, 3) points uniform on the wall and the bottom disc."""
        r0, r1 = self.bottom_radius, self.top_radius
        slant = math.hypot(r1 - r0, self.height)
        wall_area = math.pi * (r0 + r1) * slant
        on_wall = rng.uniform(size=n) < wall_area / self.area()
        u = rng.uniform(size=n)
        # wall: the radius grows linearly along the slant, density proportional to it
        s = (np.sqrt(r0 * r0 + u * (r1 * r1 - r0 * r0)) - r0) / (r1 - r0) if r1 != r0 else u
        radius = np.where(on_wall, r0 + s * (r1 - r0), self.disc_radius * np.sqrt(u))
        z = np.where(on_wall, s * self.height, self.bottom_height)
        a = rng.uniform(0.0, 2.0 * np.pi, size=n)
        return np.column_stack(
            [
                self.center[0] + radius * np.cos(a),
                self.center[1] + radius * np.sin(a),
                self.base + z,
            ]
        )

    def albedo(self, points: np.ndarray, noise: PartNoise) -> np.ndarray:
        """(n, 3) linear RGB: the base colour, a pale band under the rim, fine noise."""
        _, z = self._meridian(points)
        band = np.clip((z / self.height - 0.82) / 0.04, 0.0, 1.0)
        base = mix(self.color, (0.92, 0.90, 0.85), band)
        shade = (0.78 + 0.22 * noise.fine(points)) * (0.92 + 0.08 * noise.coarse(points))
        return np.clip(base * shade[:, None], 0.0, 1.0)

    def mesh(self, resolution: float) -> tuple[np.ndarray, np.ndarray]:
        """Wall and bottom disc with edges of about ``resolution`` metres, shared rim vertices.

        Returns (v, 3) vertices and (m, 3) faces (wall outward, bottom facing down).
        """
        res = check_positive(resolution, "resolution")
        r0, r1, h = self.bottom_radius, self.top_radius, self.height
        n_a = max(16, math.ceil(2.0 * math.pi * max(r0, r1) / res))
        n_s = max(2, math.ceil(math.hypot(r1 - r0, h) / res) + 1)
        a = np.linspace(0.0, 2.0 * math.pi, n_a + 1)
        s = np.linspace(0.0, 1.0, n_s)
        A, S = np.meshgrid(a, s)  # rows along the slant, columns around
        radius = r0 + S * (r1 - r0)
        wall = np.column_stack([(radius * np.cos(A)).ravel(), (radius * np.sin(A)).ravel()])
        wall = np.column_stack([wall, (S * h).ravel()])
        faces = grid_triangles(np.stack([A, S], axis=2))
        # the seam column n_a repeats column 0
        index = np.arange(n_s * (n_a + 1)).reshape(n_s, n_a + 1)
        index[:, n_a] = index[:, 0]
        faces = index.ravel()[faces]
        # bottom disc: rings from the wall's radius at bottom_height down to the centre
        rb, zb = self.disc_radius, self.bottom_height
        n_r = max(1, math.ceil(rb / res))
        verts = [wall]
        offset = len(wall)
        tri = [faces]
        nxt = np.roll(np.arange(n_a), -1)
        ring_prev = None
        for j in range(n_r, 0, -1):
            rr = rb * j / n_r
            ring = np.column_stack([rr * np.cos(a[:n_a]), rr * np.sin(a[:n_a]), np.full(n_a, zb)])
            verts.append(ring)
            ring_idx = offset + np.arange(n_a)
            offset += n_a
            if ring_prev is not None:
                tri.append(np.column_stack([ring_prev, ring_idx, ring_idx[nxt]]))
                tri.append(np.column_stack([ring_prev, ring_idx[nxt], ring_prev[nxt]]))
            ring_prev = ring_idx
        assert ring_prev is not None
        verts.append(np.array([[0.0, 0.0, zb]]))
        tri.append(np.column_stack([ring_prev, np.full(n_a, offset), ring_prev[nxt]]))
        v = np.concatenate(verts)
        used = np.unique(np.concatenate(tri).ravel())
        remap = np.full(len(v), -1, np.int64)
        remap[used] = np.arange(len(used))
        f = remap[np.concatenate(tri)]
        v = v[used] + np.array([self.center[0], self.center[1], self.base])
        return v, f.astype(np.int64)
