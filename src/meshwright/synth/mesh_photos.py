"""Photos of a textured (or vertex-coloured) :class:`~meshwright.core.mesh.Mesh` from known
cameras, with per-photo exposure and per-pixel ground truth (issue 11: the real-mesh check of
the texture layer renders ``spot_textured`` into photos and re-textures it from them).

The renderer is an exact ray caster, one ray per pixel centre:

1. each pixel centre ``(u, v)`` of the *distorted* image is undistorted with the camera's own
   ``Camera.pixels_to_normalized`` (Newton, ~1e-12) into a world ray
   (:func:`meshwright.synth.render.camera_rays`), so lens distortion is rendered exactly;
2. Open3D's ``RaycastingScene.cast_rays`` (Embree, float32) finds the first triangle hit;
3. the hit is recomputed in float64 on that triangle (Moeller-Trumbore), so points, depths and
   barycentrics are exact to ~1e-12 (relative) whatever float32 did; barycentrics that float32
   put just outside the chosen triangle (a hit on the shared edge) are clamped onto it;
4. colour = albedo x shading, where the albedo is the texture sampled bilinearly at the
   interpolated UV (:func:`sample_texture`; texel ``(row, col)`` has its centre at
   ``u = (col + 0.5) / w``, ``v = 1 - (row + 0.5) / h``; clamp to edge) or the interpolated
   vertex colours, in digital numbers / 255 as linear radiance; shading is none (the albedo
   itself, the default, so that a re-texturing can be compared with the albedo) or Lambert
   with a :class:`~meshwright.synth.render.Lighting` (two-sided interpolated vertex normals,
   optional shadow rays);
5. the exposure model of :func:`meshwright.synth.render.expose` (gain, gamma, white balance,
   Gaussian noise), as :func:`meshwright.synth.photos.photo_set` uses it: with gain ``g``,
   gamma 1, white balance 1 and no noise a pixel is ``round(255 clip(g * albedo / 255))``.

Written by hand here: steps 3-5 and the bookkeeping (Open3D does the ray/BVH part).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Literal

import numpy as np

from meshwright.core.camera import Camera
from meshwright.core.checks import check_array, check_positive, frozen
from meshwright.core.errors import ValidationError
from meshwright.core.mesh import Mesh
from meshwright.synth.parts import as_tuple, rows_times
from meshwright.synth.render import Lighting, camera_rays, expose, pixel_grid
from meshwright.synth.viewpoints import intrinsics, look_at

ColourSource = Literal["auto", "texture", "vertex"]

# rays per Open3D call: keeps the float32 ray buffer and the float64 refinement near 100 MB
_RAY_CHUNK = 1 << 20


def sample_texture(texture: Any, uv: Any) -> np.ndarray:
    """Bilinear texture lookup at texture coordinates.

    Args:
        texture: (h, w, 3) uint8 (or float) image, row 0 at the top.
        uv: (n, 2) float64 texture coordinates, u right, v up, [0, 1] across the image; texel
            ``(row, col)`` has its centre at ``((col + 0.5) / w, 1 - (row + 0.5) / h)``.
            Coordinates beyond the image (or the outer half texel) clamp to the edge.

    Returns:
        (n, 3) float64 colours in the texture's values (0..255 for uint8).
    """
    tex = np.asarray(texture)
    if tex.ndim != 3 or tex.shape[2] != 3 or min(tex.shape[:2]) == 0:
        raise ValidationError(f"`texture` must be an (h, w, 3) image, got shape {tex.shape}")
    coords = check_array(uv, "uv", shape=(None, 2), dtype=np.float64)
    h, w = tex.shape[:2]
    x = np.clip(coords[:, 0] * w - 0.5, 0.0, w - 1.0)
    y = np.clip((1.0 - coords[:, 1]) * h - 0.5, 0.0, h - 1.0)
    x0 = np.minimum(np.floor(x).astype(np.int64), w - 1)
    y0 = np.minimum(np.floor(y).astype(np.int64), h - 1)
    x1 = np.minimum(x0 + 1, w - 1)
    y1 = np.minimum(y0 + 1, h - 1)
    fx = (x - x0)[:, None]
    fy = (y - y0)[:, None]
    t = tex.astype(np.float64, copy=False)
    top = t[y0, x0] * (1.0 - fx) + t[y0, x1] * fx
    bottom = t[y1, x0] * (1.0 - fx) + t[y1, x1] * fx
    return np.asarray(top * (1.0 - fy) + bottom * fy)


@dataclass(frozen=True, eq=False)
class MeshHits:
    """First hits of n rays on a mesh (float64, refined on the hit triangle).

    Attributes:
        t: (n,) float64 distance along the unit ray direction, mesh unit; inf where no hit.
        face: (n,) int64 face index, -1 where no hit.
        barycentric: (n, 3) float64 weights of the face's corners 0, 1, 2 (>= 0, sum 1);
            NaN where no hit.
        points: (n, 3) float64 hit points, mesh unit; NaN where no hit.
    """

    t: np.ndarray
    face: np.ndarray
    barycentric: np.ndarray
    points: np.ndarray

    @property
    def hit(self) -> np.ndarray:
        """(n,) bool: the ray hit the mesh."""
        return self.face >= 0


class MeshCaster:
    """An Open3D ``RaycastingScene`` of one mesh with float64 refinement of every hit.

    Build it once and cast many rays (every photo of a set uses the same one).
    """

    def __init__(self, mesh: Mesh) -> None:
        import open3d as o3d

        if not isinstance(mesh, Mesh):
            raise ValidationError(f"`mesh` must be a Mesh, got {type(mesh).__name__}")
        if mesh.n_faces == 0:
            raise ValidationError("the mesh has no faces: there is nothing to render")
        self.mesh = mesh
        self._tri = mesh.triangles()
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(
            o3d.core.Tensor(np.ascontiguousarray(mesh.vertices, dtype=np.float32)),
            o3d.core.Tensor(np.ascontiguousarray(mesh.faces, dtype=np.uint32)),
        )

    def cast(self, origins: Any, directions: Any) -> MeshHits:
        """First hits of rays.

        Args:
            origins: (n, 3) float64 ray origins, mesh unit.
            directions: (n, 3) float64 unit directions; zero rows hit nothing.

        Returns:
            MeshHits, exact in float64 on the triangle Open3D found.
        """
        import open3d as o3d

        o = check_array(origins, "origins", shape=(None, 3), dtype=np.float64)
        d = check_array(directions, "directions", shape=(len(o), 3), dtype=np.float64)
        n = len(o)
        face = np.full(n, -1, dtype=np.int64)
        t_out = np.full(n, np.inf)
        bary = np.full((n, 3), np.nan)
        invalid = o3d.t.geometry.RaycastingScene.INVALID_ID
        for start in range(0, n, _RAY_CHUNK):
            sl = slice(start, min(start + _RAY_CHUNK, n))
            rays = np.hstack([o[sl], d[sl]]).astype(np.float32)
            ans = self._scene.cast_rays(o3d.core.Tensor(rays))
            ids = ans["primitive_ids"].numpy().astype(np.int64)
            good = (ids != invalid) & np.any(d[sl] != 0, axis=1)
            idx = np.flatnonzero(good) + start
            if not len(idx):
                continue
            f = ids[good]
            t_ref, w = self._refine(o[idx], d[idx], f)
            uvs32 = ans["primitive_uvs"].numpy()[good].astype(np.float64)
            t32 = ans["t_hit"].numpy()[good].astype(np.float64)
            # degenerate (zero-area) triangles: keep Open3D's float32 answer
            bad = ~np.isfinite(t_ref)
            t_ref[bad] = t32[bad]
            w[bad] = np.column_stack(
                [1.0 - uvs32[bad, 0] - uvs32[bad, 1], uvs32[bad, 0], uvs32[bad, 1]]
            )
            face[idx] = f
            t_out[idx] = t_ref
            bary[idx] = w
        points = np.where(
            face[:, None] >= 0, o + np.where(face >= 0, t_out, 0.0)[:, None] * d, np.nan
        )
        return MeshHits(frozen(t_out), frozen(face), frozen(bary), frozen(points))

    def _refine(
        self, o: np.ndarray, d: np.ndarray, face: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Moeller-Trumbore in float64 on the given faces: (k,) t and (k, 3) clamped weights."""
        tri = self._tri[face]
        e1 = tri[:, 1] - tri[:, 0]
        e2 = tri[:, 2] - tri[:, 0]
        pvec = np.cross(d, e2)
        det = np.einsum("ij,ij->i", e1, pvec)
        tvec = o - tri[:, 0]
        qvec = np.cross(tvec, e1)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / det
            u = np.einsum("ij,ij->i", tvec, pvec) * inv
            v = np.einsum("ij,ij->i", d, qvec) * inv
            t = np.einsum("ij,ij->i", e2, qvec) * inv
        scale = np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1)
        t[~(np.abs(det) > 1e-14 * scale)] = np.nan
        w = np.column_stack([1.0 - u - v, u, v])
        w = np.clip(np.nan_to_num(w, nan=1.0 / 3.0), 0.0, None)
        w /= w.sum(axis=1, keepdims=True)
        return t, w


