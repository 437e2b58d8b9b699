"""``calibrate_dlt``: seed 002's calibration from control points, its iteration, the refinement.

Reference configuration: tests/geometry/dlt_scenes.py (60 points in a 0.4 m cube, 5 cameras
at 0.6 m, fx = 500 px, 640 x 480). Stated tolerances with 0.5 px noise (seeds 0-3, every
camera), measured maxima over 300 cameras in brackets:

- linear DLT per camera: fx, fy within 1 % (0.97 %), principal point within 6 px (4.8),
  rotation within 0.6 deg (0.54), projection centre within 6 mm (4.9), |skew| < 1.5 px (1.2);
- refined with shared intrinsics: fx, fy within 0.3 % (0.27 %), principal point within
  2.5 px (1.8), rotation within 0.3 deg (0.25), centre within 2.5 mm (2.0), and fx, fy, cx,
  cy errors within 4 predicted sigma (3.0).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from meshwright.core.errors import (
    DegenerateGeometryError,
    FormatError,
    TooFewPointsError,
    ValidationError,
)
from meshwright.core.observations import ControlPoints, Observations
from meshwright.geometry.dlt_calibration import calibrate_dlt
from meshwright.io.observations import read_control_points, read_observations
from tests.geometry.dlt_scenes import (
    DISTORTION,
    observe,
    rotation_error_deg,
    scene_cameras,
    scene_points,
)

SIZE = (640, 480)


def test_exact_recovery_without_noise() -> None:
    cams = scene_cameras()
    ctrl, obs = observe(cams, scene_points())
    res = calibrate_dlt(ctrl, obs, image_sizes=SIZE)
    assert res.converged and res.iterations == 1 and res.changes[0] < 1e-12
    for got, true in zip(res.cameras, cams, strict=True):
        for cam in (got.camera_linear, got.camera):
            np.testing.assert_allclose(cam.K, true.K, atol=1e-8)
            np.testing.assert_allclose(cam.R, true.R, atol=1e-10)
            np.testing.assert_allclose(cam.t, true.t, atol=1e-10)
        np.testing.assert_allclose(got.camera.dist, 0.0, atol=1e-10)
        assert got.rms < 1e-9 and got.rms_linear < 1e-9 and abs(got.skew) < 1e-8
        assert got.name == true.name and got.camera.name == true.name
        assert (got.camera.width, got.camera.height) == SIZE
    assert res.rms < 1e-9 and res.points.unit == "m"


@pytest.mark.parametrize("seed", range(4))
def test_linear_dlt_tolerances_with_half_pixel_noise(seed: int) -> None:
    cams = scene_cameras()
    ctrl, obs = observe(cams, scene_points(), noise=0.5, seed=seed)
    res = calibrate_dlt(ctrl, obs, image_sizes=SIZE, iterate=False, refine=False)
    for got, true in zip(res.cameras, cams, strict=True):
        cam = got.camera
        assert cam is got.camera_linear
        assert abs(cam.fx / true.fx - 1) < 0.01
        assert abs(cam.fy / true.fy - 1) < 0.01
        assert np.hypot(cam.cx - true.cx, cam.cy - true.cy) < 6.0
        assert rotation_error_deg(cam.R, true.R) < 0.6
        assert np.linalg.norm(cam.center - true.center) < 0.006
        assert abs(got.skew) < 1.5
        # the residuals reach the noise: RMS length about sqrt(2) * 0.5 * sqrt(109 / 120)
        assert 0.55 < got.rms < 0.8


@pytest.mark.parametrize("seed", range(4))
def test_shared_refinement_tolerances_and_predicted_sigma(seed: int) -> None:
    cams = scene_cameras()
    ctrl, obs = observe(cams, scene_points(), noise=0.5, seed=seed)
    res = calibrate_dlt(
        ctrl, obs, image_sizes=SIZE, iterate=False, shared_intrinsics=True, distortion=False
    )
    for got, true in zip(res.cameras, cams, strict=True):
        cam, sd = got.camera, got.std
        assert got.parameter_names == ("rx", "ry", "rz", "tx", "ty", "tz", "fx", "fy", "cx", "cy")
        for name, value, truth in (("fx", cam.fx, true.fx), ("fy", cam.fy, true.fy)):
            assert abs(value / truth - 1) < 0.003
            assert abs(value - truth) < 4 * sd[name]
        assert np.hypot(cam.cx - true.cx, cam.cy - true.cy) < 2.5
        assert abs(cam.cx - true.cx) < 4 * sd["cx"] and abs(cam.cy - true.cy) < 4 * sd["cy"]
        assert rotation_error_deg(cam.R, true.R) < 0.3
        assert np.linalg.norm(cam.center - true.center) < 0.0025
        assert got.sigma0 == pytest.approx(0.5, rel=0.1)
        assert cam.K[0, 1] == 0.0


def test_refinement_with_distortion_reaches_the_noise() -> None:
    cams = scene_cameras(dist=DISTORTION)
    ctrl, obs = observe(cams, scene_points(), noise=0.5, seed=0)
    res = calibrate_dlt(ctrl, obs, image_sizes=SIZE, iterate=False, shared_intrinsics=True)
    undistorted = calibrate_dlt(
        ctrl, obs, image_sizes=SIZE, iterate=False, shared_intrinsics=True, distortion=False
    )
    assert undistorted.cameras[0].sigma0 > 0.75  # without distortion terms the model misses
    true = cams[0]
    for got in res.cameras:
        assert got.rms_linear > 1.25 * got.rms  # the linear DLT cannot model the distortion
        assert got.rms < 0.75
        assert got.sigma0 == pytest.approx(0.5, rel=0.1)
        sd = got.std
        for k, name in enumerate(("k1", "k2", "p1", "p2")):
            assert abs(got.camera.dist[k] - true.dist[k]) < 4 * sd[name]
        assert abs(got.camera.fx / true.fx - 1) < 0.005
    assert res.cameras[0].parameter_names[-4:] == ("k1", "k2", "p1", "p2")
    # per-camera intrinsics with k3: more parameters, still at the noise
    per_cam = calibrate_dlt(
        ctrl, obs, image_sizes=SIZE, iterate=False, distortion=("k1", "k2", "p1", "p2", "k3")
    )
    for got in per_cam.cameras:
        assert len(got.parameter_names) == 15
        assert got.sigma0 == pytest.approx(0.5, rel=0.15)


def test_refinement_weights_by_observation_sigma() -> None:
    cams = scene_cameras()
    ctrl, obs = observe(cams, scene_points(), noise=0.5, seed=3)
    weighted = Observations(
        obs.camera_index, obs.point_index, obs.uv, obs.camera_names, obs.point_names,
        np.full(len(obs), 0.5),
    )  # fmt: skip
    res = calibrate_dlt(ctrl, weighted, image_sizes=SIZE, iterate=False, distortion=False)
    for got in res.cameras:
        assert got.sigma0 == pytest.approx(1.0, rel=0.15)  # unitless: the noise is as stated


def test_iteration_converges_with_the_projective_datum_and_keeps_accuracy() -> None:
    cams = scene_cameras()
    ctrl, obs = observe(cams, scene_points(), noise=0.5, seed=1)
    plain = calibrate_dlt(ctrl, obs, image_sizes=SIZE, iterate=False, refine=False)
    it = calibrate_dlt(ctrl, obs, image_sizes=SIZE, refine=False)
    assert it.converged and 2 <= it.iterations < 40
    assert it.changes[-1] < 1e-9 * 0.4
    assert it.iterated_points is not None
    np.testing.assert_array_equal(it.points.xyz, it.iterated_points.xyz)  # refine=False
    for a, b, true in zip(plain.cameras, it.cameras, cams, strict=True):
        assert b.rms < a.rms  # the points absorb part of the pixel noise
        assert abs(b.camera.fx / true.fx - 1) < 0.012
        assert np.linalg.norm(b.camera.center - true.center) < 0.008


def test_iteration_improves_noisy_control_points() -> None:
    """The seed's use: control points picked with 2 mm error, images measured to 0.2 px."""
    cams = scene_cameras()
    X = scene_points()
    rng = np.random.default_rng(11)
    _, obs = observe(cams, X, noise=0.2, seed=12)
    noisy = ControlPoints(obs.point_names, X + rng.normal(0, 0.002, X.shape))
    res = calibrate_dlt(noisy, obs, image_sizes=SIZE, refine=False)
    assert res.converged and res.iterated_points is not None
    given_err = np.sqrt(np.mean(np.sum((noisy.xyz - X) ** 2, axis=1)))
    iter_err = np.sqrt(np.mean(np.sum((res.iterated_points.xyz - X) ** 2, axis=1)))
    assert iter_err < 0.6 * given_err
    before = calibrate_dlt(noisy, obs, image_sizes=SIZE, iterate=False, refine=False)
    assert res.rms < 0.5 * before.rms


