"""Viewpoints for renders: named presets, azimuth/elevation, automatic framing, real cameras.

Conventions (written down once, used by :mod:`meshwright.report.render`):

- ``up`` names the world axis that points up on screen: ``"+z"`` (default; survey, laser and
  photogrammetry data), ``"+y"`` (graphics / Stanford scans) or ``"-y"`` (an OpenCV camera
  frame: y down, z forward; the "front" view then shows what that camera saw). Any signed axis
  ``±x``, ``±y``, ``±z`` is accepted.
- Each ``up`` fixes a right-handed basis (right ``r0``, forward ``f0``, up ``u0``) with
  ``r0 × f0 = u0``: for ``+z`` it is (x, y, z), so the **front** view looks along +y with +x to
  the right; for ``+y`` it is (x, -z, y); for ``-y`` it is (x, z, -y).
- Azimuth (degrees) turns the camera about ``u0``: 0 = front, 90 = right (camera on the +r0
  side), 180 = back, -90 = left. Elevation (degrees) lifts it: 90 = top (looking down, image up
  = far side ``f0``), -90 = bottom. "iso" is azimuth 45, elevation 35.26 (arctan 1/√2).
- Matrices follow OpenGL: the view matrix maps world to eye coordinates (x right, y up, z
  towards the viewer) and the projection maps eye to clip coordinates; the renderers turn NDC
  into image rows so that row 0 is the top of the picture.

Hand-written: preset parsing, the framing solver and the OpenCV-``K``-to-OpenGL projection;
no library does these for an arbitrary point set and meshwright's :class:`Camera`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from meshwright.core.camera import Camera
from meshwright.core.errors import ValidationError

ISO_ELEVATION_DEG = math.degrees(math.atan(1.0 / math.sqrt(2.0)))

#: Fraction of the image kept free on each side when framing automatically.
FRAME_MARGIN = 0.06


@dataclass(frozen=True)
class View:
    """A viewing direction around the object.

    Attributes:
        azimuth: degrees about the up axis, 0 = front, 90 = right.
        elevation: degrees above the horizontal, in [-90, 90].
        name: the preset name, or "" for an explicit direction.
    """

    azimuth: float
    elevation: float
    name: str = ""

    def __post_init__(self) -> None:
        for attr in ("azimuth", "elevation"):
            value = getattr(self, attr)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValidationError(f"view `{attr}` must be a number of degrees, got {value!r}")
            if not math.isfinite(value):
                raise ValidationError(f"view `{attr}` must be finite, got {value!r}")
            object.__setattr__(self, attr, float(value))
        if not -90.0 <= self.elevation <= 90.0:
            raise ValidationError(
                f"view `elevation` must be in [-90, 90] degrees, got {self.elevation}"
            )

    def label(self) -> str:
        """Short text for captions: the preset name or ``az=30,el=20``."""
        return self.name or f"az={self.azimuth:g},el={self.elevation:g}"


PRESETS: dict[str, View] = {
    "front": View(0.0, 0.0, "front"),
    "back": View(180.0, 0.0, "back"),
    "left": View(-90.0, 0.0, "left"),
    "right": View(90.0, 0.0, "right"),
    "top": View(0.0, 90.0, "top"),
    "bottom": View(0.0, -90.0, "bottom"),
    "iso": View(45.0, ISO_ELEVATION_DEG, "iso"),
}

_VIEW_HELP = "use a preset (" + ", ".join(PRESETS) + ") or 'az=<deg>,el=<deg>' (e.g. 'az=30,el=20')"
_KEY_ALIASES = {"az": "az", "azimuth": "az", "el": "el", "elev": "el", "elevation": "el"}


def parse_view(text: str | View) -> View:
    """Parse a view given on the command line.

    Args:
        text: a preset name (``front``, ``back``, ``left``, ``right``, ``top``, ``bottom``,
            ``iso``; any case) or ``az=<deg>,el=<deg>`` (``azimuth``/``elevation`` also
            accepted, either may be left out and defaults to 0). A :class:`View` is returned
            unchanged.

    Raises:
        ValidationError: naming the text and the accepted forms.

    Example:
        >>> parse_view("az=30, el=20")
        View(azimuth=30.0, elevation=20.0, name='')
        >>> parse_view("ISO").name
        'iso'
    """
    if isinstance(text, View):
        return text
    if not isinstance(text, str):
        raise ValidationError(f"`view` must be a string or View, got {type(text).__name__}")
    cleaned = text.strip().lower()
    if cleaned in PRESETS:
        return PRESETS[cleaned]
    if not cleaned or "=" not in cleaned:
        raise ValidationError(f"unknown view {text!r}: {_VIEW_HELP}")
    values: dict[str, float] = {}
    for part in cleaned.split(","):
        match = re.fullmatch(r"\s*([a-z]+)\s*=\s*([-+0-9.eE]+)\s*", part)
        if match is None or match.group(1) not in _KEY_ALIASES:
            raise ValidationError(f"cannot parse view {text!r} at {part.strip()!r}: {_VIEW_HELP}")
        key = _KEY_ALIASES[match.group(1)]
        if key in values:
            raise ValidationError(f"view {text!r} gives {key} twice: {_VIEW_HELP}")
        try:
            values[key] = float(match.group(2))
        except ValueError:
            raise ValidationError(
                f"view {text!r}: {match.group(2)!r} is not a number of degrees"
            ) from None
    return View(values.get("az", 0.0), values.get("el", 0.0))


Z_UP_SUFFIXES = (".las", ".laz", ".e57")
Y_UP_SUFFIXES = (".obj", ".glb", ".gltf")
#: Fallbacks for data the checks leave undecided: PLY (Stanford scans) y-up, else z-up.
Y_UP_FALLBACK_SUFFIXES = (".ply",)
_MAX_UP_POINTS = 20_000
_CONTACT = 0.03  # points within 3 % of the extent of the lowest one touch the ground
_CLEAR_WIN = 1.5  # a footprint must beat the other by this factor to decide
_PLY_WIN = 5.0  # ... and by this factor to overrule the y-up convention of PLY scans
_MIN_SUPPORT = 0.02  # footprints below 2 % of the extent squared decide nothing
_FLAT = 0.25  # data thinner than this share of its other sizes along z (or y) is flat


def choose_up(
    points: np.ndarray | None,
    source: object | None = None,
    meta: Mapping[str, Any] | None = None,
) -> tuple[str, str]:
    """The up axis for data whose file or caller does not state one, and why.

    In order:

    1. the file type: LAS/LAZ/E57 are z-up by definition, OBJ and glTF y-up;
    2. survey coordinates (a centre more than 50 extents and 1000 units from the origin): +z;
    3. an organised cloud in a camera frame (``meta["grid_shape"]`` and every point in front
       of the camera, z > 0): -y (OpenCV camera, y down);
    4. flat data: z (or y) spans less than a quarter of both other sizes (a terrain, a
       relief): that axis;
    5. how the data would stand: of +z and +y, the axis along which it rests most stably on
       its lowest points: the footprint (convex hull of the points within 3 % of the extent
       above the lowest ones; a quarter of its area when the centroid is outside it) must be
       at least 2 % of the extent squared and 1.5 times the other one (5 times for +z in a
       PLY file: a range scan is a sheet seen along z). A terrain, or a floor with a ball on
       it, rests flat on its up axis; the Stanford bunny on its feet (+y). Tall thin objects
       rest more stably lying down: they are drawn lying unless their file type decides;
    6. otherwise PLY files +y (the Stanford convention), anything else +z.

    Args:
        points: (n, 3) float64 points (a mesh's vertices), or None.
        source: the file name the data came from (only its suffix is used), or None.
        meta: the object's ``meta`` (``grid_shape`` marks an organised cloud).

    Returns:
        ``(axis, reason)``, e.g. ``("+y", "OBJ files are y-up")``.
    """
    name = "" if source is None else str(source).lower()
    kind = Path(name).suffix.lstrip(".").upper() or "these"
    if name.endswith(Y_UP_SUFFIXES):
        return "+y", f"{kind} files are y-up"
    if name.endswith(Z_UP_SUFFIXES):
        return "+z", f"{kind} files are z-up"
    fallback = "+y" if name.endswith(Y_UP_FALLBACK_SUFFIXES) else "+z"
    why_fallback = "PLY scans are y-up by convention" if fallback == "+y" else "z-up by default"
    if points is None or len(points) < 4:
        return fallback, why_fallback
    pts = np.asarray(points, dtype=np.float64)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) < 4:
        return fallback, why_fallback
    pts = pts[:: max(1, len(pts) // _MAX_UP_POINTS)]
    lo, hi = np.percentile(pts, [0.5, 99.5], axis=0)
    extent = float(np.max(hi - lo))
    if extent <= 0:
        return fallback, why_fallback
    centre = np.abs(0.5 * (lo + hi)).max()
    if centre > 50.0 * extent and centre > 1000.0:
        return "+z", "survey coordinates (far from the origin) are z-up"
    if meta and meta.get("grid_shape") is not None and np.mean(pts[:, 2] > 0) > 0.99:
        return "-y", "an organised cloud in a camera frame (y down)"
    size = hi - lo
    for axis, k in (("+z", 2), ("+y", 1)):
        others = [size[i] for i in range(3) if i != k]
        if size[k] < _FLAT * min(others):
            return axis, f"flat data (a terrain, a relief) lies across {axis[1]}"
    score = {"+z": _support(pts, 2, extent), "+y": _support(pts, 1, extent)}
    for axis, other in (("+z", "+y"), ("+y", "+z")):
        # a PLY range scan is a sheet seen along z: z must win clearly against PLY's +y
        factor = _PLY_WIN if fallback == "+y" and axis == "+z" else _CLEAR_WIN
        if score[axis] >= _MIN_SUPPORT and score[axis] > factor * score[other]:
            return axis, f"the data rests on its lowest {axis[1]} points"
    return fallback, why_fallback


def _support(points: np.ndarray, axis: int, extent: float) -> float:
    """Footprint area (in extent², a quarter if the centroid is outside it) of ``points``
    resting on their lowest points along ``axis``."""
    from scipy.spatial import ConvexHull, QhullError

    h = points[:, axis]
    base = np.percentile(h, 0.5)
    other = [i for i in range(3) if i != axis]
    contact = points[h < base + _CONTACT * extent][:, other]
    if len(contact) < 3:
        return 0.0
    try:
        hull = ConvexHull(contact)
    except (QhullError, ValueError):
        return 0.0
    area = float(hull.volume) / extent**2
    centroid = points[:, other].mean(axis=0)
    inside = bool(np.all(hull.equations[:, :2] @ centroid + hull.equations[:, 2] < 0))
    return area if inside else 0.25 * area


def resolve_up(
    up: str,
    points: np.ndarray | None = None,
    source: object | None = None,
    meta: Mapping[str, Any] | None = None,
) -> str:
    """The up axis to draw with: ``up`` itself (validated), or for ``"auto"``
    :func:`choose_up`'s choice from the file type and the data."""
    if str(up).strip().lower() != "auto":
        up_basis(up)  # validates
        return str(up).strip()
    return choose_up(points, source, meta)[0]


def up_basis(up: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The right-handed (right, forward, up) world basis for an ``up`` axis name.

    Args:
        up: ``"+z"``, ``"z"``, ``"-y"``, ... (sign optional, ``+`` by default).

    Returns:
        three (3,) float64 unit vectors ``r0, f0, u0`` with ``r0 × f0 = u0``.
    """
    match = re.fullmatch(r"\s*([+-]?)\s*([xyz])\s*", str(up).lower())
    if match is None:
        raise ValidationError(f"`up` must be a signed axis such as '+z', '-y' or 'x', got {up!r}")
    sign = -1.0 if match.group(1) == "-" else 1.0
    axis = "xyz".index(match.group(2))
    u0 = np.zeros(3)
    u0[axis] = sign
    r0 = np.array([0.0, 1.0, 0.0]) if axis == 0 else np.array([1.0, 0.0, 0.0])
    f0 = np.cross(u0, r0)
    return r0, f0, u0


def view_basis(view: View, up: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Camera axes for ``view``: right, image-up and forward (viewing direction), world frame.

    Returns:
        three (3,) float64 unit vectors ``r, u, f`` (right-handed: ``r × u = -f``).
    """
    r0, f0, u0 = up_basis(up)
    az, el = math.radians(view.azimuth), math.radians(view.elevation)
    to_camera = math.cos(el) * (math.sin(az) * r0 - math.cos(az) * f0) + math.sin(el) * u0
    f = -to_camera
    r = math.cos(az) * r0 + math.sin(az) * f0
    u = np.cross(r, f)
    return r, u / np.linalg.norm(u), f


def look_matrix(eye: np.ndarray, r: np.ndarray, u: np.ndarray, f: np.ndarray) -> np.ndarray:
    """(4, 4) float64 OpenGL view matrix of a camera at ``eye`` with axes ``r, u, f``."""
    V = np.eye(4)
    V[0, :3], V[1, :3], V[2, :3] = r, u, -f
    V[:3, 3] = -V[:3, :3] @ eye
    return V


def perspective_matrix(tan_x: float, tan_y: float, near: float, far: float) -> np.ndarray:
    """(4, 4) float64 OpenGL projection for half-angle tangents ``tan_x``, ``tan_y``."""
    P = np.zeros((4, 4))
    P[0, 0], P[1, 1] = 1.0 / tan_x, 1.0 / tan_y
    P[2, 2] = -(far + near) / (far - near)
    P[2, 3] = -2.0 * far * near / (far - near)
    P[3, 2] = -1.0
    return P


def orthographic_matrix(half_w: float, half_h: float, near: float, far: float) -> np.ndarray:
    """(4, 4) float64 OpenGL orthographic projection of a ``2 half_w x 2 half_h`` window."""
    P = np.eye(4)
    P[0, 0], P[1, 1] = 1.0 / half_w, 1.0 / half_h
    P[2, 2] = -2.0 / (far - near)
    P[2, 3] = -(far + near) / (far - near)
    return P


def _depth_range(depth: np.ndarray, scale: float) -> tuple[float, float]:
    lo, hi = float(depth.min()), float(depth.max())
    pad = 0.02 * (hi - lo) + 1e-6 * scale
    near = max(lo - pad, 1e-4 * (hi + pad), 1e-12)
    return near, hi + pad


def framed_matrices(
    points: np.ndarray,
    view: View,
    *,
    width: int,
    height: int,
    up: str = "+z",
    fov_deg: float = 30.0,
    projection: str = "perspective",
    margin: float = FRAME_MARGIN,
) -> tuple[np.ndarray, np.ndarray, bool]:
    """View and projection matrices that frame ``points`` seen from ``view``.

    The camera looks along the view direction at the points' bounding-box centre, then moves
    sideways and back until every point lies inside the image with ``margin`` free on each side.

    Args:
        points: (n, 3) float64 world points to frame (vertices or cloud points), n >= 1.
        view: the viewing direction.
        width, height: image size in pixels.
        up: world up axis (see module docstring).
        fov_deg: vertical field of view in degrees (perspective only).
        projection: ``"perspective"`` or ``"orthographic"``.
        margin: free fraction of the image on each side.

    Returns:
        view matrix (4, 4), projection matrix (4, 4), and whether the projection is
        orthographic.
    """
    if projection not in ("perspective", "orthographic"):
        raise ValidationError(
            f"`projection` must be 'perspective' or 'orthographic', got {projection!r}"
        )
    if not 1.0 <= fov_deg <= 120.0:
        raise ValidationError(f"`fov_deg` must be in [1, 120] degrees, got {fov_deg}")
    r, u, f = view_basis(view, up)
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre = 0.5 * (lo + hi)
    radius = 0.5 * float(np.linalg.norm(hi - lo))
    if radius <= 1e-12 * max(1.0, float(np.abs(centre).max())):
        radius = 1.0 if not np.any(centre) else 1e-3 * float(np.abs(centre).max())
    rel = points - centre
    px, py, pz = rel @ r, rel @ u, rel @ f
    aspect = width / height
    keep = 1.0 - 2.0 * margin
    if projection == "orthographic":
        cx, cy = 0.5 * (px.min() + px.max()), 0.5 * (py.min() + py.max())
        half_h = max(float(np.ptp(py)) / 2.0, float(np.ptp(px)) / 2.0 / aspect) / keep
        half_h = max(half_h, 1e-3 * radius)
        dist = 2.0 * radius + 1.0 * radius
        eye = centre + cx * r + cy * u - dist * f
        near, far = _depth_range(dist + pz, radius)
        V = look_matrix(eye, r, u, f)
        return V, orthographic_matrix(half_h * aspect, half_h, near, far), True
    tan_y = math.tan(math.radians(fov_deg) / 2.0)
    tan_x = tan_y * aspect
    shift_x = shift_y = 0.0
    dist = radius
    for _ in range(3):  # move sideways to centre the projected extent, then back to fit
        sx, sy = px - shift_x, py - shift_y
        dist = float(
            max(
                np.max(np.abs(sx) / (tan_x * keep) - pz),
                np.max(np.abs(sy) / (tan_y * keep) - pz),
                np.max(-pz) + 0.05 * radius,
            )
        )
        depth = dist + pz
        ndc_x, ndc_y = sx / depth / tan_x, sy / depth / tan_y
        shift_x += 0.5 * (ndc_x.min() + ndc_x.max()) * tan_x * dist
        shift_y += 0.5 * (ndc_y.min() + ndc_y.max()) * tan_y * dist
    eye = centre + shift_x * r + shift_y * u - dist * f
    near, far = _depth_range(dist + pz, radius)
    return look_matrix(eye, r, u, f), perspective_matrix(tan_x, tan_y, near, far), False


def camera_matrices(
    camera: Camera, points: np.ndarray, *, width: int | None = None, height: int | None = None
) -> tuple[np.ndarray, np.ndarray, int, int]:
    """View and projection matrices that reproduce what a meshwright ``Camera`` sees.

    OpenCV convention: ``x_c = R x_w + t``, x right, y down, z forward, pixel (0, 0) the
    centre of the top-left pixel. Lens distortion is ignored (the render is the ideal pinhole
    image; undistort photos before comparing). A render size other than the camera's scales
    ``K`` per axis.

    Args:
        camera: the camera.
        points: (n, 3) float64 world points, used only to place the near and far planes.
        width, height: render size in pixels (default: the camera's).

    Returns:
        view (4, 4), projection (4, 4), width, height.
    """
    w = camera.width if width is None else int(width)
    h = camera.height if height is None else int(height)
    sx, sy = w / camera.width, h / camera.height
    fx, fy, s = camera.fx * sx, camera.fy * sy, float(camera.K[0, 1]) * sx
    cx = (camera.cx + 0.5) * sx - 0.5
    cy = (camera.cy + 0.5) * sy - 0.5
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = camera.R, camera.t
    V = np.diag([1.0, -1.0, -1.0, 1.0]) @ M
    z = points @ camera.R[2] + camera.t[2]
    ahead = z[z > 0]
    if ahead.size:
        far = float(ahead.max()) * 1.02 + 1e-9
        near = max(float(ahead.min()) * 0.98, far * 1e-5)
    else:
        near, far = 1e-3, 1.0
    P = np.zeros((4, 4))
    P[0, 0], P[0, 1], P[0, 2] = 2.0 * fx / w, -2.0 * s / w, 1.0 - (2.0 * cx + 1.0) / w
    P[1, 1], P[1, 2] = 2.0 * fy / h, (2.0 * cy + 1.0) / h - 1.0
    P[2, 2] = -(far + near) / (far - near)
    P[2, 3] = -2.0 * far * near / (far - near)
    P[3, 2] = -1.0
    return V, P, w, h