@dataclass(frozen=True, eq=False)
class MeshRendering:
    """A photo of a mesh and the ground truth behind every pixel centre.

    Attributes:
        image: (h, w, 3) uint8 RGB photo.
        mask: (h, w) bool: the pixel centre's ray hits the mesh.
        face: (h, w) int64 face index seen at the pixel centre, -1 where none.
        barycentric: (h, w, 3) float64 weights of that face's corners; NaN where none.
        uv: (h, w, 2) float64 interpolated texture coordinate; NaN where none or no UVs.
        depth: (h, w) float64 camera z of the surface point, mesh unit; 0 where none.
        points: (h, w, 3) float64 world points, mesh unit; NaN where none.
        albedo: (h, w, 3) float64 albedo in digital numbers (0..255, unrounded, before
            shading and exposure); NaN where none.
        shade: (h, w) float64 light factor (1 without lighting); NaN where none.
        camera: the camera.
        meta: exposure settings (exposure, gamma, white_balance, noise) and the colour
            source (``"texture"`` or ``"vertex"``) and shading (``"none"`` or ``"lambert"``).
    """

    image: np.ndarray
    mask: np.ndarray
    face: np.ndarray
    barycentric: np.ndarray
    uv: np.ndarray
    depth: np.ndarray
    points: np.ndarray
    albedo: np.ndarray
    shade: np.ndarray
    camera: Camera
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in (
            "image",
            "mask",
            "face",
            "barycentric",
            "uv",
            "depth",
            "points",
            "albedo",
            "shade",
        ):
            object.__setattr__(self, name, frozen(np.asarray(getattr(self, name))))
        object.__setattr__(self, "meta", MappingProxyType(dict(self.meta)))


