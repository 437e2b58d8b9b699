"""``Scene``: an analytic, textured ground-truth scene in metres, and its presets.

A scene is a tuple of parts (:class:`~meshwright.synth.parts.Ground`,
:class:`~meshwright.synth.face.FaceRelief`, :class:`~meshwright.synth.parts.Sphere`,
:class:`~meshwright.synth.parts.Box`) in one world frame: metres, z up, the ground at z = 0.
Part ``i`` has label ``i`` everywhere (``scene.part_names[i]`` names it); -1 means "no surface".
Everything is a pure function of the scene: the albedo of a point does not depend on the view,
so every camera sees the same texture (the premise of seed 002's multi-image blending).

Ground truth the scene answers:

- ``scene.mesh(resolution=0.003)``: a fine triangulation, vertices exactly on the analytic
  surfaces, vertex colours from the albedo, analytic vertex normals, ``part`` labels on
  vertices and faces. The ground and the face reliefs share their rim vertices (one connected,
  hole-free surface); sphere and box are separate closed components.
- ``scene.sample_surface(n, seed=0)``: points uniform on the *visible* surface (surface hidden
  inside another part, such as the ground under the box or the face, is left out) with analytic
  normals, albedo colours and ``part`` labels.
- ``scene.albedo(points)``, ``scene.normals(points)``, ``scene.label(points)``.

Presets: :func:`default_scene` (face, sphere and box on a ground disc), :func:`face_scene`,
:func:`sphere_scene` (seed 004's 36.10 mm ball by default), :func:`plane_scene`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import ClassVar

import numpy as np
from scipy.spatial import Delaunay

from meshwright.core.checks import check_array, check_positive
from meshwright.core.errors import ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.synth.face import FaceRelief
from meshwright.synth.frustum import Frustum
from meshwright.synth.parts import Box, Ground, Sphere
from meshwright.synth.texture import part_noise

Part = Ground | FaceRelief | Sphere | Box | Frustum
PART_TYPES = (Ground, FaceRelief, Sphere, Box, Frustum)


@dataclass(frozen=True)
class Scene:
    """An analytic scene (see the module docstring).

    Attributes:
        parts: the parts; part ``i`` carries label ``i``. At most one :class:`Ground`.
        texture_seed: seed of the procedural albedo noise (the geometry does not depend on it).
    """

    parts: tuple[Part, ...]
    texture_seed: int = 0
    unit: ClassVar[str] = "m"

    def __post_init__(self) -> None:
        try:
            parts = tuple(self.parts)
        except TypeError:
            raise ValidationError("`parts` must be a sequence of scene parts") from None
        if not parts:
            raise ValidationError("`parts` must hold at least one part")
        for p in parts:
            if not isinstance(p, PART_TYPES):
                raise ValidationError(
                    "`parts` may hold Ground, FaceRelief, Sphere, Box and Frustum, got "
                    f"{type(p).__name__}"
                )
        grounds = [p for p in parts if isinstance(p, Ground)]
        if len(grounds) > 1:
            raise ValidationError(f"a scene holds at most one Ground, got {len(grounds)}")
        for face in (p for p in parts if isinstance(p, FaceRelief)):
            if grounds:
                g = grounds[0]
                if not math.isclose(face.base, g.height, abs_tol=1e-12):
                    raise ValidationError(
                        f"a FaceRelief must sit on the ground: base {face.base} m, "
                        f"ground height {g.height} m"
                    )
                reach = math.hypot(face.center[0] - g.center[0], face.center[1] - g.center[1])
                if reach + max(face.semi_axes) > 0.95 * g.radius:
                    raise ValidationError(
                        "a FaceRelief must lie inside the ground disc with a 5 % margin: "
                        f"it reaches {reach + max(face.semi_axes):.3f} m from the ground centre, "
                        f"the ground radius is {g.radius:.3f} m"
                    )
        if isinstance(self.texture_seed, bool) or not isinstance(
            self.texture_seed, int | np.integer
        ):
            raise ValidationError(f"`texture_seed` must be an integer, got {self.texture_seed!r}")
        object.__setattr__(self, "parts", parts)
        object.__setattr__(self, "texture_seed", int(self.texture_seed))

    # -- parts --------------------------------------------------------------------------------
    @property
    def part_names(self) -> tuple[str, ...]:
        """Name of each part: its kind, numbered from the second of a kind (``sphere_1``)."""
        seen: dict[str, int] = {}
        names = []
        for p in self.parts:
            k = seen.get(p.kind, 0)
            names.append(p.kind if k == 0 else f"{p.kind}_{k}")
            seen[p.kind] = k + 1
        return tuple(names)

    def find(self, kind: str) -> int:
        """Index of the first part of ``kind`` ("ground", "face", "sphere", "box"), or -1."""
        for i, p in enumerate(self.parts):
            if p.kind == kind:
                return i
        return -1

    @property
    def ground(self) -> Ground | None:
        i = self.find("ground")
        return self.parts[i] if i >= 0 else None  # type: ignore[return-value]

    def bounds(self) -> np.ndarray:
        """(2, 3) float64 min and max corner of all parts, metres."""
        b = np.stack([p.bounds() for p in self.parts])
        return np.stack([b[:, 0].min(axis=0), b[:, 1].max(axis=0)])

    def center(self) -> np.ndarray:
        """(3,) centre of the bounds of the objects (all parts but the ground), metres."""
        objects = [p for p in self.parts if not isinstance(p, Ground)]
        if not objects:
            return self.bounds().mean(axis=0)
        b = np.stack([p.bounds() for p in objects])
        return 0.5 * (b[:, 0].min(axis=0) + b[:, 1].max(axis=0))

    # -- point queries ------------------------------------------------------------------------
    def label(self, points: np.ndarray) -> np.ndarray:
        """(n,) int64 index of the part whose surface is nearest to each (n, 3) point."""
        pts = check_array(points, "points", shape=(None, 3), dtype=np.float64)
        dist = np.stack([p.surface_distance(pts) for p in self.parts], axis=1)
        return np.argmin(dist, axis=1).astype(np.int64) if len(pts) else np.zeros(0, np.int64)

    def _labels(self, pts: np.ndarray, labels: np.ndarray | None) -> np.ndarray:
        if labels is None:
            return self.label(pts)
        lab = check_array(labels, "labels", shape=(len(pts),), dtype=np.int64)
        if len(lab) and (lab.min() < 0 or lab.max() >= len(self.parts)):
            raise ValidationError(
                f"`labels` must index the {len(self.parts)} parts, got [{lab.min()}, {lab.max()}]"
            )
        return lab

    def normals(self, points: np.ndarray, *, labels: np.ndarray | None = None) -> np.ndarray:
        """(n, 3) float64 outward unit normals of (n, 3) surface points (labels: (n,) int64)."""
        return self._per_part(points, labels, lambda i, p, q: p.normals_at(q))

    def albedo_linear(self, points: np.ndarray, *, labels: np.ndarray | None = None) -> np.ndarray:
        """(n, 3) float64 linear RGB albedo in [0, 1] of (n, 3) surface points."""
        return self._per_part(
            points, labels, lambda i, p, q: p.albedo(q, part_noise(self.texture_seed, i))
        )

    def _per_part(
        self,
        points: np.ndarray,
        labels: np.ndarray | None,
        fn: Callable[[int, Part, np.ndarray], np.ndarray],
    ) -> np.ndarray:
        """(n, 3) float64: ``fn(i, part, its points)`` evaluated on each part's points."""
        pts = check_array(points, "points", shape=(None, 3), dtype=np.float64)
        lab = self._labels(pts, labels)
        out = np.zeros((len(pts), 3))
        for i, p in enumerate(self.parts):
            sel = lab == i
            if sel.any():
                out[sel] = fn(i, p, pts[sel])
        return out

    def albedo(self, points: np.ndarray, *, labels: np.ndarray | None = None) -> np.ndarray:
        """(n, 3) uint8 RGB albedo of (n, 3) surface points (metres).

        ``labels`` (n,) int64 names each point's part; by default the nearest part.
        """
        lin = self.albedo_linear(points, labels=labels)
        return np.round(255.0 * lin).astype(np.uint8)

    def hidden(self, points: np.ndarray, labels: np.ndarray) -> np.ndarray:
        """(n,) bool: the surface point of part ``labels[i]`` lies on or inside another part."""
        pts = check_array(points, "points", shape=(None, 3), dtype=np.float64)
        lab = self._labels(pts, labels)
        out = np.zeros(len(pts), dtype=bool)
        for i, p in enumerate(self.parts):
            other = lab != i
            if other.any():
                out[other] |= p.solid_sdf(pts[other]) <= 1e-9
        return out

    # -- ground truth -------------------------------------------------------------------------
    def sample_surface(self, n: int, *, seed: int = 0) -> PointCloud:
        """``n`` points uniform on the visible surface, with normals, colours, ``part`` labels.

        Returns:
            PointCloud: points (n, 3) float64 m, normals (n, 3), colors (n, 3) uint8 albedo,
            attributes ``part`` (n,) int64, unit "m".
        """
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 0:
            raise ValidationError(f"`n` must be an integer >= 0, got {n!r}")
        rng = np.random.default_rng(seed)
        areas = np.array([p.area() for p in self.parts])
        pts_out, lab_out, need = [], [], int(n)
        while need > 0:
            m = max(2 * need, 64)
            counts = rng.multinomial(m, areas / areas.sum())
            pts = np.concatenate(
                [p.sample(int(c), rng) for p, c in zip(self.parts, counts, strict=True)]
            )
            lab = np.repeat(np.arange(len(self.parts)), counts)
            order = rng.permutation(m)
            pts, lab = pts[order], lab[order]
            keep = ~self.hidden(pts, lab)
            pts_out.append(pts[keep][:need])
            lab_out.append(lab[keep][:need])
            need -= len(pts_out[-1])
        pts = np.concatenate(pts_out) if pts_out else np.zeros((0, 3))
        lab = np.concatenate(lab_out).astype(np.int64) if lab_out else np.zeros(0, np.int64)
        return PointCloud(
            pts,
            self.albedo(pts, labels=lab),
            self.normals(pts, labels=lab),
            {"part": lab},
            unit="m",
            meta={"source": "meshwright.synth", "part_names": self.part_names},
        )

    def mesh(self, resolution: float = 0.003, *, ground_resolution: float | None = None) -> Mesh:
        """A fine ground-truth triangulation (cached per scene and resolution).

        Args:
            resolution: target edge length on face reliefs, spheres and boxes, metres.
            ground_resolution: lattice spacing on the ground, metres (default 3 x resolution).

        Returns:
            Mesh: vertices (v, 3) float64 on the analytic surfaces, faces (m, 3) int64 CCW from
            outside, vertex colours (albedo), analytic vertex normals, ``part`` (int64) in
            ``vertex_attributes`` and ``face_attributes``, unit "m".
        """
        res = check_positive(resolution, "resolution")
        gres = (
            3.0 * res
            if ground_resolution is None
            else check_positive(ground_resolution, "ground_resolution")
        )
        return _scene_mesh(self, res, gres)


