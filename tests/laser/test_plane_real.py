"""Laser plane and triangulation on real images: ../shared/data/laser/line_laser_plane_calib
(a 7x7 circle grid, 37.5 mm, at 12 poses, each also with a red laser line; their camera and
laser plane in Parameters.xml, their triangulated points in pointcloud.txt)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pytest

from meshwright.calib.board import CalibrationBoard
from meshwright.calib.mono import calibrate_camera
from meshwright.core.camera import Camera
from meshwright.laser.plane import LaserPlaneFit, board_pose, calibrate_laser_plane
from meshwright.laser.triangulate import triangulate_stripes

pytestmark = pytest.mark.slow

BOARD = CalibrationBoard((7, 7), 37.5, "circles")  # mm


@dataclass(frozen=True, eq=False)
class Stripe:
    uv: np.ndarray
    sigma: np.ndarray
    confidence: np.ndarray
    stripe: np.ndarray


@pytest.fixture(scope="module")
def folder(data_dir: Path) -> Path:
    path = data_dir / "laser" / "line_laser_plane_calib"
    assert path.is_dir(), path
    return path


def their_camera(folder: Path) -> tuple[Camera, np.ndarray, float]:
    """Their K and distortion, and their plane as unit normal and d (n·x + d = 0)."""
    fs = cv2.FileStorage(str(folder / "Parameters.xml"), cv2.FILE_STORAGE_READ)
    K = fs.getNode("cameraMatrix").mat()
    dist = fs.getNode("distCoeffs").mat().ravel()
    abc = np.array([fs.getNode(f"Formular_{k}").real() for k in "ABC"])
    D = fs.getNode("Formular_D").real()  # A x + B y + C z = D
    fs.release()
    s = np.linalg.norm(abc)
    return Camera(1920, 1080, K, dist), abc / s, -D / s


def column_centroid(image: Path, background: Path) -> Stripe:
    """Test-side stripe extractor: the laser image minus the same pose without the line (all
    channels: the line's core is saturated white), per column the centroid of the profile
    above half its peak around the peak."""
    diff = np.clip(cv2.imread(str(image)).astype(float) - cv2.imread(str(background)), 0, None)
    r = cv2.GaussianBlur(diff.sum(axis=2), (1, 5), 0)
    v = np.argmax(r, axis=0)
    peak = r[v, np.arange(r.shape[1])]
    uv = []
    for u in np.flatnonzero(peak > 60):
        lo, hi = max(v[u] - 12, 0), min(v[u] + 13, r.shape[0])
        w = np.clip(r[lo:hi, u] - 0.5 * peak[u], 0, None)
        uv.append((u, float(w @ np.arange(lo, hi)) / w.sum()))
    a = np.array(uv)
    return Stripe(a, np.full(len(a), 0.3), np.ones(len(a)), np.zeros(len(a), np.int64))


def paths(folder: Path) -> tuple[list[Path], list[Path]]:
    return (
        [folder / "calib_picture" / f"calib{i}.jpg" for i in range(12)],
        [folder / "light_picture" / f"light{i}.jpg" for i in range(12)],
    )


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return math.degrees(math.acos(min(abs(float(a @ b)), 1.0)))


def centre_range(camera: Camera, plane_n: np.ndarray, plane_d: float) -> float:
    """Distance from the camera centre to the plane along the image centre's ray, mm."""
    r = np.append(camera.pixels_to_normalized([[959.5, 539.5]])[0], 1.0)
    return float(-plane_d / (plane_n @ r) * np.linalg.norm(r))


@pytest.fixture(scope="module")
def fitted(folder: Path) -> tuple[Camera, LaserPlaneFit, list[Stripe]]:
    cam, _, _ = their_camera(folder)
    calib, light = paths(folder)
    stripes = [column_centroid(li, ca) for li, ca in zip(light, calib, strict=True)]
    fit = calibrate_laser_plane(None, cam, BOARD, board_images=calib, stripes=stripes, unit="mm")
    return cam, fit, stripes


def test_plane_from_their_camera_matches_their_plane(folder: Path, fitted) -> None:  # type: ignore[no-untyped-def]
    cam, fit, _ = fitted
    _, n_ref, d_ref = their_camera(folder)
    # every pose agrees: no view rejected, each view's points within 0.3 mm RMS of the plane
    assert fit.n_views == 12 and all(v.used for v in fit.views)
    assert max(v.rms for v in fit.views) < 0.3
    assert max(abs(v.mean) for v in fit.views) < 0.15
    assert fit.rms < 0.2 and fit.n_points > 7000
    # against their plane: 0.22 deg; 4.2 mm along the centre ray (which meets the plane at
    # ~81 deg incidence), 0.4 mm perpendicular at our points' centroid
    assert angle_deg(fit.normal, n_ref) < 0.5
    assert abs(centre_range(cam, fit.normal, fit.d) - centre_range(cam, n_ref, d_ref)) < 6.0
    assert abs(float(fit.centroid @ n_ref + d_ref)) < 1.0
    # the predicted precision is honest about the pose scatter: the view-clustered normal
    # std is larger than the residual one
    assert fit.covariance_views is not None
    assert np.trace(fit.covariance_views[:3, :3]) > np.trace(fit.covariance[:3, :3])


def test_triangulated_points_against_board_planes_and_their_points(folder: Path, fitted) -> None:  # type: ignore[no-untyped-def]
    """Each view's triangulated stripe points against that view's board plane (an independent
    surface: the board pose from the circles): their distances match the predicted precision
    along the board normal; and their point cloud against ours on the plane."""
    cam, fit, stripes = fitted
    calib, _ = paths(folder)
    z, sigmas = [], []
    for stripe, path in zip(stripes, calib, strict=True):
        pose, _ = board_pose(cv2.imread(str(path), cv2.IMREAD_GRAYSCALE), cam, BOARD)
        assert pose is not None
        pc = triangulate_stripes(stripe, cam, fit)
        assert pc.unit == "mm" and pc.meta["dropped_parallel"] == 0
        nb = pose.R[:, 2]
        dist = pc.points @ nb - float(nb @ pose.t)
        sd = np.sqrt(np.einsum("i,kij,j->k", nb, pc.attributes["covariance"], nb))
        xb = (pc.points - pose.t) @ pose.R
        on_board = np.all((xb[:, :2] > -18) & (xb[:, :2] < 243), axis=1) & (np.abs(dist) < 5 * sd)
        assert on_board.sum() > 500
        z.append(dist[on_board] / sd[on_board])
        sigmas.append(pc.attributes["sigma"])
    zz = np.concatenate(z)
    # normalised distances ~1 (measured: std 0.91, mean -0.05 with an assumed 0.3 px stripe
    # sigma; the pixels are those of the calibration, so this checks the noise model, not an
    # independent scan)
    assert 0.6 < np.std(zz) < 1.4 and abs(np.mean(zz)) < 0.4
    assert 0.2 < np.median(np.concatenate(sigmas)) < 2.0  # mm: grazing rays (~81 deg)
    theirs = np.loadtxt(folder / "pointcloud.txt")
    r = fit.signed_distance(theirs)
    assert np.sqrt(np.mean(r**2)) < 1.0  # 0.49 mm RMS, 0.32 mm mean (0.24 on their plane)


def test_leave_one_pose_out(folder: Path, fitted) -> None:  # type: ignore[no-untyped-def]
    """The plane from 11 poses triangulates the 12th pose's stripe onto that pose's board plane
    (an independent surface) within the predicted precision (view-clustered plane covariance)."""
    cam, _, stripes = fitted
    calib, _ = paths(folder)
    poses = [board_pose(cv2.imread(str(p), cv2.IMREAD_GRAYSCALE), cam, BOARD)[0] for p in calib]
    assert all(p is not None for p in poses)
    z, means = [], []
    for k in range(12):
        rest = [i for i in range(12) if i != k]
        plane = calibrate_laser_plane(
            None, cam, BOARD, poses=[poses[i] for i in rest], stripes=[stripes[i] for i in rest]
        )
        pose = poses[k]
        assert pose is not None
        pc = triangulate_stripes(stripes[k], cam, plane, plane_covariance="views")
        nb = pose.R[:, 2]
        dist = pc.points @ nb - float(nb @ pose.t)
        sd = np.sqrt(np.einsum("i,kij,j->k", nb, pc.attributes["covariance"], nb))
        xb = (pc.points - pose.t) @ pose.R
        ok = np.all((xb[:, :2] > -18) & (xb[:, :2] < 243), axis=1) & (np.abs(dist) < 5 * sd)
        assert ok.sum() > 500
        z.append(dist[ok] / sd[ok])
        means.append(float(np.mean(dist[ok])))
    # measured: per-pose mean offsets within 0.46 mm, normalised std 0.92, mean -0.04
    assert max(abs(m) for m in means) < 0.8
    zz = np.concatenate(z)
    assert 0.6 < np.std(zz) < 1.4 and abs(np.mean(zz)) < 0.3


def test_plane_from_a_camera_calibrated_here(folder: Path) -> None:
    calib, light = paths(folder)
    res = calibrate_camera([str(p) for p in calib], pattern=(7, 7), square=37.5, board="circles")
    assert res.rms < 0.5
    _, n_ref, d_ref = their_camera(folder)
    stripes = [column_centroid(li, ca) for li, ca in zip(light, calib, strict=True)]
    fit = calibrate_laser_plane(
        None, res.camera, BOARD, board_images=calib, stripes=stripes, unit="mm"
    )
    assert fit.n_views >= 10 and fit.rms < 0.3
    assert angle_deg(fit.normal, n_ref) < 1.0
    assert abs(float(fit.centroid @ n_ref + d_ref)) < 2.0


def test_plane_with_extract_stripes(folder: Path) -> None:
    """The library's stripe extractor, the line-free image of each pose as background."""
    cam, n_ref, _ = their_camera(folder)
    calib, light = paths(folder)
    fit = calibrate_laser_plane(light, cam, BOARD, board_images=calib, unit="mm")
    assert fit.n_views >= 6
    assert angle_deg(fit.normal, n_ref) < 1.0