def _colour_source(mesh: Mesh, colour: ColourSource) -> Literal["texture", "vertex"]:
    if colour not in ("auto", "texture", "vertex"):
        raise ValidationError(f"`colour` must be 'auto', 'texture' or 'vertex', got {colour!r}")
    if colour in ("auto", "texture") and mesh.texture is not None:
        return "texture"
    if colour in ("auto", "vertex") and mesh.vertex_colors is not None:
        return "vertex"
    if colour == "texture":
        raise ValidationError("the mesh has no texture (`colour='texture'`)")
    if colour == "vertex":
        raise ValidationError("the mesh has no vertex colours (`colour='vertex'`)")
    raise ValidationError(
        "the mesh has neither a texture (with UVs) nor vertex colours: there is no colour to render"
    )


def _exposure_meta(
    exposure: float, gamma: float, white_balance: Any, noise: float
) -> dict[str, Any]:
    return {
        "exposure": check_positive(exposure, "exposure"),
        "gamma": check_positive(gamma, "gamma"),
        "white_balance": as_tuple(white_balance, "white_balance", 3),
        "noise": float(noise),
    }


def _render(
    caster: MeshCaster,
    camera: Camera,
    *,
    colour: ColourSource,
    lighting: Lighting | None,
    exposure: float,
    gamma: float,
    white_balance: Any,
    noise: float,
    background: Any,
    rng: np.random.Generator,
) -> MeshRendering:
    mesh = caster.mesh
    if not isinstance(camera, Camera):
        raise ValidationError(f"`camera` must be a Camera, got {type(camera).__name__}")
    if not np.isfinite(noise) or noise < 0:
        raise ValidationError(f"`noise` must be a finite number >= 0, got {noise!r}")
    meta = _exposure_meta(exposure, gamma, white_balance, noise)
    source = _colour_source(mesh, colour)
    bg = np.asarray(as_tuple(background, "background", 3))
    w, h = camera.width, camera.height
    o, d = camera_rays(camera, pixel_grid(w, h))
    hits = caster.cast(o, d)
    hit = hits.hit
    f = hits.face[hit]
    wts = hits.barycentric[hit]
    n = len(hit)
    uv = np.full((n, 2), np.nan)
    if mesh.uvs is not None and len(f):
        uv[hit] = np.einsum("ij,ijk->ik", wts, mesh.uvs[f])
    albedo = np.full((n, 3), np.nan)
    if len(f):
        if source == "texture":
            albedo[hit] = sample_texture(mesh.texture, uv[hit])
        else:
            assert mesh.vertex_colors is not None
            cols = np.asarray(mesh.vertex_colors, dtype=np.float64)[mesh.faces[f]]
            albedo[hit] = np.einsum("ij,ijk->ik", wts, cols)
    shade = np.where(hit, 1.0, np.nan)
    if lighting is not None and len(f):
        shade[hit] = _lambert(caster, f, wts, hits.points[hit], d[hit], lighting)
    radiance = np.tile(bg, (n, 1))
    radiance[hit] = albedo[hit] / 255.0 * shade[hit, None]
    image = expose(
        radiance,
        exposure=meta["exposure"],
        gamma=meta["gamma"],
        white_balance=meta["white_balance"],
        noise=meta["noise"],
        rng=rng,
    )
    depth = np.zeros(n)
    if len(f):
        depth[hit] = rows_times(hits.points[hit] - camera.center, camera.R[2])
    meta.update(colour=source, shading="none" if lighting is None else "lambert")
    return MeshRendering(
        image=image.reshape(h, w, 3),
        mask=hit.reshape(h, w),
        face=hits.face.reshape(h, w),
        barycentric=hits.barycentric.reshape(h, w, 3),
        uv=uv.reshape(h, w, 2),
        depth=depth.reshape(h, w),
        points=hits.points.reshape(h, w, 3),
        albedo=albedo.reshape(h, w, 3),
        shade=shade.reshape(h, w),
        camera=camera,
        meta=meta,
    )


