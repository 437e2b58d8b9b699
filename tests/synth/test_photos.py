"""Photo sets: exposures as configured, control points and their visibility-checked projections."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.core.errors import ValidationError
from meshwright.synth import (
    cast_rays,
    default_photo_cameras,
    face_scene,
    linearize,
    photo_set,
)
from meshwright.synth.face import LANDMARKS


@pytest.fixture(scope="module")
def scene():
    return face_scene()


@pytest.fixture(scope="module")
def cameras(scene):
    return default_photo_cameras(scene, n_photos=5, width=240, height=180)


@pytest.fixture(scope="module")
def photos(scene, cameras):
    return photo_set(scene, cameras, n_control=24, pixel_noise=0.5, seed=3)


def test_exposures_differ_as_configured(scene, cameras):
    cam = cameras[0]
    gains, gammas = [1.0, 0.7, 1.25], [1.0, 1.1, 0.9]
    wb = [[1.0, 1.0, 1.0], [1.05, 1.0, 0.92], [0.95, 1.0, 1.08]]
    ps = photo_set(
        scene, [cam] * 3, gains=gains, gammas=gammas, white_balance=wb, image_noise=0.0, n_control=0
    )
    assert np.array_equal(ps.gains, gains) and np.array_equal(ps.gammas, gammas)
    lin = [
        linearize(img, exposure=g, gamma=gm, white_balance=w)
        for img, g, gm, w in zip(ps.images, gains, gammas, wb, strict=True)
    ]
    ok = np.all([(img > 20) & (img < 235) for img in ps.images], axis=0)
    for other in lin[1:]:
        assert np.abs(other[ok] / lin[0][ok] - 1.0).max() < 0.05
    # Same scene, different photos: the raw values do differ.
    assert abs(ps.images[1].mean() / ps.images[0].mean() - 0.7 ** (1 / 1.1)) < 0.08


def test_default_exposures_are_seeded_and_photo_zero_is_the_reference(photos):
    assert photos.gains[0] == 1.0 and photos.gammas[0] == 1.0
    assert np.array_equal(photos.white_balance[0], [1.0, 1.0, 1.0])
    assert len(set(np.round(photos.gains, 6))) == 5
    assert np.all((photos.gains >= 0.7) & (photos.gains <= 1.3))


def test_control_points_are_landmarks_on_the_surface(scene, photos):
    assert photos.control_points.shape == (24, 3)
    assert photos.control_names[:18] == tuple(LANDMARKS)
    for i, part in enumerate(scene.parts):
        sel = photos.control_parts == i
        if sel.any():
            assert part.surface_distance(photos.control_points[sel]).max() < 1e-9
    face = scene.parts[scene.find("face")]
    assert np.ptp(photos.control_points[:18, 2]) > 0.02  # not coplanar: DLT can use them
    assert np.all(photos.control_parts[:18] == scene.find("face"))
    assert face.footprint_radius(photos.control_points[:18]).max() < 1.0


def test_projections_match_the_cameras_and_noise(photos):
    vis = photos.visible
    assert vis[0].all()  # the frontal photo sees every control point
    for i, cam in enumerate(photos.cameras):
        uv = cam.project(photos.control_points)
        assert np.allclose(photos.observations_true[i][vis[i]], uv[vis[i]], atol=1e-9)
        assert np.isnan(photos.observations[i][~vis[i]]).all()
    noise = (photos.observations - photos.observations_true)[vis]
    assert noise.std() == pytest.approx(0.5, rel=0.25)


def test_hidden_control_points_are_occluded_or_outside(scene):
    cams = default_photo_cameras(scene, n_photos=7, width=120, height=90, distance=0.45)
    ps = photo_set(scene, cams, n_control=18, image_noise=0.0, seed=1)
    occluded = 0
    for i, j in zip(*np.nonzero(~ps.visible), strict=True):
        cam, p = ps.cameras[i], ps.control_points[j]
        uv, z = cam.project(p[None], return_depth=True)
        if z[0] > 0 and cam.in_image(uv)[0]:
            t = cast_rays(scene, cam.center[None], (p - cam.center)[None]).t[0]
            assert t < np.linalg.norm(p - cam.center) - 1e-6
            occluded += 1
    assert occluded >= 2  # low side views: the nose hides landmarks behind it


def test_dlt_on_the_control_points_recovers_the_projection(scene, cameras):
    cams = [c.replace(dist=np.zeros(5)) for c in cameras[:2]]
    ps = photo_set(scene, cams, n_control=18, image_noise=0.0, seed=0)
    X, uv = ps.control_points, ps.observations_true[1]
    ok = ps.visible[1]
    rows = []
    for (x, y, z), (u, v) in zip(X[ok], uv[ok], strict=True):
        rows.append([x, y, z, 1, 0, 0, 0, 0, -u * x, -u * y, -u * z, -u])
        rows.append([0, 0, 0, 0, x, y, z, 1, -v * x, -v * y, -v * z, -v])
    P = np.linalg.svd(np.array(rows))[2][-1].reshape(3, 4)
    P_true = cams[1].P
    assert np.allclose(P / P[2, 3], P_true / P_true[2, 3], rtol=1e-6, atol=1e-8)


def test_photo_sets_are_deterministic_and_validate(scene, cameras, photos):
    again = photo_set(scene, cameras, n_control=24, pixel_noise=0.5, seed=3)
    assert all(np.array_equal(a, b) for a, b in zip(photos.images, again.images, strict=True))
    assert np.array_equal(photos.observations, again.observations, equal_nan=True)
    with pytest.raises(ValidationError, match="gains"):
        photo_set(scene, cameras, gains=[1.0, 2.0])
    with pytest.raises(ValidationError, match="> 0"):
        photo_set(scene, cameras[:1], gammas=[0.0])
    with pytest.raises(ValidationError, match="n_control"):
        photo_set(scene, cameras[:1], n_control=-2)
