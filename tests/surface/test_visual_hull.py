"""Visual hull: a sphere against the exact intersection of its viewing cones, the Middlebury
temple against its own silhouettes and the bounding box its README gives."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from scipy.spatial import ConvexHull

import meshwright.io
from meshwright.core.camera import Camera
from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.surface.visual_hull import (
    carve,
    frusta_bounds,
    silhouettes_from_images,
    visual_hull,
)
from meshwright.synth.mesh_photos import render_mesh
from meshwright.synth.render import render
from meshwright.synth.scene import sphere_scene
from meshwright.synth.viewpoints import intrinsics, look_at

CENTRE = np.array([0.01, -0.02, 0.03])
RADIUS = 0.05


def _sphere_views(extra: list[Camera] | None = None) -> tuple[list[np.ndarray], list[Camera]]:
    """8 cameras on the diagonals of a cube around the sphere, 6 radii away."""
    scene = sphere_scene(RADIUS, center=tuple(CENTRE))
    base = intrinsics(200, 200, fx=300.0)
    cams = [
        look_at(base, CENTRE + 6 * RADIUS * np.array(s) / np.sqrt(3), CENTRE, name=f"c{i}")
        for i, s in enumerate([(a, b, c) for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)])
    ]
    cams += extra or []
    return [render(scene, c).mask for c in cams], cams


def _cone_hull_radius(directions: np.ndarray, cameras: list[Camera]) -> np.ndarray:
    """(n,) exit radius along unit directions from the centre of the intersection of the
    exact tangent cones from the camera centres (the visual hull of infinitely fine
    silhouettes), by bisection: each cone is convex and holds the centre."""
    lo = np.zeros(len(directions))
    hi = np.full(len(directions), 10 * RADIUS)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        p = CENTRE + mid[:, None] * directions
        inside = np.ones(len(p), dtype=bool)
        for cam in cameras:
            axis = CENTRE - cam.center
            dist = np.linalg.norm(axis)
            cos_half = np.sqrt(1 - (RADIUS / dist) ** 2)
            ray = p - cam.center
            inside &= ray @ (axis / dist) >= cos_half * np.linalg.norm(ray, axis=1)
        lo = np.where(inside, mid, lo)
        hi = np.where(inside, hi, mid)
    return lo


def test_sphere_hull_matches_the_intersection_of_its_viewing_cones() -> None:
    sils, cams = _sphere_views()
    hull = carve(sils, cams, resolution=48)
    mesh = visual_hull(sils, cams, resolution=48, unit="m")
    assert mesh.unit == "m"
    h = hull.spacing
    offset = mesh.vertices - CENTRE
    r = np.linalg.norm(offset, axis=1)
    expected = _cone_hull_radius(offset / r[:, None], cams)
    err = np.abs(r - expected)
    # the hull of 8 views is larger than the sphere: up to 1.10 radii where the cones meet
    print(
        f"sphere hull: voxel {h / RADIUS:.4f} r, expected max radius "
        f"{expected.max() / RADIUS:.4f} r, hull max {r.max() / RADIUS:.4f} r, "
        f"|error| max {err.max() / h:.3f} voxel, RMS {np.sqrt(np.mean(err**2)) / h:.3f} voxel"
    )
    assert 1.08 < expected.max() / RADIUS < 1.12
    assert err.max() < 0.5 * h and np.sqrt(np.mean(err**2)) < 0.15 * h
    assert r.min() > RADIUS - 0.5 * h  # the sphere is inside its hull
    # the frusta box holds the hull and is not much larger
    box = frusta_bounds(sils, cams)
    assert np.all(box[0] <= mesh.vertices.min(axis=0)) and np.all(
        box[1] >= mesh.vertices.max(axis=0)
    )
    assert np.all(box[1] - box[0] < 1.3 * (mesh.vertices.max(axis=0) - mesh.vertices.min(axis=0)))
    # closed, outward: the enclosed volume is that of the occupied voxels
    tri = mesh.triangles()
    volume = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6
    assert volume == pytest.approx(hull.volume, rel=0.03)
    assert volume > 4 / 3 * np.pi * RADIUS**3


def test_views_that_do_not_see_a_voxel_keep_it_unless_told_to_carve() -> None:
    # a ninth camera close by, aimed beside the sphere: its image cuts the sphere
    near = look_at(
        intrinsics(200, 200, fx=300.0),
        CENTRE + np.array([0, -0.2, 0]),
        CENTRE + np.array([0.05, 0, 0]),
    )
    sils, cams = _sphere_views([near])
    assert sils[-1][:, 0].any()  # the sphere runs off the left border of that image
    base = carve(sils[:-1], cams[:-1], resolution=40)
    bounds = base.origin + np.array([[0, 0, 0], np.array(base.field.shape) - 1]) * base.spacing
    keep = carve(sils, cams, resolution=40, bounds=bounds)
    cut = carve(sils, cams, resolution=40, bounds=bounds, outside="carve")
    assert keep.volume == pytest.approx(base.volume, rel=0.02)
    assert cut.volume < 0.8 * keep.volume
    centres = cut.centres()[cut.occupancy.ravel()]
    assert near.in_image(near.project(centres)).all()
    unseen = keep.views.ravel()[keep.occupancy.ravel()]
    assert unseen.min() == 8 and unseen.max() == 9


def test_silhouettes_from_a_dark_background() -> None:
    img = np.full((120, 160, 3), 10, np.uint8)
    yy, xx = np.mgrid[0:120, 0:160]
    disc = (xx - 60) ** 2 + (yy - 60) ** 2 <= 40**2
    rim = ((xx - 60) ** 2 + (yy - 60) ** 2 <= 41.5**2) & ~disc
    img[disc] = 200
    img[rim] = 90  # blurred edge: darker than the threshold, bright next to the object
    img[55:60, 55:60] = 10  # a shadow: small enclosed hole
    img[40:80, 85:95] = 10  # background seen through the object: large hole
    img[5:8, 150:153] = 220  # a speck
    img[100:120, 130:160] = 90  # dim background, away from the object
    (mask,) = silhouettes_from_images([img], max_hole_area=100)
    assert mask[60, 60] and mask[57, 57]  # disc, shadow filled
    assert not mask[60, 90]  # the large hole stays
    assert mask[rim].mean() > 0.95  # hysteresis takes the rim
    assert not mask[5:8, 150:153].any() and not mask[100:, 130:].any()
    (bright,) = silhouettes_from_images([img], threshold=150.0, low=1.0, max_hole_area=100)
    assert not bright[rim].any() and bright[57, 57]


def test_bad_input_gets_clear_errors() -> None:
    sils, cams = _sphere_views()
    with pytest.raises(ValidationError, match="got 7 silhouettes for 8 cameras"):
        carve(sils[:-1], cams, resolution=16)
    with pytest.raises(ValidationError, match="silhouette 2 is 100x100 pixels but camera c2"):
        carve([*sils[:2], sils[2][:100, :100], *sils[3:]], cams, resolution=16)
    empty = [s.copy() for s in sils]
    empty[3][:] = False
    with pytest.raises(ValidationError, match=r"silhouette 3 .* is empty"):
        carve(empty, cams, resolution=16)
    with pytest.raises(ValidationError, match="do not bound a region"):
        visual_hull(sils[:1], cams[:1], resolution=16)
    with pytest.raises(ValidationError, match="`resolution`"):
        carve(sils, cams, resolution=4)
    far = CENTRE + np.array([[0.5, -0.05, -0.05], [0.6, 0.05, 0.05]])  # in no silhouette
    with pytest.raises(DegenerateGeometryError, match="no voxel projects inside every"):
        visual_hull(sils, cams, resolution=16, bounds=far)


# the temple's tight bounding box, from the data set's README.txt
TEMPLE_BOX = np.array([[-0.073568, 0.021728, -0.012445], [0.028855, 0.181892, 0.062736]])


@pytest.mark.slow
def test_temple_hull_agrees_with_its_silhouettes_and_bounding_box(data_dir: Path) -> None:
    folder = data_dir / "multiview" / "temple_sparse_ring"
    cams = list(meshwright.io.load(folder / "templeSR_par.txt"))
    assert len(cams) == 16
    images = [np.asarray(Image.open(folder / c.name).convert("RGB")) for c in cams]
    sils = silhouettes_from_images(images)
    resolution = 128
    mesh = visual_hull(sils, cams, resolution=resolution, unit="m")
    voxel = float((frusta_bounds(sils, cams)[1] - frusta_bounds(sils, cams)[0]).max()) / resolution
    coloured = mesh.replace(vertex_colors=np.zeros((mesh.n_vertices, 3), np.uint8))
    ious = []
    for sil, cam in zip(sils, cams, strict=True):
        seen = render_mesh(coloured, cam).mask
        ious.append((sil & seen).sum() / (sil | seen).sum())
    print("temple hull IoU per view:", np.round(ious, 3).tolist())
    assert min(ious) >= 0.9
    # the hull holds at most what the box's own hull holds: every vertex projects inside the
    # box's outline in every view, to 1 voxel
    corners = np.array(
        [
            [TEMPLE_BOX[i, 0], TEMPLE_BOX[j, 1], TEMPLE_BOX[k, 2]]
            for i in (0, 1)
            for j in (0, 1)
            for k in (0, 1)
        ]
    )
    for cam in cams:
        outline = ConvexHull(cam.project(corners))
        uv, z = cam.project(mesh.vertices, return_depth=True)
        outside_px = (uv @ outline.equations[:, :2].T + outline.equations[:, 2]).max(axis=1)
        assert np.all(outside_px <= voxel * cam.fx / z)
    # and the box itself, to 2 voxels, except below the base (-y): all 16 cameras stand above
    # y = 0.14 m, looking down by 5-10 deg, and cannot carve under the base
    below = np.maximum(TEMPLE_BOX[0] - mesh.vertices, 0).max(axis=0)
    above = np.maximum(mesh.vertices - TEMPLE_BOX[1], 0).max(axis=0)
    print("beyond the box: below", below.round(4).tolist(), "above", above.round(4).tolist())
    assert min(c.center[1] for c in cams) > 0.14
    assert below[0] <= 2 * voxel and below[2] <= 2 * voxel and np.all(above <= 2 * voxel)
    assert below[1] < 0.012