def _lambert(
    caster: MeshCaster,
    face: np.ndarray,
    weights: np.ndarray,
    points: np.ndarray,
    view: np.ndarray,
    lighting: Lighting,
) -> np.ndarray:
    """(k,) ``ambient + diffuse max(0, n . l)`` with two-sided smooth normals (and shadows)."""
    mesh = caster.mesh
    vn = mesh.computed_vertex_normals()
    nrm = np.einsum("ij,ijk->ik", weights, vn[mesh.faces[face]])
    fn = mesh.face_normals()[face]
    length = np.linalg.norm(nrm, axis=1, keepdims=True)
    nrm = np.where(length > 1e-12, nrm / np.where(length > 0, length, 1.0), fn)
    # two-sided: a face seen from its back is lit as seen from its front
    flip = np.einsum("ij,ij->i", nrm, view) > 0
    nrm[flip] *= -1.0
    light = np.asarray(lighting.direction)
    cos = np.maximum(nrm @ light, 0.0)
    if lighting.shadows:
        lit = np.flatnonzero(cos > 0)
        if len(lit):
            span = float(np.linalg.norm(np.ptp(mesh.vertices, axis=0)))
            origin = points[lit] + 1e-5 * span * nrm[lit]
            blocked = caster.cast(origin, np.broadcast_to(light, origin.shape).copy()).hit
            cos[lit[blocked]] = 0.0
    return np.asarray(lighting.ambient + lighting.diffuse * cos)


def render_mesh(
    mesh: Mesh,
    camera: Camera,
    *,
    colour: ColourSource = "auto",
    lighting: Lighting | None = None,
    exposure: float = 1.0,
    gamma: float = 1.0,
    white_balance: Any = (1.0, 1.0, 1.0),
    noise: float = 0.0,
    background: Any = (0.0, 0.0, 0.0),
    seed: int = 0,
) -> MeshRendering:
    """Ray-cast one photo of ``mesh`` through ``camera`` (see the module docstring).

    Args:
        mesh: the mesh, with a texture (and UVs) or vertex colours.
        camera: intrinsics, distortion and pose (mesh unit); the photo is
            ``camera.height x camera.width``.
        colour: ``"auto"`` (the texture if there is one, else vertex colours), ``"texture"`` or
            ``"vertex"``.
        lighting: None (default): the albedo itself; a ``Lighting``: Lambert shading.
        exposure, gamma, white_balance, noise: the exposure model of
            :func:`meshwright.synth.render.expose` (noise in digital numbers).
        background: linear radiance (0..1 per channel) where rays miss the mesh.
        seed: seed of the sensor noise.

    Returns:
        MeshRendering: the photo and its per-pixel ground truth.
    """
    return _render(
        MeshCaster(mesh),
        camera,
        colour=colour,
        lighting=lighting,
        exposure=exposure,
        gamma=gamma,
        white_balance=white_balance,
        noise=noise,
        background=background,
        rng=np.random.default_rng(seed),
    )


