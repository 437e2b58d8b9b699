"""Scanner motion (seed 004): turntable axis and angle per step, linear motion, assembly.

A line scanner measures one profile per frame, in the camera frame. To build one cloud the
profiles are moved into a common frame (that of the first line): by the inverse table rotation
for a turntable, by the inverse translation for linear motion.

Turntable calibration from ArUco markers on the table top (OpenCV ``cv2.aruco`` detects them,
``cv2.solvePnP`` with ``SOLVEPNP_IPPE_SQUARE`` gives each marker's pose on undistorted pixels of
:class:`meshwright.core.Camera`). What is ours:

- the table pose per frame, two ways: each marker alone (:func:`marker_poses`), or all markers
  as one rigid board whose layout is learned from the frames (:func:`table_poses`, default of
  :func:`calibrate_turntable`: on the real turntable it halves the centre-circle RMS);
- the axis direction, two estimates: ``"rotations"`` (default) the angle-weighted average of
  the axes of the relative rotations between the poses of each marker, ``"circles"`` the normal
  of the planes in which the marker centres travel (smallest eigenvector of the pooled,
  per-marker centred scatter of the centres); both are reported (on the real turntable they
  differ by 2.6 deg, the rotation axis is the one within 0.6 deg of the table normal and stacks
  the markers slightly better); the sign is set so that the table turns by positive angles
  (right-handed about the axis) as the step number grows;
- the axis point: one least-squares circle centre shared by all markers (one radius each) in
  the plane perpendicular to the axis, placed at the markers' mean height on the axis;
- the angle per step: a linear fit of the markers' in-plane orientation angles against the step
  number with one offset per marker, unwrapped by the prediction, with its standard deviation
  and the residual RMS.

The unit of the axis point is that of ``marker_length``; the direction and angles do not depend
on it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import cv2
import numpy as np

from meshwright.core.camera import Camera
from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.core.transform import RigidTransform

ARUCO_DICTIONARIES = (
    "DICT_4X4_50",
    "DICT_5X5_50",
    "DICT_6X6_50",
    "DICT_7X7_50",
    "DICT_ARUCO_ORIGINAL",
    "DICT_APRILTAG_36h11",
    "DICT_4X4_1000",
    "DICT_5X5_1000",
    "DICT_6X6_1000",
    "DICT_7X7_1000",
)
"""Dictionaries :func:`find_aruco_dictionary` tries, smallest of each family first."""

OUTLIER_FLOOR_DEG = 0.5
"""Marker angle residuals below this are never called outliers."""

MIN_ROTATION_DEG = 2.0
"""Relative rotations below this are left out of the ``rotations`` axis estimate."""


@dataclass(frozen=True, eq=False)
class TurntableFit:
    """A calibrated turntable, in the camera frame.

    Attributes:
        axis_point: (3,) a point on the axis: the circle centre at the markers' mean height.
        axis_dir: (3,) unit axis direction; the table turns by positive angles about it.
        angle_per_step_deg: fitted table rotation per motor step, degrees.
        angle_per_step_std_deg: its standard deviation, degrees.
        steps: (n,) step number of each frame used.
        angles_deg: (n,) measured rotation of each frame relative to step 0 (mean over its
            markers), degrees.
        residual_rms_deg: RMS of the marker angles about the linear fit, degrees.
        axis_dir_rotations: (3,) the axis from the relative rotations (other estimate).
        axis_dir_circles: (3,) the axis from the centre circles (None if the arc is too short).
        method: which estimate ``axis_dir`` is.
        table_normal: (3,) mean marker normal (the table plane's normal), sign as ``axis_dir``.
        tilt_deg: angle between ``axis_dir`` and ``table_normal``, degrees.
        radii: marker id -> radius of its centre circle (the unit of the marker length).
        circle_rms: RMS of the centres about their circles.
        closure_rms: RMS distance of each marker's centres, moved into the common frame by the
            fitted transforms, from their mean: how well the fit would stack the scan lines.
        n_frames: frames with at least one marker.
        n_observations: marker poses used.
    """

    axis_point: np.ndarray
    axis_dir: np.ndarray
    angle_per_step_deg: float
    angle_per_step_std_deg: float
    steps: np.ndarray
    angles_deg: np.ndarray
    residual_rms_deg: float
    axis_dir_rotations: np.ndarray
    axis_dir_circles: np.ndarray | None
    method: str
    table_normal: np.ndarray
    tilt_deg: float
    radii: Mapping[int, float]
    circle_rms: float
    closure_rms: float
    n_frames: int
    n_observations: int

    def scaled(self, factor: float) -> TurntableFit:
        """The same fit with all lengths (axis point, radii, RMS) times ``factor``: the marker
        length was wrong by that factor (poses from a pinhole camera scale about its centre)."""
        f = float(factor)
        if not (math.isfinite(f) and f > 0):
            raise ValidationError(f"`factor` must be > 0, got {factor!r}")
        return replace(
            self,
            axis_point=self.axis_point * f,
            radii={k: v * f for k, v in self.radii.items()},
            circle_rms=self.circle_rms * f,
            closure_rms=self.closure_rms * f,
        )

    def transforms(
        self, steps: Any | None = None, *, nominal_deg: float | None = None
    ) -> np.ndarray:
        """(n, 4, 4) transforms of the lines at ``steps`` (default: the fitted frames' steps),
        with the fitted angle per step or ``nominal_deg``."""
        s = self.steps if steps is None else np.asarray(steps, dtype=np.float64).ravel()
        per = self.angle_per_step_deg if nominal_deg is None else float(nominal_deg)
        return turntable_transforms(self.axis_point, self.axis_dir, s * per)


# --------------------------------------------------------------------------- transforms


def _unit(v: Any, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64).ravel()
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValidationError(f"`{name}` must be 3 finite numbers, got {v!r}")
    n = float(np.linalg.norm(a))
    if n < 1e-12:
        raise ValidationError(f"`{name}` must not be the zero vector")
    return a / n


def _rotation_about(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    rot, _ = cv2.Rodrigues(axis * angle_rad)
    return np.asarray(rot, dtype=np.float64)


def turntable_transforms(axis_point: Any, axis_dir: Any, angles_deg: Any) -> np.ndarray:
    """(n, 4, 4) transforms moving the camera-frame points of line k into the common frame.

    Line k was measured with the table turned by ``angles_deg[k]`` (right-handed about
    ``axis_dir``) from where it stood for the common frame; its transform turns the points back
    by ``-angles_deg[k]`` about the axis through ``axis_point``.

    Example:
        >>> T = turntable_transforms((0, 0, 0), (0, 0, 1), [90.0])
        >>> np.round(T[0, :3, :3] @ [0.0, 1.0, 0.0], 12).tolist()
        [1.0, 0.0, 0.0]
    """
    p = np.asarray(axis_point, dtype=np.float64).ravel()
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValidationError(f"`axis_point` must be 3 finite numbers, got {axis_point!r}")
    a = _unit(axis_dir, "axis_dir")
    ang = np.asarray(angles_deg, dtype=np.float64).ravel()
    if not np.all(np.isfinite(ang)):
        raise ValidationError("`angles_deg` must be finite")
    out = np.tile(np.eye(4), (ang.size, 1, 1))
    for k, deg in enumerate(ang):
        rot = _rotation_about(a, -math.radians(float(deg)))
        out[k, :3, :3] = rot
        out[k, :3, 3] = p - rot @ p
    return out


def linear_transforms(direction: Any, step: float, n: int) -> np.ndarray:
    """(n, 4, 4) transforms for linear motion: line k was measured with the object moved by
    ``k * step`` along ``direction`` (camera frame); its transform moves it back."""
    d = _unit(direction, "direction")
    if not math.isfinite(float(step)):
        raise ValidationError(f"`step` must be finite, got {step!r}")
    if isinstance(n, bool) or int(n) != n or n < 0:
        raise ValidationError(f"`n` must be a whole number >= 0, got {n!r}")
    out = np.tile(np.eye(4), (int(n), 1, 1))
    out[:, :3, 3] = -np.arange(int(n), dtype=np.float64)[:, None] * float(step) * d
    return out


def assemble(lines: Sequence[Any], transforms: Any) -> tuple[np.ndarray, np.ndarray]:
    """Move each line's (m_k, 3) camera-frame points by its (4, 4) transform.

    Returns:
        ((sum m_k, 3) float64 points in the common frame, (sum m_k,) int64 line index).
    """
    T = np.asarray(transforms, dtype=np.float64)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise ValidationError(f"`transforms` must be (n, 4, 4), got shape {T.shape}")
    if len(lines) != T.shape[0]:
        raise ValidationError(
            f"{len(lines)} scan lines but {T.shape[0]} transforms: give one transform per line"
        )
    pts: list[np.ndarray] = []
    idx: list[np.ndarray] = []
    for k, line in enumerate(lines):
        a = np.asarray(line, dtype=np.float64).reshape(-1, 3) if np.size(line) else np.zeros((0, 3))
        if a.ndim != 2 or a.shape[1] != 3:
            raise ValidationError(f"scan line {k} must be (m, 3) points, got shape {a.shape}")
        pts.append(a @ T[k, :3, :3].T + T[k, :3, 3])
        idx.append(np.full(a.shape[0], k, dtype=np.int64))
    if not pts:
        return np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
    return np.concatenate(pts), np.concatenate(idx)


def table_scale(fit: TurntableFit, points: Any, *, tolerance: float = 0.02) -> float:
    """The factor that puts ``fit`` into the unit of metric ``points`` on the table top.

    The table plane is ``n . x = n . axis_point`` (n = the table normal); with a wrong marker
    length every fitted length is off by one factor, as is that plane's distance from the
    camera. ``points`` (camera frame, e.g. laser points triangulated where the line crosses the
    table) give the true distance: the ratios ``n . x / (n . axis_point)`` of the points on the
    table top agree, those of the object and the background spread. The factor is the median
    of the ratios within ``tolerance`` (relative) of the densest ratio (a histogram of
    log-ratios between 1/8 and 8). Use ``fit.scaled(table_scale(fit, points))``.
    """
    x = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    x = x[np.all(np.isfinite(x), axis=1)]
    c0 = float(fit.table_normal @ fit.axis_point)
    if abs(c0) < 1e-12:
        raise DegenerateGeometryError("the table plane passes through the camera centre")
    r = x @ fit.table_normal / c0
    lr = np.log(r[(r > 0.125) & (r < 8.0)])
    if lr.size >= 3:
        h, edges = np.histogram(
            lr, bins=np.arange(-math.log(8), math.log(8) + tolerance, tolerance)
        )
        k = int(np.argmax(h))
        peak = 0.5 * (edges[k] + edges[k + 1])
        lr = lr[np.abs(lr - peak) <= tolerance]
    if lr.size < 3:
        raise TooFewPointsError(
            f"{lr.size} of {x.shape[0]} points lie near one plane parallel to the table: "
            "give points on the table top"
        )
    return float(np.exp(np.median(lr)))


# --------------------------------------------------------------------------- markers


def _gray(image: Any) -> np.ndarray:
    if isinstance(image, (str, bytes)) or hasattr(image, "__fspath__"):
        im = cv2.imread(str(image), cv2.IMREAD_GRAYSCALE)
        if im is None:
            raise ValidationError(f"cannot read image {image!s}")
        return im
    a = np.asarray(image)
    if a.ndim == 3:
        a = cv2.cvtColor(a, cv2.COLOR_BGR2GRAY)
    if a.ndim != 2:
        raise ValidationError(f"an image must be (h, w) or (h, w, 3), got shape {a.shape}")
    return np.ascontiguousarray(a.astype(np.uint8))


def _detector(dictionary: str) -> Any:
    if not hasattr(cv2.aruco, dictionary):
        raise ValidationError(f"unknown ArUco dictionary {dictionary!r}")
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary))
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    return cv2.aruco.ArucoDetector(d, params)


def detect_markers(image: Any, dictionary: str = "DICT_4X4_50") -> dict[int, np.ndarray]:
    """ArUco markers in one image: id -> (4, 2) corner pixels (OpenCV's corner order)."""
    corners, ids, _ = _detector(dictionary).detectMarkers(_gray(image))
    if ids is None:
        return {}
    return {
        int(i): np.asarray(c, dtype=np.float64).reshape(4, 2)
        for c, i in zip(corners, ids.ravel(), strict=True)
    }


def find_aruco_dictionary(images: Sequence[Any]) -> str:
    """The dictionary of :data:`ARUCO_DICTIONARIES` that finds the most markers in ``images``."""
    grays = [_gray(im) for im in images]
    best, best_n = "", 0
    for name in ARUCO_DICTIONARIES:
        if not hasattr(cv2.aruco, name):
            continue
        det = _detector(name)
        n = sum(0 if (ids := det.detectMarkers(g)[1]) is None else len(ids) for g in grays)
        if n > best_n:
            best, best_n = name, n
    if not best:
        raise DegenerateGeometryError(
            f"no ArUco marker found in {len(grays)} image(s) with any of "
            f"{', '.join(ARUCO_DICTIONARIES)}"
        )
    return best


def marker_poses(
    images: Sequence[Any],
    camera: Camera,
    marker_length: float,
    dictionary: str = "auto",
) -> list[dict[int, RigidTransform]]:
    """Per image, marker id -> marker-to-camera pose (marker centre at the origin, z = normal).

    ``marker_length`` is the printed marker side; the translations come out in its unit.
    """
    if not (math.isfinite(float(marker_length)) and marker_length > 0):
        raise ValidationError(f"`marker_length` must be > 0, got {marker_length!r}")
    if dictionary == "auto":
        dictionary = find_aruco_dictionary(images)
    h = float(marker_length) / 2.0
    obj = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], dtype=np.float64)
    K = np.asarray(camera.K, dtype=np.float64)
    out: list[dict[int, RigidTransform]] = []
    for image in images:
        poses: dict[int, RigidTransform] = {}
        for mid, corners in detect_markers(image, dictionary).items():
            ideal = camera.undistort_points(corners)
            ok, rvec, tvec = cv2.solvePnP(obj, ideal, K, None, flags=cv2.SOLVEPNP_IPPE_SQUARE)
            if ok:
                rot, _ = cv2.Rodrigues(rvec)
                poses[mid] = RigidTransform(np.asarray(rot), np.asarray(tvec).ravel())
        out.append(poses)
    return out


def _mean_rotation(rots: Sequence[np.ndarray]) -> np.ndarray:
    U, _, Vt = np.linalg.svd(np.sum(rots, axis=0))
    R = U @ Vt
    if np.linalg.det(R) < 0:
        U[:, -1] *= -1
        R = U @ Vt
    return np.asarray(R)


def table_poses(
    images: Sequence[Any],
    camera: Camera,
    marker_length: float,
    dictionary: str = "auto",
    *,
    min_covisible: int = 3,
) -> list[dict[int, RigidTransform]]:
    """Per image, one pose of the whole table (all its markers as one rigid board): ``{0: pose}``.

    The markers' layout on the table is learned from the frames: the most often seen marker is
    the table origin, each other marker's pose relative to it is the mean (rotation: chordal
    mean, translation: median) over the frames that show both (at least ``min_covisible``;
    markers seen with it less often are left out). Each frame's table pose is then one
    ``cv2.solvePnP`` over the corners of all its layout markers (iterative, started from the
    best single-marker pose), much steadier than one small marker alone. Frames without a
    layout marker get an empty dict.
    """
    if dictionary == "auto":
        dictionary = find_aruco_dictionary(images)
    single = marker_poses(images, camera, marker_length, dictionary)
    seen: dict[int, int] = {}
    for frame in single:
        for mid in frame:
            seen[mid] = seen.get(mid, 0) + 1
    if not seen:
        raise DegenerateGeometryError(f"no ArUco marker ({dictionary}) found in the images")
    ref = max(seen, key=lambda m: (seen[m], -m))
    layout: dict[int, RigidTransform] = {ref: RigidTransform.identity()}
    for mid in seen:
        if mid == ref:
            continue
        rel = [fr[ref].inverse() @ fr[mid] for fr in single if ref in fr and mid in fr]
        if len(rel) < min_covisible:
            continue
        R = _mean_rotation([r.R for r in rel])
        t = np.median(np.array([r.t for r in rel]), axis=0)
        layout[mid] = RigidTransform(R, t)
    h = float(marker_length) / 2.0
    corners_m = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], dtype=np.float64)
    K = np.asarray(camera.K, dtype=np.float64)
    out: list[dict[int, RigidTransform]] = []
    for image, frame in zip(images, single, strict=True):
        found = detect_markers(image, dictionary)
        ids = [m for m in found if m in layout]
        if not ids:
            out.append({})
            continue
        obj = np.concatenate([layout[m].apply(corners_m) for m in ids])
        img = np.concatenate([camera.undistort_points(found[m]) for m in ids])
        start = next((frame[m] @ layout[m].inverse() for m in ids if m in frame), None)
        if start is None:
            out.append({})
            continue
        rvec0, _ = cv2.Rodrigues(start.R)
        ok, rvec, tvec = cv2.solvePnP(
            obj,
            img,
            K,
            None,
            rvec0.copy(),
            start.t.reshape(3, 1).copy(),
            True,
            flags=cv2.SOLVEPNP_ITERATIVE,
        )
        if not ok:
            out.append({})
            continue
        rot, _ = cv2.Rodrigues(rvec)
        out.append({0: RigidTransform(np.asarray(rot), np.asarray(tvec).ravel())})
    return out