def _ground_triangles(
    ground: Ground, rims: list[np.ndarray], faces: list[FaceRelief], spacing: float
) -> tuple[np.ndarray, np.ndarray, int]:
    """Delaunay triangulation of the ground disc with elliptical holes for the face reliefs.

    The rim points come first in the returned 2D points, so rim point ``k`` of all rims
    concatenated has index ``k``. Returns (p, 2) points, (m, 3) triangles, rim count.
    """
    cx, cy = ground.center
    R = ground.radius
    k = np.arange(-math.ceil(R / spacing), math.ceil(R / spacing) + 1) * spacing
    gx, gy = np.meshgrid(cx + k, cy + k)
    lattice = np.column_stack([gx.ravel(), gy.ravel()])
    lattice = lattice[np.hypot(lattice[:, 0] - cx, lattice[:, 1] - cy) < R - 0.5 * spacing]
    flat = np.column_stack([lattice, np.full(len(lattice), ground.height)])
    keep = np.ones(len(lattice), dtype=bool)
    for face, rim in zip(faces, rims, strict=True):
        gap = np.linalg.norm(np.diff(rim, axis=0), axis=1).max()
        margin = 1.5 * max(spacing, gap) / min(face.semi_axes)
        keep &= face.footprint_radius(flat) > 1.0 + margin
    m = max(16, math.ceil(2.0 * math.pi * R / spacing))
    a = np.linspace(0.0, 2.0 * math.pi, m, endpoint=False)
    ring = np.column_stack([cx + R * np.cos(a), cy + R * np.sin(a)])
    rim_xy = np.concatenate(rims) if rims else np.zeros((0, 2))
    pts = np.concatenate([rim_xy, lattice[keep], ring])
    tri = Delaunay(pts).simplices.astype(np.int64)
    centroid = np.column_stack([pts[tri].mean(axis=1), np.full(len(tri), ground.height)])
    inside = np.zeros(len(tri), dtype=bool)
    for face in faces:
        inside |= face.footprint_radius(centroid) < 1.0
    tri = tri[~inside]
    e1 = pts[tri[:, 1]] - pts[tri[:, 0]]
    e2 = pts[tri[:, 2]] - pts[tri[:, 0]]
    cw = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0] < 0
    tri[cw] = tri[cw][:, [0, 2, 1]]
    return pts, tri, len(rim_xy)