def render_mesh_colours(
    mesh: Mesh, camera: Camera, *, colour: ColourSource = "auto"
) -> tuple[np.ndarray, np.ndarray]:
    """The mesh's own colours (texture or vertex colours) as ``camera`` sees them: unlit, no
    exposure, no noise, the camera's distortion included (for comparing a re-textured model
    with a photo).

    Returns:
        ((h, w, 3) uint8 image, black where nothing is seen; (h, w) bool mask of pixels that
        see the mesh).
    """
    r = render_mesh(mesh, camera, colour=colour)
    return np.asarray(r.image), np.asarray(r.mask)


@dataclass(frozen=True, eq=False)
class MeshPhotos:
    """Photos of a mesh with their cameras, exposures and per-pixel ground truth.

    Attributes:
        images: n (h_i, w_i, 3) uint8 photos.
        cameras: n posed cameras (mesh unit).
        gains: (n,) float64 exposure gains.
        gammas: (n,) float64 gammas.
        white_balance: (n, 3) float64 per-channel gains.
        noise: Gaussian sensor noise, digital numbers.
        renderings: n :class:`MeshRendering` (mask, face, barycentric, uv, depth, points,
            albedo per pixel).
    """

    images: tuple[np.ndarray, ...]
    cameras: tuple[Camera, ...]
    gains: np.ndarray
    gammas: np.ndarray
    white_balance: np.ndarray
    noise: float
    renderings: tuple[MeshRendering, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "images", tuple(frozen(np.asarray(a)) for a in self.images))
        for name in ("gains", "gammas", "white_balance"):
            object.__setattr__(self, name, frozen(np.asarray(getattr(self, name))))

    @property
    def masks(self) -> tuple[np.ndarray, ...]:
        """n (h, w) bool: pixels that see the mesh."""
        return tuple(r.mask for r in self.renderings)

    @property
    def faces(self) -> tuple[np.ndarray, ...]:
        """n (h, w) int64: face seen per pixel, -1 where none."""
        return tuple(r.face for r in self.renderings)

    def __len__(self) -> int:
        return len(self.images)


def mesh_photos(
    mesh: Mesh,
    cameras: Sequence[Camera],
    *,
    gains: Sequence[float] | None = None,
    gammas: Sequence[float] | None = None,
    white_balance: Sequence[Sequence[float]] | None = None,
    noise: float = 0.0,
    colour: ColourSource = "auto",
    lighting: Lighting | None = None,
    background: Any = (0.0, 0.0, 0.0),
    seed: int = 0,
) -> MeshPhotos:
    """Render ``mesh`` through every camera, each photo with its own exposure.

    Args:
        mesh: the mesh, with a texture (and UVs) or vertex colours.
        cameras: posed cameras (e.g. :func:`cameras_around`), mesh unit.
        gains: (n,) exposure gains; default photo 0 at 1, the others U(0.8, 1.2).
        gammas: (n,) gammas; default 1 (linear photos).
        white_balance: (n, 3) per-channel gains; default 1.
        noise: Gaussian sensor noise, digital numbers (the same for all photos).
        colour, lighting, background: see :func:`render_mesh`.
        seed: seeds the default gains and the noise.

    Returns:
        MeshPhotos.
    """
    cams = tuple(cameras)
    n = len(cams)
    if n == 0:
        raise ValidationError("`cameras` must hold at least one camera")
    rng = np.random.default_rng(seed)
    g_default = rng.uniform(0.8, 1.2, n)
    g_default[0] = 1.0
    g = g_default if gains is None else check_array(gains, "gains", shape=(n,), dtype=np.float64)
    gm = (
        np.ones(n)
        if gammas is None
        else check_array(gammas, "gammas", shape=(n,), dtype=np.float64)
    )
    wb = (
        np.ones((n, 3))
        if white_balance is None
        else check_array(white_balance, "white_balance", shape=(n, 3), dtype=np.float64)
    )
    if np.any(g <= 0) or np.any(gm <= 0) or np.any(wb <= 0):
        raise ValidationError("`gains`, `gammas` and `white_balance` must be > 0")
    caster = MeshCaster(mesh)
    renderings = []
    for i, cam in enumerate(cams):
        if not isinstance(cam, Camera):
            raise ValidationError(f"`cameras[{i}]` must be a Camera, got {type(cam).__name__}")
        renderings.append(
            _render(
                caster,
                cam,
                colour=colour,
                lighting=lighting,
                exposure=float(g[i]),
                gamma=float(gm[i]),
                white_balance=tuple(wb[i]),
                noise=noise,
                background=background,
                rng=np.random.default_rng(int(rng.integers(2**31))),
            )
        )
    return MeshPhotos(
        tuple(r.image for r in renderings), cams, g, gm, wb, float(noise), tuple(renderings)
    )


