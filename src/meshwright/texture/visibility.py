"""Visibility of surface samples in photos: z-buffer or ray casting (seed 000's visibility
analysis; seed 002 eq. 2.18 needs the viewing angle per vertex and photo).

A sample ``p`` with unit normal ``n`` is visible in a camera when it lies in front of the camera,
projects inside the image (and, under lens distortion, not from beyond the fold-over of the
distortion polynomial), faces the camera (``cos = n . (C - p) / |C - p| > 0``) and no other
part of the mesh lies between it and the projection centre ``C``. Two occlusion tests:

- ``"zbuffer"`` (default): the mesh's depth image per camera, from
  :func:`meshwright.geometry.raster.depth_buffer`: the vertices are projected with
  ``Camera.project`` (lens distortion included) and the triangles are rasterised between the
  projected corners in pixel space, so no photo is undistorted. Each of the 2 x 2 pixels
  around the sample's projection is tested (conservative at occlusion edges: a sample within a
  pixel behind an occluder's outline counts as hidden, never the reverse). A pixel is the
  sample's own surface when it shows a face around the sample's vertex (or the sample's face
  or one touching it); otherwise it hides the sample when its depth is nearer than both the
  sample and the sample's tangent plane at that pixel by more than the tolerance. The tangent
  plane keeps a grazing surface, whose depth changes a lot across one pixel, from hiding
  itself; it is trusted for a depth drop of at most 6 z / f (a surface at ~76 deg), so samples
  seen nearly edge-on (beyond ~85 deg) may come out hidden.
- ``"raycast"``: a ray from the camera centre to each sample with Open3D's
  ``RaycastingScene`` (Embree, multi-threaded C++; measured ~2x faster than trimesh's Embree
  binding on the same rays, benchmarks/bench_visibility.py); visible when the first hit is no
  nearer than the sample by more than the tolerance.

Tolerance: an occluder within ``depth_tolerance`` of the sample's tangent plane is taken for
the sample's own (noisy) surface, i.e. ``depth_tolerance / cos`` along the ray (``cos``
floored at 0.5, so at most twice the tolerance). The default, :func:`default_depth_tolerance`,
is twice the median edge length: a plane with Gaussian noise of 0.3 edge lengths seen up to
50 deg off its normal shows no speckle.

Per sample and camera the result also carries what blending weights need
(:func:`meshwright.texture.blend.blend_weights`): the viewing-angle cosine, the distance to
the image border, the distance to the nearest occlusion edge in that view's depth image and the
footprint (projected length of one mesh unit, ``fx / z * cos``).

Occlusion edges: pixels of the depth image next to a neighbour (4-connected) whose depth
differs by more than ``tolerance + 8 z / f`` (a jump that no surface tilted less than ~83 deg
makes between neighbouring pixels), and covered pixels next to empty ones (the silhouette);
distances are OpenCV's ``distanceTransform`` (5 x 5 mask) of that mask, capped at
:data:`OCCLUSION_DISTANCE_CAP` px and read bilinearly at the sample's pixel. Both methods take
them from the z-buffer.

Cameras are processed in threads (the numba kernels release the GIL); the edge mask and the
2 x 2 depth test are numba loops, as no library offers them.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, Literal

import cv2
import numba
import numpy as np

from meshwright.core.camera import Camera, distort_normalized, distortion_jacobian_det
from meshwright.core.checks import check_positive, frozen
from meshwright.core.errors import ValidationError
from meshwright.core.linalg import rows_times
from meshwright.core.mesh import Mesh
from meshwright.geometry.raster import DepthImage, depth_buffer
from meshwright.texture.samples import SurfaceSamples, vertex_samples

__all__ = [
    "OCCLUSION_DISTANCE_CAP",
    "Visibility",
    "default_depth_tolerance",
    "depth_images",
    "occlusion_edge_distance",
    "visibility",
]

#: Occlusion distances are capped here, pixels.
OCCLUSION_DISTANCE_CAP = 64.0
#: The default depth tolerance in median edge lengths.
TOLERANCE_EDGES = 2.0
#: Faces the median edge length is taken over (a regular subsample of larger meshes).
_TOLERANCE_FACES = 100_000
#: Smallest cosine the tolerance divides by (the tolerance grows to 4x at grazing views).
_MIN_COS = 0.5
#: The tangent plane may lower a pixel's expected depth by at most this many z / f (the
#: depth change over the ~1.4 px reach of the 2 x 2 pixels of a surface at ~76 deg, tan = 4):
#: nearly tangent planes do not extrapolate reliably.
_MAX_SLOPE = 6.0
#: A depth jump between neighbouring pixels counts as an occlusion edge above this slope.
_EDGE_SLOPE = 8.0

Method = Literal["zbuffer", "raycast"]


@dataclass(frozen=True, eq=False)
class Visibility:
    """Visibility of n surface samples in k cameras.

    Attributes:
        visible: (n, k) bool: in front, inside the image, front-facing and not occluded.
        pixels: (n, k, 2) float64 projected pixel (u, v) (distortion included); NaN behind
            the camera.
        cos_angle: (n, k) float64 normal . unit vector from the sample to the camera centre.
        depth: (n, k) float64 camera z of the sample, mesh unit (<= 0 behind the camera).
        border_distance: (n, k) float64 pixels from the projected pixel to the nearest image
            border (the edge of the outer pixels); <= 0 outside the image, 0 behind the camera.
        occlusion_distance: (n, k) float64 pixels to the nearest occlusion edge (depth jump or
            silhouette) in that camera's depth image, capped at :data:`OCCLUSION_DISTANCE_CAP`;
            0 where not visible.
        footprint: (n, k) float64 projected length of one mesh unit at the sample, pixels per
            unit (``fx / z * cos``); 0 where back-facing or behind the camera.
        method: "zbuffer" or "raycast".
        depth_tolerance: the base depth tolerance used, mesh unit.
    """

    visible: np.ndarray
    pixels: np.ndarray
    cos_angle: np.ndarray
    depth: np.ndarray
    border_distance: np.ndarray
    occlusion_distance: np.ndarray
    footprint: np.ndarray
    method: str
    depth_tolerance: float = 0.0

    def __post_init__(self) -> None:
        for name in (
            "visible",
            "pixels",
            "cos_angle",
            "depth",
            "border_distance",
            "occlusion_distance",
            "footprint",
        ):
            object.__setattr__(self, name, frozen(np.asarray(getattr(self, name))))

    @property
    def n_samples(self) -> int:
        return int(self.visible.shape[0])

    @property
    def n_cameras(self) -> int:
        return int(self.visible.shape[1])


def default_depth_tolerance(mesh: Mesh) -> float:
    """Default occlusion tolerance: :data:`TOLERANCE_EDGES` x the median edge length (unit).

    Raises:
        ValidationError: the mesh has no face with a positive edge length.
    """
    if mesh.n_faces == 0:
        raise ValidationError("the mesh has no faces: visibility needs a triangle mesh")
    f = mesh.faces
    step = max(1, len(f) // _TOLERANCE_FACES)  # a regular subsample is enough for a median
    tri = mesh.vertices[f[::step]]
    edges = np.linalg.norm(tri - tri[:, [1, 2, 0]], axis=2).ravel()
    edges = edges[edges > 0]
    if edges.size == 0:
        raise ValidationError("every face of the mesh is degenerate (all edges of length 0)")
    return TOLERANCE_EDGES * float(np.median(edges))


def _valid_projection(cam: Camera, pc: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """(n,) bool: camera-frame points ``pc`` in front whose projection is the distortion's true
    one (``xy`` = their undistorted normalised coordinates).

    Far outside the image a distortion polynomial folds over and maps points back into the
    frame; keep points whose undistorted radius stays within the image's undistorted
    footprint (plus 10 %) and where the distortion is locally invertible.
    """
    ok = pc[:, 2] > 0
    if not np.any(cam.dist):
        return ok
    limit = 1.1 * _undistorted_radius(cam)
    with np.errstate(invalid="ignore"):
        ok &= xy[:, 0] ** 2 + xy[:, 1] ** 2 <= limit * limit
    sel = np.flatnonzero(ok)
    ok[sel] = distortion_jacobian_det(xy[sel], cam.dist) > 0
    return ok


def _undistorted_radius(cam: Camera) -> float:
    """Largest undistorted normalised radius of the image border's pixels."""
    w, h = cam.width, cam.height
    su = np.linspace(-0.5, w - 0.5, 257)
    sv = np.linspace(-0.5, h - 0.5, 257)
    border = np.concatenate(
        [
            np.column_stack([su, np.full_like(su, -0.5)]),
            np.column_stack([su, np.full_like(su, h - 0.5)]),
            np.column_stack([np.full_like(sv, -0.5), sv]),
            np.column_stack([np.full_like(sv, w - 0.5), sv]),
        ]
    )
    xy = cam.pixels_to_normalized(border)
    r = np.hypot(xy[:, 0], xy[:, 1])
    r = r[np.isfinite(r)]
    if r.size < len(border):  # part of the border does not undistort: the fold is in the image
        return float(r.max(initial=0.0)) / 1.1
    return float(r.max())