@lru_cache(maxsize=8)
def _scene_mesh(scene: Scene, res: float, gres: float) -> Mesh:
    verts: list[np.ndarray] = []
    tris: list[np.ndarray] = []
    vlab: list[np.ndarray] = []
    flab: list[np.ndarray] = []
    normals: list[np.ndarray] = []
    offset = 0
    face_rims: list[np.ndarray] = []  # global vertex indices of each face's rim
    faces = [(i, p) for i, p in enumerate(scene.parts) if isinstance(p, FaceRelief)]
    ground_i = scene.find("ground")

    def add(v: np.ndarray, f: np.ndarray, label: int, n: np.ndarray) -> int:
        nonlocal offset
        start = offset
        verts.append(v)
        tris.append(f + offset)
        vlab.append(np.full(len(v), label, np.int64))
        flab.append(np.full(len(f), label, np.int64))
        normals.append(n)
        offset += len(v)
        return start

    for i, face in faces:
        v, f = face.grid(res)
        n = face.normals_at(v)
        rim = face.rim(res)
        if ground_i >= 0:
            n[rim] = n[rim] + [0.0, 0.0, 1.0]
            n[rim] /= np.linalg.norm(n[rim], axis=1, keepdims=True)
        start = add(v, f, i, n)
        face_rims.append(start + rim)
    for i, p in enumerate(scene.parts):
        if isinstance(p, Sphere | Frustum):
            v, f = p.mesh(res)
            add(v, f, i, p.normals_at(v))
        elif isinstance(p, Box):
            g = scene.ground
            on_ground = g is not None and abs(p.bounds()[0, 2] - g.height) < 1e-9
            v, f = p.mesh(res, skip_bottom=on_ground)
            n = np.zeros_like(v)
            fn = p.normals_at(v[f].mean(axis=1))
            for k in range(3):  # average the face normals at edges and corners
                np.add.at(n, f[:, k], fn)
            add(v, f, i, n / np.linalg.norm(n, axis=1, keepdims=True))
    if ground_i >= 0:
        ground = scene.parts[ground_i]
        assert isinstance(ground, Ground)
        all_v = np.concatenate(verts) if verts else np.zeros((0, 3))
        rims_xy = [all_v[r, :2] for r in face_rims]
        pts, tri, n_rim = _ground_triangles(ground, rims_xy, [f for _, f in faces], gres)
        new = pts[n_rim:]
        index = np.concatenate(
            [
                np.concatenate(face_rims) if face_rims else np.zeros(0, np.int64),
                offset + np.arange(len(new)),
            ]
        )
        v = np.column_stack([new, np.full(len(new), ground.height)])
        add(v, np.zeros((0, 3), np.int64), ground_i, ground.normals_at(v))
        tris.append(index[tri])
        flab.append(np.full(len(tri), ground_i, np.int64))
    V = np.concatenate(verts)
    F = np.concatenate(tris)
    VL = np.concatenate(vlab)
    return Mesh(
        V,
        F,
        vertex_colors=scene.albedo(V, labels=VL),
        vertex_normals=np.concatenate(normals),
        vertex_attributes={"part": VL},
        face_attributes={"part": np.concatenate(flab)},
        unit="m",
        meta={"source": "meshwright.synth", "part_names": scene.part_names, "resolution": res},
    )