def bounding_sphere(mesh: Mesh) -> tuple[np.ndarray, float]:
    """Centre (3,) of the mesh's bounding box and the radius (mesh unit) of the sphere around
    it that holds every vertex."""
    if not isinstance(mesh, Mesh) or mesh.n_vertices == 0:
        raise ValidationError("`mesh` must be a Mesh with vertices")
    box = mesh.bounds()
    centre = 0.5 * (box[0] + box[1])
    radius = float(np.linalg.norm(mesh.vertices - centre, axis=1).max())
    if radius <= 0:
        raise ValidationError("the mesh's vertices all coincide: it has no extent to look at")
    return centre, radius


def cameras_around(
    mesh: Mesh,
    n: int,
    *,
    width: int = 640,
    height: int = 480,
    hfov_deg: float = 45.0,
    fx: float | None = None,
    dist: Sequence[float] | None = None,
    elevations_deg: Sequence[float] = (30.0, -10.0),
    start_deg: float = 0.0,
    up: Any = (0.0, 0.0, 1.0),
    fill: float = 0.9,
    name_format: str = "photo_{:02d}",
) -> tuple[Camera, ...]:
    """``n`` cameras around a mesh's bounding sphere, all looking at its centre.

    Azimuths are spread evenly over 360 deg from ``start_deg`` (measured about ``up`` as
    :func:`meshwright.synth.viewpoints.view_from` measures them about z: 0 is on the -y side
    for z up); elevations above the plane normal to ``up`` cycle through ``elevations_deg``.
    The distance makes the bounding sphere span ``fill`` of the narrower half field of view,
    so the whole mesh is in every photo.

    Args:
        mesh: the mesh (its unit is the cameras' unit).
        n: number of cameras, >= 1.
        width, height: image size, pixels.
        hfov_deg, fx: horizontal field of view, or the focal length in pixels (wins).
        dist: Brown distortion (k1, k2, p1, p2, k3) of every camera.
        elevations_deg: elevations, cycled.
        start_deg: azimuth of the first camera.
        up: the mesh's up direction (spot: (0, 1, 0)).
        fill: fraction (0, 1] of the half field of view the sphere takes.
        name_format: camera names, formatted with the camera index.

    Returns:
        n cameras (:func:`~meshwright.synth.viewpoints.intrinsics` placed with
        :func:`~meshwright.synth.viewpoints.look_at`).
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValidationError(f"`n` must be an integer >= 1, got {n!r}")
    if not 0 < float(fill) <= 1:
        raise ValidationError(f"`fill` must be in (0, 1], got {fill!r}")
    elevations = [float(e) for e in elevations_deg]
    if not elevations or not all(-90 < e < 90 for e in elevations):
        raise ValidationError(
            f"`elevations_deg` must be angles strictly between -90 and 90, got {elevations_deg!r}"
        )
    centre, radius = bounding_sphere(mesh)
    cam = intrinsics(width, height, fx=fx, hfov_deg=hfov_deg, dist=dist)
    half = min(math.atan((cam.width / 2.0) / cam.fx), math.atan((cam.height / 2.0) / cam.fy))
    distance = radius / math.sin(float(fill) * half)
    z_axis = np.array(as_tuple(up, "up", 3))
    if np.linalg.norm(z_axis) == 0:
        raise ValidationError("`up` must not be zero")
    z_axis /= np.linalg.norm(z_axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z_axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x_axis = helper - (helper @ z_axis) * z_axis
    x_axis /= np.linalg.norm(x_axis)
    y_axis = np.cross(z_axis, x_axis)
    cams = []
    for k in range(n):
        az = math.radians(start_deg + 360.0 * k / n)
        el = math.radians(elevations[k % len(elevations)])
        offset = distance * (
            math.sin(az) * math.cos(el) * x_axis
            - math.cos(az) * math.cos(el) * y_axis
            + math.sin(el) * z_axis
        )
        cams.append(look_at(cam, centre + offset, centre, up=z_axis, name=name_format.format(k)))
    return tuple(cams)