def test_seed_iteration_without_datum_drifts() -> None:
    """As printed, the iteration moves the points along the projective ambiguity forever."""
    cams = scene_cameras()
    ctrl, obs = observe(cams, scene_points(), noise=0.5, seed=1)
    res = calibrate_dlt(ctrl, obs, image_sizes=SIZE, refine=False, datum="free", max_iterations=30)
    assert not res.converged and res.iterations == 30
    assert res.changes[-1] > 0.5 * res.changes[10] > 1e-7  # no decay: a steady drift


def test_normal_equations_solver_in_the_workflow() -> None:
    cams = scene_cameras()
    ctrl, obs = observe(cams, scene_points())
    res = calibrate_dlt(ctrl, obs, image_sizes=SIZE, solver="normal_equations", refine=False)
    for got, true in zip(res.cameras, cams, strict=True):
        np.testing.assert_allclose(got.camera.K, true.K, atol=1e-7)
        assert got.condition > 1


def test_ignored_points_and_per_camera_sizes() -> None:
    cams = scene_cameras()[:3]
    X = scene_points(12)
    uv = np.stack([c.project(np.vstack([X, [[0.0, 0.0, 0.05]]])) for c in cams])
    obs = Observations.from_arrays(uv, camera_names=[c.name for c in cams])
    ctrl = ControlPoints(obs.point_names[:12], X)
    sizes = {c.name: (640, 480) for c in cams}
    res = calibrate_dlt(ctrl, obs, image_sizes=sizes, refine=False)
    assert res.ignored_points == ("p12",)
    assert len(res.points) == 12 and res.rms < 1e-9
    assert [n for n, _ in res.worst_points(3)] and len(res.point_rms) == 12
    with pytest.raises(ValidationError, match="no entry for camera 'cam2'"):
        calibrate_dlt(ctrl, obs, image_sizes={"cam0": (640, 480), "cam1": (640, 480)})
    with pytest.raises(ValidationError, match="image_sizes"):
        calibrate_dlt(ctrl, obs, image_sizes=(640, 0))