# -- presets ----------------------------------------------------------------------------------
def default_scene(*, texture_seed: int = 0) -> Scene:
    """Face relief, sphere and box on a ground disc of radius 0.6 m (objects within ~0.4 m).

    Parts (labels): 0 ground (z = 0), 1 face (centre (-0.07, 0.02), 0.20 m x 0.26 m, 5 cm high
    dome, ~8 cm at the nose), 2 sphere (r = 0.06 m at (0.15, 0.14, 0.06)), 3 box
    (0.10 x 0.08 x 0.08 m at (0.15, -0.13, 0.04), yaw 25 deg).
    """
    return Scene(
        (
            Ground(center=(0.0, 0.0), radius=0.6),
            FaceRelief(center=(-0.07, 0.02), semi_axes=(0.10, 0.13), height=0.05),
            Sphere(center=(0.15, 0.14, 0.06), radius=0.06),
            Box(center=(0.15, -0.13, 0.04), size=(0.10, 0.08, 0.08), yaw=math.radians(25.0)),
        ),
        texture_seed=texture_seed,
    )


def face_scene(*, height: float = 0.05, texture_seed: int = 0) -> Scene:
    """A face relief (0.20 m x 0.26 m, centred at the origin) on a ground disc of 0.35 m.

    Parts: 0 ground, 1 face.
    """
    return Scene(
        (Ground(radius=0.35), FaceRelief(center=(0.0, 0.0), semi_axes=(0.10, 0.13), height=height)),
        texture_seed=texture_seed,
    )


def sphere_scene(
    radius: float = 0.01805,
    *,
    center: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ground: bool = False,
    texture_seed: int = 0,
) -> Scene:
    """A sphere (default: seed 004's test ball, 36.10 mm diameter) alone or on a ground disc.

    With ``ground``, the disc (radius 10 x the sphere's) touches the sphere's bottom.
    Parts: 0 sphere (and 1 ground).
    """
    r = check_positive(radius, "radius")
    sphere = Sphere(center=center, radius=r)
    parts: tuple[Part, ...] = (sphere,)
    if ground:
        c = sphere.center
        parts = (sphere, Ground(center=(c[0], c[1]), radius=10.0 * r, height=c[2] - r))
    return Scene(parts, texture_seed=texture_seed)


def plane_scene(radius: float = 3.0, *, height: float = 0.0, texture_seed: int = 0) -> Scene:
    """Just a ground disc (radius 3 m): for depth-noise statistics on a plane. Part 0."""
    return Scene((Ground(radius=radius, height=height),), texture_seed=texture_seed)