# --------------------------------------------------------------------------- fitting


def _basis(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    u = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    return u, np.cross(a, u)


def fit_turntable(
    poses: Sequence[Mapping[int, Any]],
    steps: Any | None = None,
    *,
    method: str = "rotations",
) -> TurntableFit:
    """Fit the turntable axis and angle per step to marker poses of the turning table.

    Args:
        poses: per frame, marker id -> marker-to-camera pose (:class:`RigidTransform` or a
            (4, 4) matrix), as :func:`marker_poses` gives.
        steps: motor step number of each frame (default 0, 1, 2, ...).
        method: ``"rotations"`` or ``"circles"``: which axis direction estimate to use.

    Raises:
        ValidationError: bad arguments, or fewer than 3 marker poses.
        DegenerateGeometryError: the poses do not turn (all the same pose), so no axis.
    """
    if method not in ("circles", "rotations"):
        raise ValidationError(f"`method` must be 'circles' or 'rotations', got {method!r}")
    st = (
        np.arange(len(poses), dtype=np.float64)
        if steps is None
        else np.asarray(steps, float).ravel()
    )
    if st.size != len(poses):
        raise ValidationError(f"{len(poses)} frames of poses but {st.size} step numbers")
    obs: dict[int, list[tuple[float, np.ndarray, np.ndarray]]] = {}
    frames = 0
    for k, frame in enumerate(poses):
        if frame:
            frames += 1
        for mid, pose in frame.items():
            M = pose.as_matrix() if isinstance(pose, RigidTransform) else np.asarray(pose, float)
            obs.setdefault(int(mid), []).append((float(st[k]), M[:3, :3], M[:3, 3]))
    n_obs = sum(len(v) for v in obs.values())
    if n_obs < 3:
        raise ValidationError(
            f"a turntable fit needs at least 3 marker poses, got {n_obs}: give more table frames"
        )
    # rotation-axis estimate
    S = np.zeros((3, 3))
    best_angle = 0.0
    for seq in obs.values():
        R0 = seq[0][1]
        for _, R, _ in seq[1:]:
            rv, _ = cv2.Rodrigues(R @ R0.T)
            ang = float(np.linalg.norm(rv))
            best_angle = max(best_angle, ang)
            if ang >= math.radians(MIN_ROTATION_DEG):
                a = rv.ravel() / ang
                S += math.sin(min(ang, math.pi / 2)) * np.outer(a, a)
    if best_angle < math.radians(MIN_ROTATION_DEG):
        raise DegenerateGeometryError(
            f"the table does not turn between the frames (largest marker rotation "
            f"{math.degrees(best_angle):.2f} deg < {MIN_ROTATION_DEG} deg): all poses are the "
            "same, so the rotation axis cannot be found; use frames at different table angles"
        )
    axis_rot = np.linalg.eigh(S)[1][:, -1]
    # circle-plane estimate
    C = np.zeros((3, 3))
    for seq in obs.values():
        if len(seq) >= 3:
            c = np.array([s[2] for s in seq])
            d = c - c.mean(axis=0)
            C += d.T @ d
    w, V = np.linalg.eigh(C)
    axis_circ: np.ndarray | None = V[:, 0] if w[1] > 0 and w[0] < 0.05 * w[1] else None
    if axis_circ is not None and axis_circ @ axis_rot < 0:
        axis_circ = -axis_circ
    if method == "circles" and axis_circ is None:
        raise DegenerateGeometryError(
            "the marker centres do not span an arc (too little rotation, or each marker seen "
            "fewer than 3 times): use method='rotations' or frames over a larger turn"
        )
    axis = axis_circ if method == "circles" and axis_circ is not None else axis_rot
    u, v = _basis(axis)
    # angles: in-plane orientation of each marker's x axis, linear in the step
    ids = sorted(obs)
    rows_s: list[float] = []
    rows_id: list[int] = []
    rows_t: list[float] = []
    for j, mid in enumerate(ids):
        for s, R, _ in obs[mid]:
            x = R[:, 0]
            rows_s.append(s)
            rows_id.append(j)
            rows_t.append(math.atan2(float(x @ v), float(x @ u)))
    s_a = np.array(rows_s)
    j_a = np.array(rows_id)
    t_a = np.array(rows_t)
    # initial rate: consecutive observations of one marker
    rates = []
    for j in range(len(ids)):
        m = np.flatnonzero(j_a == j)
        m = m[np.argsort(s_a[m])]
        ds = np.diff(s_a[m])
        dt = (np.diff(t_a[m]) + math.pi) % (2 * math.pi) - math.pi
        ok = ds > 0
        rates.extend((dt[ok] / ds[ok]).tolist())
    rate = float(np.median(rates)) if rates else 0.0
    keep = np.ones(t_a.size, dtype=bool)
    for _ in range(5):
        off = np.zeros(len(ids))
        for j in range(len(ids)):
            m = (j_a == j) & keep
            if m.any():
                off[j] = float(np.angle(np.mean(np.exp(1j * (t_a[m] - rate * s_a[m])))))
        pred = rate * s_a + off[j_a]
        t_un = t_a + 2 * math.pi * np.round((pred - t_a) / (2 * math.pi))
        A = np.zeros((t_a.size, 1 + len(ids)))
        A[:, 0] = s_a
        A[np.arange(t_a.size), 1 + j_a] = 1.0
        A[~keep] = 0.0
        sol, *_ = np.linalg.lstsq(A[keep], t_un[keep], rcond=None)
        rate = float(sol[0])
        A[:, 0] = s_a
        A[np.arange(t_a.size), 1 + j_a] = 1.0
        r_all = t_un - A @ sol
        mad = float(np.median(np.abs(r_all[keep])))
        limit = max(5.0 * 1.4826 * mad, math.radians(OUTLIER_FLOOR_DEG))
        # markers seen in fewer than 3 frames are left out (false detections)
        counts = np.bincount(j_a, minlength=len(ids))
        new_keep = (np.abs(r_all) <= limit) & (counts[j_a] >= 3)
        if np.array_equal(new_keep, keep) or new_keep.sum() < 3:
            break
        keep = new_keep
    A = A[keep]
    res = t_un[keep] - A @ sol
    dof = max(t_a.size - A.shape[1], 1)
    s0 = math.sqrt(float(res @ res) / dof)
    cov = np.linalg.pinv(A.T @ A) * s0**2
    rate_std = math.sqrt(max(float(cov[0, 0]), 0.0))
    if rate < 0:  # turn the axis so that the table turns by positive angles
        axis, axis_rot, rate = -axis, -axis_rot, -rate
        axis_circ = None if axis_circ is None else -axis_circ
        t_un, sol = -t_un, -sol
        u, v = _basis(axis)
    s_a, j_a, t_un = s_a[keep], j_a[keep], t_un[keep]
    frame_steps = np.unique(s_a)
    angles = np.array(
        [np.mean((t_un - sol[1 + j_a])[s_a == s]) for s in frame_steps], dtype=np.float64
    )
    # axis point: one centre, a radius per marker
    P = np.array([c for mid in ids for (_, _, c) in obs[mid]])[keep]
    xy = np.stack([P @ u, P @ v], axis=1)
    B = np.zeros((P.shape[0], 2 + len(ids)))
    B[:, :2] = 2 * xy
    B[np.arange(P.shape[0]), 2 + j_a] = 1.0
    rhs = (xy**2).sum(axis=1)
    csol, *_ = np.linalg.lstsq(B, rhs, rcond=None)
    centre = csol[:2]
    radius = np.sqrt(np.maximum(csol[2:] + centre @ centre, 0.0))
    seen = np.bincount(j_a, minlength=len(ids)) > 0
    dist = np.linalg.norm(xy - centre, axis=1)
    circle_rms = float(np.sqrt(np.mean((dist - radius[j_a]) ** 2)))
    height = float(np.mean(P @ axis))
    point = centre[0] * u + centre[1] * v + height * axis
    # closure: each marker's centres moved into the common frame should coincide
    T = turntable_transforms(point, axis, s_a * math.degrees(rate))
    back = np.einsum("nij,nj->ni", T[:, :3, :3], P) + T[:, :3, 3]
    spread = np.zeros(P.shape[0])
    for j in range(len(ids)):
        m = j_a == j
        if m.any():
            spread[m] = np.linalg.norm(back[m] - back[m].mean(axis=0), axis=1)
    closure_rms = float(np.sqrt(np.mean(spread**2)))
    normals = np.array([R[:, 2] for mid in ids for (_, R, _) in obs[mid]])[keep]
    normals[normals @ axis < 0] *= -1
    tn = normals.mean(axis=0)
    tn /= np.linalg.norm(tn)
    tilt = math.degrees(math.acos(min(1.0, abs(float(tn @ axis)))))
    return TurntableFit(
        axis_point=point,
        axis_dir=axis,
        angle_per_step_deg=math.degrees(rate),
        angle_per_step_std_deg=math.degrees(rate_std),
        steps=frame_steps,
        angles_deg=np.degrees(angles),
        residual_rms_deg=math.degrees(s0),
        axis_dir_rotations=axis_rot,
        axis_dir_circles=axis_circ,
        method=method if method == "rotations" or axis_circ is not None else "rotations",
        table_normal=tn,
        tilt_deg=tilt,
        radii={mid: float(radius[j]) for j, mid in enumerate(ids) if seen[j]},
        circle_rms=circle_rms,
        closure_rms=closure_rms,
        n_frames=frames,
        n_observations=int(keep.sum()),
    )


def calibrate_turntable(
    images: Sequence[Any],
    camera: Camera,
    *,
    marker_length: float,
    steps: Any | None = None,
    dictionary: str = "auto",
    method: str = "rotations",
    board: bool = True,
) -> TurntableFit:
    """Detect the table's ArUco markers in ``images`` and fit the turntable.

    ``board=True``: one pose per frame from all markers (:func:`table_poses`); ``False``: each
    marker on its own (:func:`marker_poses`). Then :func:`fit_turntable`. The axis point comes
    out in the unit of ``marker_length`` (the printed marker side).
    """
    find = table_poses if board else marker_poses
    poses = find(images, camera, marker_length, dictionary)
    return fit_turntable(poses, steps, method=method)
