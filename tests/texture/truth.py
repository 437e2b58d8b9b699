"""Ground-truth visibility of mesh vertices in photos of a synthetic scene (test helper).

Builds an object with the fields of ``meshwright.texture.visibility.Visibility`` from the
scene's exact ray casting (``synth.raycast.visible_in_camera``) and ``Camera.project``; the
occlusion edges come from a ray-cast depth image of each view. Also the photo set of seed 002's
set-up and the PSNR against the scene's albedo.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from meshwright.core.camera import Camera
from meshwright.core.mesh import Mesh
from meshwright.synth import (
    Lighting,
    PhotoSet,
    Scene,
    camera_rays,
    default_photo_cameras,
    face_scene,
    photo_set,
    pixel_grid,
    visible_in_camera,
)

#: Flat light: ambient 1, no diffuse term, so a photo with exposure 1, gamma 1 and white
#: balance 1 shows the albedo itself (pixel = 255 * albedo).
FLAT = Lighting(ambient=1.0, diffuse=0.0)
#: Seed 002's set-up: five photos; exposure gains 0.8 to 1.2 (photo 0, the reference, at 1).
GAINS = (1.0, 0.8, 1.2, 0.9, 1.1)
OCCLUSION_CAP = 64.0


@dataclass(frozen=True, eq=False)
class TrueVisibility:
    """The fields of ``texture.visibility.Visibility``, from the scene's exact geometry."""

    visible: np.ndarray
    pixels: np.ndarray
    cos_angle: np.ndarray
    depth: np.ndarray
    border_distance: np.ndarray
    occlusion_distance: np.ndarray
    footprint: np.ndarray
    method: str = "raycast"


def occlusion_edges(mesh: Mesh, camera: Camera, *, jump: float = 0.01) -> np.ndarray:
    """(h, w) float64 distance of every pixel to the nearest occlusion edge of the mesh in this
    view (a depth jump of more than ``jump`` x depth between neighbouring pixels, or the mesh's
    silhouette: its outline against the background and its open boundary), px, capped at
    ``OCCLUSION_CAP``. The depth image is ray cast against the mesh (Open3D), through the
    camera's distortion."""
    import open3d as o3d

    w, h = camera.width, camera.height
    o, d = camera_rays(camera, pixel_grid(w, h))
    rc = o3d.t.geometry.RaycastingScene()
    rc.add_triangles(
        o3d.core.Tensor(mesh.vertices.astype(np.float32)),
        o3d.core.Tensor(mesh.faces.astype(np.uint32)),
    )
    rays = o3d.core.Tensor(np.hstack([o, d]).astype(np.float32))
    z = rc.cast_rays(rays)["t_hit"].numpy().astype(np.float64).reshape(h, w)
    edge = np.zeros((h, w), dtype=bool)
    for axis in (0, 1):
        a = z[:-1] if axis == 0 else z[:, :-1]
        b = z[1:] if axis == 0 else z[:, 1:]
        with np.errstate(invalid="ignore"):
            step = np.abs(a - b) > jump * np.minimum(a, b)
        step |= np.isinf(a) != np.isinf(b)
        if axis == 0:
            edge[:-1] |= step
            edge[1:] |= step
        else:
            edge[:, :-1] |= step
            edge[:, 1:] |= step
    if not edge.any():
        return np.full((h, w), OCCLUSION_CAP)
    dist = cv2.distanceTransform((~edge).astype(np.uint8), cv2.DIST_L2, 5)
    return np.minimum(dist.astype(np.float64), OCCLUSION_CAP)