# -- bad input ---------------------------------------------------------------------------------
def test_too_few_points_in_one_image_names_it() -> None:
    cams = scene_cameras()
    X = scene_points(10)
    uv = np.stack([c.project(X) for c in cams])
    uv[2, 5:] = np.nan  # cam2 sees 5 points
    obs = Observations.from_arrays(uv, camera_names=[c.name for c in cams])
    ctrl = ControlPoints(obs.point_names, X)
    with pytest.raises(TooFewPointsError, match="camera 'cam2' sees 5 control points"):
        calibrate_dlt(ctrl, obs, image_sizes=SIZE)


def test_point_in_one_image_is_refused_for_the_iteration() -> None:
    cams = scene_cameras()[:2]
    X = scene_points(10)
    uv = np.stack([c.project(X) for c in cams])
    uv[1, 3] = np.nan  # p3 only in cam0
    obs = Observations.from_arrays(uv, camera_names=[c.name for c in cams])
    ctrl = ControlPoints(obs.point_names, X)
    with pytest.raises(TooFewPointsError, match=r"\['p3'\] are seen in only one image"):
        calibrate_dlt(ctrl, obs, image_sizes=SIZE)
    res = calibrate_dlt(ctrl, obs, image_sizes=SIZE, iterate=False, refine=False)
    assert res.rms < 1e-9
    one = Observations.from_arrays(uv[:1], camera_names=["cam0"])
    with pytest.raises(TooFewPointsError, match="at least 2"):
        calibrate_dlt(ctrl, one, image_sizes=SIZE)


def test_nan_in_the_csv_files_is_a_format_error(tmp_path: Path) -> None:
    (tmp_path / "points3d.csv").write_text("# unit: m\nname,X,Y,Z\np0,0.1,0.2,0.3\np1,nan,0,0\n")
    with pytest.raises(FormatError, match=r"points3d.csv: line 4: column 'X' is not finite"):
        read_control_points(tmp_path / "points3d.csv")
    (tmp_path / "obs.csv").write_text("camera,point,u,v\ncam0,p0,10.5,NaN\n")
    with pytest.raises(FormatError, match=r"obs.csv: line 2: column 'v' is not finite"):
        read_observations(tmp_path / "obs.csv")


def test_coplanar_control_points_are_refused() -> None:
    cams = scene_cameras()
    X = scene_points(20)
    X[:, 2] = 0.0
    ctrl, obs = observe(cams, X)
    with pytest.raises(DegenerateGeometryError, match=r"camera 'cam0'.*coplanar"):
        calibrate_dlt(ctrl, obs, image_sizes=SIZE)


