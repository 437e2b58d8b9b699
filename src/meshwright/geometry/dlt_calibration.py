"""Calibration of several images from 3D control points: seed 002's workflow (chapter 2.1).

:func:`calibrate_dlt` chains the pieces of :mod:`meshwright.geometry.dlt` (normalised DLT per
image, the 2.16 iteration that recomputes the control points from all images, the
decomposition into K, R, t) with the nonlinear refinement of
:mod:`meshwright.geometry.camera_refine` (reprojection error, Brown distortion, covariances),
and checks the input (>= 6 control points per image, each point in >= 2 images for the
iteration, control points in front of every camera). Hand-written: the workflow and checks.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from meshwright.core.camera import Camera
from meshwright.core.checks import check_positive, frozen
from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.core.observations import ControlPoints, Observations
from meshwright.geometry.camera_refine import refine_cameras
from meshwright.geometry.dlt import (
    Solver,
    apply_projective_3d,
    decompose_projection_matrix,
    dlt_solve,
    dlt_triangulate,
    fit_projective_3d,
)


@dataclass(frozen=True, eq=False)
class DLTCamera:
    """One image's calibration.

    Attributes:
        name: the camera (image) name.
        P: (3, 4) float64 DLT projection matrix (``|P[2, :3]| = 1``, ``det P[:, :3] > 0``).
        camera_linear: the decomposition of P (skew kept, no distortion).
        camera: the final camera: the refined one (zero skew, distortion) with ``refine``,
            else ``camera_linear``.
        skew: ``K[0, 1]`` of the decomposition, pixels (0 for an ideal sensor).
        point_names: the control points used, in the order of ``residuals``.
        residuals: (k, 2) float64 ``projected - observed`` of ``camera``, pixels.
        rms: RMS residual length of ``camera``, pixels.
        rms_linear: RMS residual length of ``camera_linear`` on the points it was fitted to
            (the iterated ones with ``iterate``), pixels.
        thickness: smallest / largest principal extent of the image's normalised control
            points (coplanarity measure, refused below :data:`COPLANAR_TOL`).
        condition: condition number of the DLT system.
        parameter_names: names of the refined parameters (empty without refinement).
        covariance: (p, p) float64 a-posteriori covariance of the refined parameters, or None;
            units: radians, world unit, pixels, unitless distortion.
        sigma0: a-posteriori standard deviation of unit weight of the refinement (pixels when
            the observations carry no sigma); NaN without refinement.
    """

    name: str
    P: np.ndarray
    camera_linear: Camera
    camera: Camera
    skew: float
    point_names: tuple[str, ...]
    residuals: np.ndarray
    rms: float
    rms_linear: float
    thickness: float
    condition: float
    parameter_names: tuple[str, ...] = ()
    covariance: np.ndarray | None = None
    sigma0: float = float("nan")

    def __post_init__(self) -> None:
        object.__setattr__(self, "P", frozen(np.asarray(self.P)))
        object.__setattr__(self, "residuals", frozen(np.asarray(self.residuals)))
        if self.covariance is not None:
            object.__setattr__(self, "covariance", frozen(np.asarray(self.covariance)))

    @property
    def std(self) -> dict[str, float]:
        """Standard deviations of the refined parameters by name (empty without refinement)."""
        if self.covariance is None:
            return {}
        sd = np.sqrt(np.diag(self.covariance))
        return dict(zip(self.parameter_names, sd.tolist(), strict=True))


@dataclass(frozen=True, eq=False)
class DLTResult:
    """Calibration of several images from control points.

    Attributes:
        cameras: one :class:`DLTCamera` per image, in the order of the observations' cameras.
        points: the control points the final cameras were fitted to (only those observed):
            the given ones when refined, else those of the linear cameras (the iterated ones
            with ``iterate``). ``residuals``, ``rms`` and ``point_rms`` refer to them.
        iterated_points: the control points recomputed by the 2.16 iteration (the ones the
            linear cameras fit), or None without iteration.
        changes: (iterations,) float64 largest point displacement of each 2.16 iteration,
            world unit (empty without iteration).
        converged: whether the iteration reached ``tol`` (True without iteration).
        rms: RMS residual length over all images, pixels.
        point_rms: (k,) float64 RMS residual length of each of ``points`` over its images,
            pixels.
        ignored_points: observed point names that are not control points (left out).
    """

    cameras: tuple[DLTCamera, ...]
    points: ControlPoints
    iterated_points: ControlPoints | None
    changes: np.ndarray
    converged: bool
    rms: float
    point_rms: np.ndarray
    ignored_points: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "changes", frozen(np.asarray(self.changes, dtype=np.float64)))
        object.__setattr__(self, "point_rms", frozen(np.asarray(self.point_rms)))

    @property
    def iterations(self) -> int:
        """Number of 2.16 iterations run."""
        return len(self.changes)

    def camera_list(self) -> list[Camera]:
        """The final cameras."""
        return [c.camera for c in self.cameras]

    def worst_points(self, count: int = 5) -> list[tuple[str, float]]:
        """The ``count`` control points with the largest RMS residual: (name, pixels)."""
        order = np.argsort(-self.point_rms, kind="stable")[:count]
        return [(self.points.names[i], float(self.point_rms[i])) for i in order]


def _image_size(image_sizes: Any, name: str) -> tuple[int, int]:
    if isinstance(image_sizes, Mapping):
        if name not in image_sizes:
            raise ValidationError(
                f"`image_sizes` has no entry for camera {name!r} (it names "
                f"{sorted(image_sizes)[:5]})"
            )
        size = image_sizes[name]
    else:
        size = image_sizes
    try:
        w, h = size
        ok = not isinstance(w, bool) and not isinstance(h, bool) and int(w) == w and int(h) == h
    except (TypeError, ValueError):
        ok = False
    if not ok or w <= 0 or h <= 0:
        raise ValidationError(
            "`image_sizes` must be (width, height) positive integers in pixels, or a mapping "
            f"camera name -> (width, height); got {size!r} for camera {name!r}"
        )
    return int(w), int(h)


def _check_in_front(depth: np.ndarray, name: str) -> None:
    behind = int(np.count_nonzero(depth <= 0))
    if behind:
        raise DegenerateGeometryError(
            f"camera {name!r}: {behind} of {len(depth)} control points lie behind the camera, "
            "which no real camera sees; check this image's observations for wrong point "
            "names, the control points for a mirrored (left-handed) axis, or swapped u/v "
            "columns"
        )


@dataclass(frozen=True)
class _Setup:
    names: list[str]
    sizes: list[tuple[int, int]]
    sel: list[np.ndarray]  # per camera: its observations (indices into obs)
    pts: list[np.ndarray]  # per camera: their control point indices
    ctrl_index: np.ndarray  # per observation: control point index, -1 if not a control point


def _setup(control: ControlPoints, obs: Observations, image_sizes: Any, iterate: bool) -> _Setup:
    if not isinstance(control, ControlPoints):
        raise ValidationError(f"`control` must be ControlPoints, got {type(control).__name__}")
    if not isinstance(obs, Observations):
        raise ValidationError(f"`obs` must be Observations, got {type(obs).__name__}")
    index = {n: i for i, n in enumerate(control.names)}
    to_ctrl = np.array([index.get(n, -1) for n in obs.point_names], dtype=np.int64)
    ctrl_index = to_ctrl[obs.point_index] if len(obs) else np.zeros(0, dtype=np.int64)
    names, sizes, sel, pts = [], [], [], []
    for c, cname in enumerate(obs.camera_names):
        s = np.flatnonzero((obs.camera_index == c) & (ctrl_index >= 0))
        if len(s) < 6:
            raise TooFewPointsError(
                f"camera {cname!r} sees {len(s)} control points; the DLT needs at least 6 per image"
            )
        names.append(cname)
        sizes.append(_image_size(image_sizes, cname))
        sel.append(s)
        pts.append(ctrl_index[s])
    if not names:
        raise TooFewPointsError("the observations name no camera")
    if iterate:
        if len(names) < 2:
            raise TooFewPointsError(
                "the iterative DLT recomputes the control points by intersection from all "
                f"images and needs at least 2, got 1 ({names[0]!r}); pass iterate=False (CLI: "
                "--no-iterate)"
            )
        seen = np.bincount(ctrl_index[ctrl_index >= 0], minlength=len(control))
        single = [control.names[i] for i in np.flatnonzero(seen == 1)]
        if single:
            raise TooFewPointsError(
                f"control points {single[:8]} are seen in only one image; the iterative DLT "
                "re-intersects each control point and needs it in at least 2 images (drop "
                "them, or pass iterate=False; CLI: --no-iterate)"
            )
    return _Setup(names, sizes, sel, pts, ctrl_index)


def calibrate_dlt(
    control: ControlPoints,
    obs: Observations,
    *,
    image_sizes: Mapping[str, tuple[int, int]] | tuple[int, int],
    iterate: bool = True,
    tol: float | None = None,
    max_iterations: int = 100,
    datum: Literal["projective", "free"] = "projective",
    refine: bool = True,
    distortion: bool | Sequence[str] = True,
    shared_intrinsics: bool = False,
    solver: Solver = "svd",
) -> DLTResult:
    """Calibrate every image from 3D control points: seed 002's DLT, its iteration, a refinement.

    Steps: for every image the normalised DLT (:func:`dlt_projection_matrix`, >= 6 control
    points); optionally the seed's 2.16 iteration (triangulate the control points from all
    images with :func:`dlt_triangulate`, re-estimate every P from them, until no point moves
    more than ``tol``); the decomposition into K, R, t (:func:`decompose_projection_matrix`);
    optionally the nonlinear refinement of the reprojection error
    (:func:`~meshwright.geometry.camera_refine.refine_cameras`: pose, fx, fy, cx, cy,
    distortion; zero skew), starting from the DLT cameras, on the *given* control points.

    The iteration (its use: control points measured less precisely than the images, e.g.
    picked by hand on a scanned model) has a weakness the seed does not mention: cameras and
    points recomputed from each other are only defined up to a 3D projective transformation,
    and the points drift along it without changing the image residuals (measured: 1.5e-5 m
    per iteration, never converging, focal lengths 10 % off after 200 iterations; a
    similarity or affine re-anchoring drifts just the same). ``datum="projective"`` (default)
    maps the recomputed points back onto the given control points by the best 3D projective
    transformation (:func:`fit_projective_3d`) after every iteration, which removes exactly
    that freedom: it converges in ~15 iterations. ``datum="free"`` is the seed as printed.
    With exact control points the iteration gains nothing (it fits the pixel noise, and any
    lens distortion, into the points); with 2 mm control point noise it halves their error
    (see the tests). The refinement therefore works on the given control points, the datum
    the user trusts, whether the iteration ran or not (refined on the iterated points, the
    distortion would be absorbed by them: k2 off by 1.2 on seed 002's face scene); for the
    seed's purely linear result with recomputed points use ``refine=False``.

    Args:
        control: the control points (world unit). Observed points that are not control points
            are left out (and listed in ``ignored_points``).
        obs: image observations, pixels; ``obs.sigma`` (pixels) weights the refinement.
        image_sizes: (width, height) in pixels of every image, or a mapping camera name ->
            (width, height).
        iterate: run the 2.16 iteration (needs >= 2 images and each control point in >= 2).
        tol: iteration threshold on the largest point displacement, world unit; default
            1e-9 of the control points' extent.
        max_iterations: most 2.16 iterations (``converged`` is False when reached).
        datum: ``"projective"`` or ``"free"``, see above.
        refine: run the nonlinear refinement.
        distortion: refined distortion terms: True (k1, k2, p1, p2), False (none), or names
            from ``("k1", "k2", "p1", "p2", "k3")``.
        shared_intrinsics: refine one K and distortion for all images (one physical camera).
        solver: ``"svd"`` or the seed's ``"normal_equations"``, see
            :func:`dlt_projection_matrix`.

    Returns:
        :class:`DLTResult`. After the iteration the refinement's sigma0 is optimistic (the
        points were fitted to the same pixels).

    Raises:
        TooFewPointsError: an image with fewer than 6 control points (naming it); with
            ``iterate``, a control point seen in only one image (naming it) or a single image.
        DegenerateGeometryError: coplanar control points in an image, control points behind a
            camera, an undetermined refinement.
        ValidationError: missing image sizes, bad options.

    Example:
        >>> from meshwright.synth import intrinsics, look_at
        >>> rng = np.random.default_rng(0)
        >>> X = rng.uniform(-0.2, 0.2, (12, 3))
        >>> cams = [look_at(intrinsics(640, 480), e, (0, 0, 0), name=f"c{i}")
        ...         for i, e in enumerate([(0.3, -1.0, 0.6), (-0.5, -0.9, 0.5)])]
        >>> obs = Observations.from_arrays(np.stack([c.project(X) for c in cams]),
        ...                                camera_names=["c0", "c1"])
        >>> ctrl = ControlPoints(obs.point_names, X)
        >>> res = calibrate_dlt(ctrl, obs, image_sizes=(640, 480), refine=False)
        >>> round(res.cameras[0].camera.fx, 6), res.rms < 1e-9
        (554.256258, True)
    """
    setup = _setup(control, obs, image_sizes, iterate)
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, int):
        raise ValidationError(f"`max_iterations` must be an integer >= 1, got {max_iterations!r}")
    if max_iterations < 1:
        raise ValidationError(f"`max_iterations` must be an integer >= 1, got {max_iterations!r}")
    if datum not in ("projective", "free"):
        raise ValidationError(f"`datum` must be 'projective' or 'free', got {datum!r}")
    uv = np.asarray(obs.uv)
    used = np.unique(np.concatenate(setup.pts))
    X0 = np.array(control.xyz, dtype=np.float64)
    extent = float(np.ptp(X0[used], axis=0).max())
    tol_v = 1e-9 * extent if tol is None else check_positive(tol, "tol")

    def fit(X: np.ndarray) -> list[tuple[np.ndarray, float, float]]:
        return [
            dlt_solve(X[p], uv[s], solver, f"camera {nm!r}")
            for nm, p, s in zip(setup.names, setup.pts, setup.sel, strict=True)
        ]

    X = X0.copy()
    fits = fit(X)
    changes: list[float] = []
    converged = True
    if iterate:
        converged = False
        all_sel = np.concatenate(setup.sel)
        cam_of = np.concatenate([np.full(len(s), i) for i, s in enumerate(setup.sel)])
        for _ in range(max_iterations):
            Xt = dlt_triangulate(
                np.stack([f[0] for f in fits]),
                cam_of,
                setup.ctrl_index[all_sel],
                uv[all_sel],
                n_points=len(X0),
            )[used]
            if datum == "projective":
                Xt = apply_projective_3d(fit_projective_3d(Xt, X0[used]), Xt)
            change = float(np.linalg.norm(Xt - X[used], axis=1).max())
            changes.append(change)
            X[used] = Xt
            if change < tol_v:
                converged = True
                break
            fits = fit(X)
    linear = []
    for (P, _, _), nm, size, p in zip(fits, setup.names, setup.sizes, setup.pts, strict=True):
        _check_in_front(X[p] @ P[2, :3] + P[2, 3], nm)
        linear.append(decompose_projection_matrix(P, size[0], size[1], name=nm))
    final, Xf = linear, X
    refinement = None
    if refine:
        all_sel = np.concatenate(setup.sel)
        Xf = X0
        refinement = refine_cameras(
            linear,
            X0,
            np.concatenate([np.full(len(s), i) for i, s in enumerate(setup.sel)]),
            setup.ctrl_index[all_sel],
            uv[all_sel],
            sigma=None if obs.sigma is None else obs.sigma[all_sel],
            distortion=distortion,
            shared_intrinsics=shared_intrinsics,
        )
        final = list(refinement.cameras)
    results = []
    sq = np.zeros(len(X0))
    count = np.zeros(len(X0))
    all_res = []
    for i, nm in enumerate(setup.names):
        p, s = setup.pts[i], setup.sel[i]
        proj, depth = final[i].project(Xf[p], return_depth=True)
        _check_in_front(depth, nm)
        res = proj - uv[s]
        np.add.at(sq, p, np.sum(res**2, axis=1))
        np.add.at(count, p, 1)
        all_res.append(res)
        P, thickness, condition = fits[i]
        results.append(
            DLTCamera(
                name=nm,
                P=P,
                camera_linear=linear[i],
                camera=final[i],
                skew=float(linear[i].K[0, 1]),
                point_names=tuple(control.names[j] for j in p),
                residuals=res,
                rms=_rms(res),
                rms_linear=_rms(linear[i].project(X[p]) - uv[s]),
                thickness=thickness,
                condition=condition,
                parameter_names=refinement.parameter_names if refinement else (),
                covariance=refinement.covariances[i] if refinement else None,
                sigma0=refinement.sigma0[i] if refinement else float("nan"),
            )
        )
    observed = {obs.point_names[j] for j in np.unique(obs.point_index)}
    names = tuple(control.names[j] for j in used)
    return DLTResult(
        cameras=tuple(results),
        points=ControlPoints(names, Xf[used], unit=control.unit),
        iterated_points=ControlPoints(names, X[used], unit=control.unit) if iterate else None,
        changes=np.array(changes),
        converged=converged,
        rms=_rms(np.vstack(all_res)),
        point_rms=np.sqrt(sq[used] / count[used]),
        ignored_points=tuple(sorted(observed - set(control.names))),
    )


def _rms(res: np.ndarray) -> float:
    """RMS length of (k, 2) residual vectors, pixels."""
    return float(np.sqrt(np.mean(np.sum(res**2, axis=1)))) if len(res) else float("nan")