def _project(cam: Camera, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``Camera.project`` split up to keep its parts: camera-frame points (n, 3), pixels (n, 2)
    (NaN where not validly projected, see :func:`_valid_projection`) and the valid mask."""
    pc = cam.world_to_camera(points)
    with np.errstate(divide="ignore", invalid="ignore"):
        xy = pc[:, :2] / pc[:, 2:]
    valid = _valid_projection(cam, pc, xy)
    xy[~valid] = np.nan
    uv = cam.normalized_to_pixels(distort_normalized(xy, cam.dist))
    return pc, uv, valid


def depth_images(mesh: Mesh, cameras: Sequence[Camera]) -> list[DepthImage]:
    """The mesh's depth image in each camera (see :func:`meshwright.geometry.raster.depth_buffer`).

    Returns:
        k :class:`~meshwright.geometry.raster.DepthImage`: (h, w) camera z (unit, inf where
        empty) and face index (-1 where empty) per camera.
    """
    out = []
    for cam in cameras:
        pc, uv, _ = _project(cam, mesh.vertices)
        out.append(depth_buffer(uv, pc[:, 2], mesh.faces, width=cam.width, height=cam.height))
    return out


@numba.njit(cache=True, nogil=True)
def _not_edge(depth: np.ndarray, tolerance: float, slope: float) -> np.ndarray:
    """(h, w) uint8: 0 on occlusion-edge pixels, 1 elsewhere (see occlusion_edge_distance)."""
    h, w = depth.shape
    out = np.ones((h, w), dtype=np.uint8)
    for i in range(h):
        for j in range(w):
            d = depth[i, j]
            here = np.isfinite(d)
            for di, dj in ((0, 1), (1, 0)):
                ii, jj = i + di, j + dj
                if ii >= h or jj >= w:
                    continue
                e = depth[ii, jj]
                there = np.isfinite(e)
                if here and there:
                    if abs(d - e) > tolerance + slope * min(d, e):
                        out[i, j] = 0
                        out[ii, jj] = 0
                elif here:
                    out[i, j] = 0
                elif there:
                    out[ii, jj] = 0
    return out


def occlusion_edge_distance(
    depth: np.ndarray, fx: float, tolerance: float, *, cap: float = OCCLUSION_DISTANCE_CAP
) -> np.ndarray:
    """(h, w) float32 pixels to the nearest occlusion edge of a depth image, capped at ``cap``.

    Args:
        depth: (h, w) float64 camera z, inf where empty.
        fx: focal length, pixels.
        tolerance: depth tolerance, the depth image's unit.
        cap: largest distance returned, pixels.

    Edge pixels: 4-neighbours whose depths (both finite) differ by more than
    ``tolerance + 8 z / fx`` (both pixels are marked), and finite pixels next to empty (inf)
    ones (the silhouette). An image without edges is ``cap`` everywhere.
    """
    mask = _not_edge(np.ascontiguousarray(depth, dtype=np.float64), tolerance, _EDGE_SLOPE / fx)
    if mask.all():
        return np.full(depth.shape, cap, dtype=np.float32)
    dist = cv2.distanceTransform(mask, cv2.DIST_L2, cv2.DIST_MASK_5)
    return np.minimum(dist, np.float32(cap))


def _bilinear(image: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear lookup of an (h, w) image at (n, 2) pixels (centres at integers), clamped."""
    h, w = image.shape
    u = np.clip(uv[:, 0], 0.0, w - 1.0)
    v = np.clip(uv[:, 1], 0.0, h - 1.0)
    j0 = np.minimum(np.floor(u).astype(np.int64), w - 2) if w > 1 else np.zeros(len(u), np.int64)
    i0 = np.minimum(np.floor(v).astype(np.int64), h - 2) if h > 1 else np.zeros(len(v), np.int64)
    j1 = np.minimum(j0 + 1, w - 1)
    i1 = np.minimum(i0 + 1, h - 1)
    a, b = u - j0, v - i0
    img = image.astype(np.float64, copy=False)
    top = img[i0, j0] * (1 - a) + img[i0, j1] * a
    bottom = img[i1, j0] * (1 - a) + img[i1, j1] * a
    return np.asarray(top * (1 - b) + bottom * b)


@numba.njit(cache=True, nogil=True)
def _occluded(
    depth: np.ndarray,
    face_buf: np.ndarray,
    faces: np.ndarray,
    uv: np.ndarray,
    z: np.ndarray,
    slope_u: np.ndarray,
    slope_v: np.ndarray,
    tol: np.ndarray,
    max_drop: np.ndarray,
    vertex: np.ndarray,
    face: np.ndarray,
) -> np.ndarray:  # pragma: no cover - compiled; covered through visibility()
    """(n,) bool: a surface in the depth image hides the sample (see :func:`_zbuffer_hidden`)."""
    h, w = depth.shape
    out = np.zeros(len(z), dtype=np.bool_)
    for s in range(len(z)):
        u, v = uv[s, 0], uv[s, 1]
        j0 = min(max(int(np.floor(u)), 0), w - 1)
        i0 = min(max(int(np.floor(v)), 0), h - 1)
        for i in (i0, min(i0 + 1, h - 1)):
            for j in (j0, min(j0 + 1, w - 1)):
                d = depth[i, j]
                if not np.isfinite(d):
                    continue
                fb = face_buf[i, j]
                if vertex[s] >= 0:  # a face around the sample's vertex is its own surface
                    if faces[fb, 0] == vertex[s] or faces[fb, 1] == vertex[s]:
                        continue
                    if faces[fb, 2] == vertex[s]:
                        continue
                if face[s] >= 0:  # so is the sample's face and any face touching it
                    touch = fb == face[s]
                    for a in range(3):
                        for b in range(3):
                            touch |= faces[fb, a] == faces[face[s], b]
                    if touch:
                        continue
                own = z[s]
                den = 1.0 + slope_u[s] * (j - u) + slope_v[s] * (i - v)
                if den > 0.0:  # the sample's tangent plane at this pixel, if nearer
                    own = max(min(own, z[s] / den), z[s] - max_drop[s])
                if d < own - tol[s]:
                    out[s] = True
                    break
            if out[s]:
                break
    return out


def _zbuffer_hidden(
    cam: Camera,
    image: DepthImage,
    faces: np.ndarray,
    uv: np.ndarray,
    pc: np.ndarray,
    normals: np.ndarray,
    tol_ray: np.ndarray,
    vertex: np.ndarray,
    face: np.ndarray,
) -> np.ndarray:
    """(n,) bool: the depth image shows a nearer surface at one of the 2 x 2 pixels around each
    sample (pixels ``uv`` (n, 2), camera-frame points ``pc`` (n, 3), world unit normals (n, 3);
    ``vertex`` / ``face`` (n,): the mesh vertex / face the sample is, -1 where none).

    The sample's own surface is not an occluder. Pixels showing a face around the sample's
    vertex (or its face, or a face touching it) are skipped. At other pixels ``q`` the own
    surface is expected at the depth of the sample's tangent plane,
    ``z / (1 + (n_x du / fx + n_y dv / fy) / (n . p / z))`` (camera frame, pixel offsets
    ``du, dv`` from the sample), lowered by at most :data:`_MAX_SLOPE` z / f; a pixel hides the
    sample when its depth is nearer than both the sample and that plane by more than the
    tolerance (``tol_ray`` along the ray, times z / distance along z). Without this, a grazing
    surface's own depth change across a pixel would hide it.
    """
    n_c = rows_times(normals, cam.R.T)
    z = pc[:, 2]
    dist = np.sqrt(np.einsum("ij,ij->i", pc, pc))
    k = np.einsum("ij,ij->i", n_c, pc) / z  # n . r with r = pc / z, < 0 when facing
    with np.errstate(divide="ignore", invalid="ignore"):
        slope_u = np.nan_to_num(n_c[:, 0] / (cam.fx * k))
        slope_v = np.nan_to_num(n_c[:, 1] / (cam.fy * k))
    return np.asarray(
        _occluded(
            np.ascontiguousarray(image.depth),
            np.ascontiguousarray(image.face),
            np.ascontiguousarray(faces),
            np.ascontiguousarray(uv),
            np.ascontiguousarray(z),
            slope_u,
            slope_v,
            tol_ray * z / dist,
            _MAX_SLOPE * z / min(cam.fx, cam.fy),
            np.ascontiguousarray(vertex, dtype=np.int64),
            np.ascontiguousarray(face, dtype=np.int64),
        )
    )


class _RayCaster:
    """Open3D ``RaycastingScene`` of the mesh (built once for all cameras).

    Open3D works in float32: coordinates are taken relative to the mesh's bounding-box centre
    so that large offsets (map coordinates, say) do not eat the precision.
    """

    def __init__(self, mesh: Mesh) -> None:
        import open3d as o3d

        self._o3d = o3d
        self.offset = 0.5 * (mesh.vertices.min(axis=0) + mesh.vertices.max(axis=0))
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(
            o3d.core.Tensor(np.ascontiguousarray(mesh.vertices - self.offset, dtype=np.float32)),
            o3d.core.Tensor(np.ascontiguousarray(mesh.faces, dtype=np.uint32)),
        )

    def first_hit(self, origin: np.ndarray, points: np.ndarray) -> np.ndarray:
        """(n,) distance to the first hit along each ray origin -> point (inf: no hit)."""
        rays = np.empty((len(points), 6), dtype=np.float32)
        rays[:, :3] = origin - self.offset
        d = points - origin
        rays[:, 3:] = d / np.maximum(np.sqrt(np.einsum("ij,ij->i", d, d)), 1e-300)[:, None]
        hits = self.scene.cast_rays(self._o3d.core.Tensor(rays))
        return np.asarray(hits["t_hit"].numpy(), dtype=np.float64)


def visibility(
    mesh: Mesh,
    cameras: Sequence[Camera],
    samples: SurfaceSamples | None = None,
    *,
    method: Method = "zbuffer",
    depth_tolerance: float | None = None,
) -> Visibility:
    """Which photos see which surface samples, with the quantities blending weights need.

    Args:
        mesh: the mesh (the occluder; its unit is the unit of all lengths here).
        cameras: k cameras (distortion included).
        samples: n samples on the mesh; default one per vertex (:func:`vertex_samples`).
        method: "zbuffer" (rasterised depth images) or "raycast" (Open3D ray casting).
        depth_tolerance: how far (mesh unit) from a sample's tangent plane another surface
            may lie and still count as the sample's own surface rather than an occluder
            (``tolerance / max(cos, 0.5)`` along the ray); default
            :func:`default_depth_tolerance` (2 x the median edge length).

    Returns:
        :class:`Visibility` with (n, k) arrays.

    Raises:
        ValidationError: a mesh without faces, no cameras, an unknown method or a tolerance
            <= 0.
    """
    if method not in ("zbuffer", "raycast"):
        raise ValidationError(f"`method` must be 'zbuffer' or 'raycast', got {method!r}")
    if mesh.n_faces == 0:
        raise ValidationError("the mesh has no faces: visibility needs a triangle mesh")
    cams = list(cameras)
    if not cams:
        raise ValidationError("visibility needs at least one camera")
    for cam in cams:
        if not isinstance(cam, Camera):
            raise ValidationError(f"cameras must be Camera objects, got {type(cam).__name__}")
    tol = (
        default_depth_tolerance(mesh)
        if depth_tolerance is None
        else check_positive(depth_tolerance, "depth_tolerance")
    )
    smp = vertex_samples(mesh) if samples is None else samples
    if not isinstance(smp, SurfaceSamples):
        raise ValidationError(f"`samples` must be SurfaceSamples, got {type(smp).__name__}")
    pts = np.asarray(smp.points)
    same_as_vertices = pts.shape == mesh.vertices.shape and np.array_equal(pts, mesh.vertices)
    n, k = len(pts), len(cams)
    out: dict[str, np.ndarray] = {
        "visible": np.zeros((n, k), dtype=bool),
        "pixels": np.full((n, k, 2), np.nan),
        "cos_angle": np.zeros((n, k)),
        "depth": np.zeros((n, k)),
        "border_distance": np.zeros((n, k)),
        "occlusion_distance": np.zeros((n, k)),
        "footprint": np.zeros((n, k)),
    }
    normals = np.asarray(smp.normals)
    faces = np.asarray(smp.face)
    if len(faces) and faces.max() >= mesh.n_faces:
        raise ValidationError(
            f"`samples.face` refers to face {int(faces.max())}; the mesh has {mesh.n_faces}"
        )
    if method == "raycast":  # Open3D casts on all cores itself: one camera after the other
        caster = _RayCaster(mesh)
        for c, cam in enumerate(cams):
            _one_camera(mesh, cam, pts, normals, faces, same_as_vertices, tol, caster, c, out)
    else:  # the raster kernel and most numpy ops release the GIL: cameras in threads
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
        workers = max(1, min(k, cores or 1))
        with ThreadPoolExecutor(workers) as pool:
            jobs = [
                pool.submit(
                    _one_camera, mesh, cam, pts, normals, faces, same_as_vertices, tol, None, c, out
                )
                for c, cam in enumerate(cams)
            ]
            for job in jobs:
                job.result()
    return Visibility(**out, method=method, depth_tolerance=tol)


def _one_camera(
    mesh: Mesh,
    cam: Camera,
    pts: np.ndarray,
    normals: np.ndarray,
    sample_face: np.ndarray,
    same_as_vertices: bool,
    tol: float,
    caster: Any,
    c: int,
    out: dict[str, np.ndarray],
) -> None:
    """Fill column ``c`` of the output arrays for one camera."""
    pc, uv, valid = _project(cam, pts)
    z = pc[:, 2]
    if same_as_vertices:
        vuv, vz = uv, z
    else:
        vpc, vuv, _ = _project(cam, mesh.vertices)
        vz = vpc[:, 2]
    image = depth_buffer(vuv, vz, mesh.faces, width=cam.width, height=cam.height)
    to_cam = cam.center - pts
    dist = np.sqrt(np.einsum("ij,ij->i", to_cam, to_cam))
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.einsum("ij,ij->i", normals, to_cam) / dist
    cos[~np.isfinite(cos)] = 0.0
    w, h = cam.width, cam.height
    border = np.minimum(
        np.minimum(uv[:, 0] + 0.5, w - 0.5 - uv[:, 0]),
        np.minimum(uv[:, 1] + 0.5, h - 0.5 - uv[:, 1]),
    )
    border[~valid] = 0.0
    candidate = np.flatnonzero((border > 0) & (cos > 0))
    cc = cos[candidate]
    # an occluder within `tol` of the sample's tangent plane is its own (noisy) surface: that
    # is `tol / cos` along the ray
    tol_ray = tol / np.maximum(cc, _MIN_COS)
    if caster is None:
        vertex = candidate if same_as_vertices else np.full(len(candidate), -1, np.int64)
        seen = ~_zbuffer_hidden(
            cam,
            image,
            mesh.faces,
            uv[candidate],
            pc[candidate],
            normals[candidate],
            tol_ray,
            vertex,
            sample_face[candidate],
        )
    else:
        t_hit = caster.first_hit(cam.center, pts[candidate])
        seen = t_hit >= dist[candidate] - tol_ray
    vis = np.zeros(len(pts), dtype=bool)
    vis[candidate[seen]] = True
    occ = np.zeros(len(pts))
    if vis.any():
        edge_dist = occlusion_edge_distance(image.depth, cam.fx, tol)
        occ[vis] = _bilinear(edge_dist, uv[vis])
    out["visible"][:, c] = vis
    out["pixels"][:, c] = uv
    out["cos_angle"][:, c] = cos
    out["depth"][:, c] = z
    out["border_distance"][:, c] = border
    out["occlusion_distance"][:, c] = occ
    with np.errstate(divide="ignore", invalid="ignore"):
        out["footprint"][:, c] = np.where(z > 0, cam.fx / z, 0.0) * np.maximum(cos, 0.0)