def test_points_behind_a_camera_are_refused() -> None:
    cams = scene_cameras()
    X = scene_points(30)
    # a camera inside the cube: P projects the points behind it too (mirrored through the
    # centre), as wrongly assigned observations would; no real camera sees them
    inside = cams[0].replace(t=-cams[0].R @ np.array([0.0, -0.02, 0.0]), name="inside")
    P = inside.P
    h = np.column_stack([X, np.ones(len(X))]) @ P.T
    uv = np.stack([c.project(X) for c in cams[1:]] + [h[:, :2] / h[:, 2:]])
    obs = Observations.from_arrays(uv, camera_names=[c.name for c in cams[1:]] + ["inside"])
    ctrl = ControlPoints(obs.point_names, X)
    n_behind = int(np.count_nonzero(h[:, 2] <= 0))
    assert 0 < n_behind < len(X)
    with pytest.raises(
        DegenerateGeometryError, match=f"camera 'inside': {n_behind} of 30 control points lie"
    ):
        calibrate_dlt(ctrl, obs, image_sizes=SIZE, iterate=False)


def test_mirrored_control_points_put_the_points_behind() -> None:
    cams = scene_cameras()
    X = scene_points(20)
    ctrl, obs = observe(cams, X)
    mirrored = ControlPoints(ctrl.names, X * [-1.0, 1.0, 1.0])  # a left-handed world
    with pytest.raises(DegenerateGeometryError, match="20 of 20 control points lie behind"):
        calibrate_dlt(mirrored, obs, image_sizes=SIZE, iterate=False)


def test_bad_options() -> None:
    ctrl, obs = observe(scene_cameras(), scene_points(12))
    with pytest.raises(ValidationError, match="distortion"):
        calibrate_dlt(ctrl, obs, image_sizes=SIZE, distortion=("k4",))
    with pytest.raises(ValidationError, match="max_iterations"):
        calibrate_dlt(ctrl, obs, image_sizes=SIZE, max_iterations=0)
    with pytest.raises(ValidationError, match="datum"):
        calibrate_dlt(ctrl, obs, image_sizes=SIZE, datum="similarity")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="tol"):
        calibrate_dlt(ctrl, obs, image_sizes=SIZE, tol=-1.0)
    with pytest.raises(ValidationError, match="ControlPoints"):
        calibrate_dlt(ctrl.xyz, obs, image_sizes=SIZE)  # type: ignore[arg-type]


def test_refinement_needs_enough_equations() -> None:
    cams = scene_cameras()
    full = ("k1", "k2", "p1", "p2", "k3")
    ctrl, obs = observe(cams, scene_points(7), noise=0.3)
    with pytest.raises(TooFewPointsError, match="75 parameters but only 70 observation"):
        calibrate_dlt(ctrl, obs, image_sizes=SIZE, distortion=full)
    X = scene_points(30)
    uv = np.stack([c.project(X) for c in cams])
    uv[4, 7:] = np.nan
    obs = Observations.from_arrays(uv, camera_names=[c.name for c in cams])
    ctrl = ControlPoints(obs.point_names, X)
    with pytest.raises(TooFewPointsError, match="'cam4': 7 points give 14 equations for 15"):
        calibrate_dlt(ctrl, obs, image_sizes=SIZE, distortion=full)
    res = calibrate_dlt(ctrl, obs, image_sizes=SIZE, distortion=full, shared_intrinsics=True)
    assert res.rms < 1e-6


@pytest.mark.slow
def test_photo_set_of_seed_002() -> None:
    """synth.photo_set: seed 002's face photos with landmarks (occlusions give NaN, "null")."""
    from meshwright.synth import face_scene, photo_set

    ps = photo_set(face_scene(), n_photos=5, n_control=30, pixel_noise=0.3, seed=2)
    obs = Observations.from_arrays(
        ps.observations, camera_names=[c.name for c in ps.cameras], point_names=ps.control_names
    )
    ctrl = ControlPoints(ps.control_names, ps.control_points)
    res = calibrate_dlt(ctrl, obs, image_sizes=(640, 480), shared_intrinsics=True)
    assert res.converged
    for got, true in zip(res.cameras, ps.cameras, strict=True):
        assert abs(got.camera.fx / true.fx - 1) < 0.005
        assert np.linalg.norm(got.camera.center - true.center) < 0.004
        assert got.sigma0 == pytest.approx(0.3, rel=0.25)
        assert got.rms_linear > 0  # linear cameras fit the iterated points