def true_visibility(
    scene: Scene,
    mesh: Mesh,
    cameras: Sequence[Camera],
    *,
    tol: float = 1e-5,
    occlusion: bool = True,
) -> TrueVisibility:
    """Ground-truth visibility of the mesh's vertices (which lie on the analytic surface).

    ``occlusion=False`` leaves the occlusion test out (in frame and front-facing only): the
    naive visibility that self-occlusion breaks.
    """
    pts = mesh.vertices
    nrm = mesh.computed_vertex_normals()
    n, k = len(pts), len(cameras)
    out = {
        name: np.zeros((n, k))
        for name in ("cos_angle", "depth", "border_distance", "occlusion_distance", "footprint")
    }
    visible = np.zeros((n, k), dtype=bool)
    pixels = np.full((n, k, 2), np.nan)
    for i, cam in enumerate(cameras):
        uv, z = cam.project(pts, return_depth=True)
        to_cam = cam.center - pts
        cos = np.einsum("ij,ij->i", nrm, to_cam) / np.linalg.norm(to_cam, axis=1)
        if occlusion:
            seen, _ = visible_in_camera(scene, cam, pts, tol=tol)
        else:
            seen = (z > 0) & cam.in_image(uv)
        seen &= cos > 0
        border = np.minimum.reduce(
            [
                uv[:, 0] + 0.5,
                cam.width - 0.5 - uv[:, 0],
                uv[:, 1] + 0.5,
                cam.height - 0.5 - uv[:, 1],
            ]
        )
        occ = np.full(n, OCCLUSION_CAP)
        if seen.any():
            dist = occlusion_edges(mesh, cam)
            col = np.clip(np.round(uv[seen, 0]).astype(np.int64), 0, cam.width - 1)
            row = np.clip(np.round(uv[seen, 1]).astype(np.int64), 0, cam.height - 1)
            occ[seen] = dist[row, col]
        visible[:, i] = seen
        pixels[:, i] = uv
        out["cos_angle"][:, i] = cos
        out["depth"][:, i] = z
        out["border_distance"][:, i] = np.nan_to_num(border, nan=-1.0)
        out["occlusion_distance"][:, i] = occ
        out["footprint"][:, i] = np.where(z > 0, cam.fx / np.where(z > 0, z, 1.0), 0.0) * cos
    return TrueVisibility(visible=visible, pixels=pixels, **out)


@lru_cache(maxsize=4)
def seed_setup(
    gammas: tuple[float, ...] | None = None, resolution: float = 0.004
) -> tuple[Scene, Mesh, PhotoSet]:
    """Seed 002's set-up: a face on a ground disc, its ground-truth mesh (vertex colours =
    albedo) and five photos from five directions under flat light with gains 0.8 to 1.2.

    Gammas and white balance are photo_set's defaults (photo 0 at 1) unless ``gammas`` is
    given. Only the face part of the mesh is kept (the seed textures a face scan).
    """
    scene = face_scene()
    full = scene.mesh(resolution)
    mesh = submesh(full, full.face_attributes["part"] == scene.find("face"))
    photos = photo_set(
        scene,
        default_photo_cameras(scene, n_photos=5),
        gains=GAINS,
        gammas=gammas,
        lighting=FLAT,
        seed=3,
    )
    return scene, mesh, photos


def submesh(mesh: Mesh, keep_faces: np.ndarray) -> Mesh:
    """The faces ``keep_faces`` (m,) bool of a synth mesh and the vertices they use (with
    their colours, normals and ``part`` labels)."""
    used = np.unique(mesh.faces[keep_faces])
    index = np.full(mesh.n_vertices, -1, dtype=np.int64)
    index[used] = np.arange(len(used))
    assert mesh.vertex_colors is not None and mesh.vertex_normals is not None
    return Mesh(
        mesh.vertices[used],
        index[mesh.faces[keep_faces]],
        vertex_colors=mesh.vertex_colors[used],
        vertex_normals=mesh.vertex_normals[used],
        vertex_attributes={"part": mesh.vertex_attributes["part"][used]},
        unit="m",
    )


def visible_surface(scene: Scene, mesh: Mesh) -> Mesh:
    """The scene mesh without the faces that touch a vertex hidden inside another part (the
    ground disc under a box or a sphere): what a scan of the scene could contain."""
    hidden = scene.hidden(mesh.vertices, mesh.vertex_attributes["part"])
    return submesh(mesh, ~hidden[mesh.faces].any(axis=1))


def psnr(colours: np.ndarray, truth: np.ndarray) -> float:
    """Peak signal-to-noise ratio of (n, 3) colours against (n, 3) truth, dB (peak 255)."""
    mse = float(np.mean((np.asarray(colours, float) - np.asarray(truth, float)) ** 2))
    return float("inf") if mse == 0 else 10.0 * np.log10(255.0**2 / mse)
