"""RGB-D frames from a folder, its layout detected: Redwood/Open3D, TUM RGB-D or 7-Scenes.

:func:`open_rgbd_folder` looks at a folder once (file names, the first frame, the pose and
intrinsics files) and returns an :class:`RGBDSource`: the paired file lists, the depth camera,
the depth scale and the poses found. Frames are decoded one at a time by
:meth:`RGBDSource.read`, so a sequence of any length never sits in memory.

Layouts (detected in this order):

- **TUM RGB-D**: ``rgb.txt`` and ``depth.txt`` (``timestamp filename`` lines, ``#``
  comments). Colour and depth are associated by time as TUM's ``associate.py`` does: every
  pair closer than 0.02 s is a candidate, the closest pairs are taken first, each image at
  most once. ``groundtruth.txt`` (TUM trajectory) gives a pose to every frame whose depth
  timestamp it brackets (translation interpolated linearly, rotation by slerp, gap at most
  0.1 s) or has a pose within 0.02 s of; other frames get none (``poses.frame_ids`` says which
  frames have one). Depth scale 5000. Without intrinsics the ROS defaults TUM recommends for
  its registered depth (525, 525, 319.5, 239.5) are used, with a warning.
- **7-Scenes**: ``NAME.depth.png`` beside ``NAME.color.png|jpg`` and optional
  ``NAME.pose.txt`` (camera-to-world 4x4, whose rotation is orthonormalised: the data set's
  KinectFusion poses are off by ~2e-4); ``camera-intrinsics.txt`` (3x3) beside them or
  in the parent folder. Depth scale 1000.
- **Redwood / Open3D**: ``depth/`` and ``color/`` (or ``rgb/``, ``image/``) folders, paired
  by ``rgbd.match`` (``depth/X color/Y`` lines) or by file stem; intrinsics from an Open3D
  ``PinholeCameraIntrinsic`` JSON (``camera*.json``, ``*intrinsic*.json``); poses from
  ``trajectory.log`` (Redwood, pose k = pair k). Depth scale 1000.

Depth values 0 and 65535 mean "no measurement" and read as 0. Depth and colour images of a
frame must be the same size unless a colour camera is given (``color_camera=``, or the second
camera of a meshwright cameras file given as intrinsics): the colour is then re-projected into
the depth image through that camera (:func:`register_color`).

Hand-written: no library reads the three layouts into one lazy source; OpenCV decodes the
images (:mod:`meshwright.io.depth`), the trajectory readers of :mod:`meshwright.io.trajectory`
read the pose files.
"""

from __future__ import annotations

import os
import re
import struct
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from meshwright.core.camera import Camera
from meshwright.core.checks import check_positive
from meshwright.core.errors import FormatError, ValidationError
from meshwright.core.frames import RGBDFrame, Trajectory
from meshwright.core.transform import RigidTransform
from meshwright.io._rgbd_layouts import (
    DEFAULT_DEPTH_SCALE,
    LAYOUT_HELP,
    SCANNERS,
    SEVEN_SCENES_RIGID_TOL,
    TUM_CALIBRATED,
    TUM_DEFAULT_INTRINSICS,
    TUM_MAX_DIFFERENCE,
    TUM_MAX_GAP,
    associate,
    detect_layout,
    given_poses,
    no_layout_error,
    poses_at_times,
    select_poses,
    warn_note,
)
from meshwright.io._textlines import read_text
from meshwright.io.depth import (
    _decode,
    read_color_image,
    read_depth_image,
    read_open3d_intrinsic,
)

__all__ = [
    "DEFAULT_DEPTH_SCALE",
    "LAYOUTS",
    "SEVEN_SCENES_RIGID_TOL",
    "TUM_CALIBRATED",
    "TUM_DEFAULT_INTRINSICS",
    "TUM_MAX_DIFFERENCE",
    "TUM_MAX_GAP",
    "RGBDSource",
    "associate",
    "check_depth_scale",
    "open_rgbd_folder",
    "parse_intrinsics",
    "poses_at_times",
    "register_color",
]

LAYOUTS = ("redwood", "tum", "7scenes")
#: plausible median depth of a scene, metres (check_depth_scale).
PLAUSIBLE_DEPTH = (0.2, 15.0)
_SCALE_CANDIDATES = (1.0, 10.0, 100.0, 1000.0, 5000.0, 10000.0, 100000.0)
_NUMBERS = re.compile(r"[\s,;\[\]()]+")
_INTRINSICS_HELP = (
    "pass --intrinsics fx,fy,cx,cy (pixels) or a camera file (Open3D "
    "PinholeCameraIntrinsic JSON, meshwright cameras JSON, or a 3x3 matrix text file)"
)


# ----------------------------------------------------------------------------- the source


@dataclass(frozen=True, eq=False)
class RGBDSource:
    """The frames of an RGB-D folder, read one at a time.

    Attributes:
        layout: ``"redwood"``, ``"tum"`` or ``"7scenes"``.
        root: the folder.
        depth_paths: the depth image of each frame.
        color_paths: the colour image of each frame, or None (depth-only frames).
        names: frame names (file stems without ``.depth``: ``"frame-000400"``).
        timestamps: (n,) float64 seconds (TUM, the depth image's stamp), else None.
        camera: the depth camera's intrinsics (identity pose); its size is the depth images'.
        depth_scale: stored depth units per metre (1000 = millimetres, TUM 5000).
        poses: camera-to-world poses found in the folder (or given), else None.
            ``poses.frame_ids`` are frame indices of this source (0 = its first frame); every
            frame has one except in TUM folders, whose ground truth may not cover them all.
        color_camera: the colour camera (intrinsics, and pose relative to the depth camera:
            ``x_color = R x_depth + t``) when it differs from the depth camera, else None.
        notes: what the reader decided that a user should know (already issued as
            warnings): unpaired images, default intrinsics, frames without a pose.
    """

    layout: str
    root: Path
    depth_paths: tuple[Path, ...]
    color_paths: tuple[Path | None, ...]
    names: tuple[str, ...]
    timestamps: np.ndarray | None
    camera: Camera
    depth_scale: float
    poses: Trajectory | None
    color_camera: Camera | None = None
    notes: tuple[str, ...] = field(default=())

    def __len__(self) -> int:
        return len(self.depth_paths)

    @property
    def width(self) -> int:
        return self.camera.width

    @property
    def height(self) -> int:
        return self.camera.height

    @property
    def has_color(self) -> bool:
        """Whether the frames have colour images."""
        return any(p is not None for p in self.color_paths)

    def _index(self, i: int) -> int:
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)):
            raise ValidationError(f"frame index must be an integer, got {i!r}")
        if not 0 <= int(i) < len(self):
            raise ValidationError(f"frame index {i} is outside 0..{len(self) - 1}")
        return int(i)

    def read_depth(self, i: int) -> np.ndarray:
        """Depth of frame ``i``: (h, w) float32 metres, 0 where there is no measurement.

        Raises:
            FormatError: an unreadable image, or one of another size than the camera.
        """
        path = self.depth_paths[self._index(i)]
        raw = _decode(path)
        if raw.dtype != np.uint16 or raw.ndim != 2:  # the depth reader says what is wrong
            raw = np.rint(read_depth_image(path, depth_scale=1.0)).astype(np.uint16)
        if raw.shape != (self.height, self.width):
            raise FormatError(
                f"depth image is {raw.shape[1]}x{raw.shape[0]} but the depth camera and "
                f"the other depth images are {self.width}x{self.height}: every frame of a "
                "sequence must have the same size (remove or resize this frame)",
                path=path,
            )
        out = np.multiply(raw, np.float32(1.0 / self.depth_scale), dtype=np.float32)
        out[raw == 65535] = 0.0
        return out

    def read_color(self, i: int) -> np.ndarray | None:
        """The colour image of frame ``i`` as stored ((h, w, 3) uint8 RGB), or None."""
        path = self.color_paths[self._index(i)]
        return None if path is None else read_color_image(path)

    def read(self, i: int) -> tuple[np.ndarray, np.ndarray | None]:
        """Decode frame ``i``.

        Returns:
            depth (h, w) float32 metres (0 = invalid; an all-zero frame is returned as it is,
            see :meth:`is_empty`) and colour (h, w, 3) uint8 RGB registered to the depth image
            (re-projected through ``color_camera`` when there is one; black where the colour
            camera does not see the depth pixel), or None without colour.

        Raises:
            FormatError: unreadable images, or images of another size than the cameras.
        """
        depth = self.read_depth(i)
        color = self.read_color(i)
        if color is None:
            return depth, None
        path = self.color_paths[i]
        if self.color_camera is None:
            if color.shape[:2] != depth.shape:
                raise FormatError(
                    f"colour image is {color.shape[1]}x{color.shape[0]} but the depth image is "
                    f"{depth.shape[1]}x{depth.shape[0]}: the pair is not registered (give the "
                    "colour camera, or resize the colour images)",
                    path=path,
                )
            return depth, color
        cc = self.color_camera
        if color.shape[:2] != (cc.height, cc.width):
            raise FormatError(
                f"colour image is {color.shape[1]}x{color.shape[0]} but the colour camera is "
                f"{cc.width}x{cc.height}",
                path=path,
            )
        return depth, register_color(color, depth, self.camera, cc)

    def is_empty(self, i: int) -> bool:
        """Whether frame ``i`` has no valid depth pixel at all (decodes its depth only)."""
        return not bool(np.any(self.read_depth(i) > 0))

    def pose(self, i: int) -> np.ndarray | None:
        """Camera-to-world (4, 4) pose of frame ``i`` from ``poses``, or None."""
        k = self._index(i)
        if self.poses is None:
            return None
        hits = np.flatnonzero(np.asarray(self.poses.frame_ids) == k)
        return self.poses.poses[int(hits[0])].as_matrix() if hits.size else None

    def frame(self, i: int) -> RGBDFrame:
        """Frame ``i`` as an :class:`RGBDFrame` (float64 depth, camera posed when known)."""
        depth, color = self.read(i)
        cam = self.camera.replace(name=self.names[i])
        pose = self.pose(i)
        if pose is not None:
            w2c = RigidTransform.from_matrix(pose).inverse()
            cam = cam.replace(R=w2c.R, t=w2c.t)
        stamp = None if self.timestamps is None else float(self.timestamps[i])
        return RGBDFrame(depth.astype(np.float64), color, cam, stamp, self.names[i])

    def __repr__(self) -> str:
        colour = "colour" if self.has_color else "depth only"
        poses = f", {len(self.poses)} poses" if self.poses is not None else ""
        return (
            f"RGBDSource({self.layout}, {str(self.root)!r}, {len(self)} frames "
            f"{self.width}x{self.height}, {colour}, depth scale {self.depth_scale:g}{poses})"
        )


# ----------------------------------------------------------------------------- intrinsics


def _spec_numbers(text: str) -> list[float] | None:
    words = [w for w in _NUMBERS.split(text.strip()) if w]
    try:
        return [float(w) for w in words]
    except ValueError:
        return None


def _text_matrix(path: Path) -> np.ndarray:
    text = read_text(path, what="intrinsics matrix")
    words = [w for line in text.splitlines() for w in _NUMBERS.split(line.split("#")[0]) if w]
    try:
        values = [float(w) for w in words]
    except ValueError:
        raise FormatError(
            "is not an intrinsics file: a text intrinsics file holds the 3x3 matrix "
            "(9 numbers) or fx fy cx cy",
            path=path,
        ) from None
    if len(values) == 4:
        fx, fy, cx, cy = values
        return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    if len(values) != 9:
        raise FormatError(
            f"holds {len(values)} numbers; a text intrinsics file holds the 3x3 matrix "
            "(9 numbers, row by row) or fx fy cx cy",
            path=path,
        )
    return np.asarray(values).reshape(3, 3)


def _camera_from_K(K: np.ndarray, width: int, height: int, what: str, path: Any) -> Camera:
    try:
        return Camera(width, height, K, name=what)
    except ValidationError as exc:
        raise FormatError(f"the intrinsics are not a camera matrix: {exc}", path=path) from None


def _file_cameras(path: Path, width: int, height: int) -> list[Camera]:
    suffix = path.suffix.lower()
    if suffix == ".json":
        from meshwright.io.camera_files import read_camera_json
        from meshwright.io.cameras import load_json

        doc = load_json(path)
        if isinstance(doc, dict) and "intrinsic_matrix" in doc and "extrinsic" not in doc:
            return [read_open3d_intrinsic(path)]
        cams = read_camera_json(path)
    elif suffix in (".yml", ".yaml", ".xml"):
        from meshwright.io.camera_files import read_opencv_cameras

        cams = read_opencv_cameras(path, image_size=(width, height))
    else:
        return [_camera_from_K(_text_matrix(path), width, height, path.stem, path)]
    if not cams:
        raise FormatError("holds no camera", path=path)
    guessed = any("states no image size" in str(w) for w in cams.meta.get("warnings", []))
    if guessed:
        return [c.replace(width=width, height=height) for c in cams]
    return list(cams)


def _check_camera(cam: Camera, width: int, height: int, where: Any) -> Camera:
    if (cam.width, cam.height) != (width, height):
        raise FormatError(
            f"the intrinsics are for {cam.width}x{cam.height} images but the depth images are "
            f"{width}x{height}: give the intrinsics of the depth images",
            path=where,
        )
    if not (-0.5 <= cam.cx <= width - 0.5 and -0.5 <= cam.cy <= height - 0.5):
        raise ValidationError(
            f"{where}: principal point ({cam.cx:g}, {cam.cy:g}) lies outside the "
            f"{width}x{height} depth image: are these intrinsics of another resolution?"
        )
    if np.any(cam.dist):
        raise ValidationError(
            f"{where}: the depth camera has lens distortion {cam.dist.tolist()}; depth images "
            "are expected undistorted (give intrinsics without distortion)"
        )
    return cam.replace(R=np.eye(3), t=np.zeros(3))


def _intrinsics_cameras(
    spec: str | os.PathLike[str] | Camera, width: int, height: int
) -> tuple[Camera, Camera | None]:
    """Depth camera and (for a two-camera file) the colour camera."""
    if isinstance(spec, Camera):
        return _check_camera(spec, width, height, "the intrinsics"), None
    if not isinstance(spec, (str, os.PathLike)):
        raise ValidationError(
            f"intrinsics must be 'fx,fy,cx,cy', a file or a Camera, got {type(spec).__name__}"
        )
    path = Path(spec)
    if not path.is_file():
        values = _spec_numbers(str(spec)) if isinstance(spec, str) else None
        if values is None or len(values) != 4:
            raise ValidationError(
                f"--intrinsics {str(spec)!r} is neither 4 numbers fx,fy,cx,cy nor an existing "
                f"file; {_INTRINSICS_HELP}"
            )
        fx, fy, cx, cy = values
        K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        try:
            cam = Camera(width, height, K, name="intrinsics")
        except ValidationError as exc:
            raise ValidationError(f"--intrinsics {spec!r}: {exc}") from None
        return _check_camera(cam, width, height, "--intrinsics"), None
    cams = _file_cameras(path, width, height)
    depth = _check_camera(cams[0], width, height, path)
    color = None
    if len(cams) > 1:
        # the colour camera's pose relative to the depth camera
        rel = cams[1].pose @ cams[0].pose.inverse()
        color = cams[1].replace(R=rel.R, t=rel.t)
        if _same_camera(depth, color):
            color = None
    return depth, color


def _same_camera(a: Camera, b: Camera) -> bool:
    return (
        (a.width, a.height) == (b.width, b.height)
        and np.allclose(a.K, b.K)
        and not np.any(b.dist)
        and np.allclose(b.R, np.eye(3))
        and np.allclose(b.t, 0.0)
    )


def parse_intrinsics(spec: str | os.PathLike[str] | Camera, *, width: int, height: int) -> Camera:
    """The depth camera of an ``--intrinsics`` value.

    Args:
        spec: ``"fx,fy,cx,cy"`` (pixels; spaces or commas), a Camera, or a file: an Open3D
            ``PinholeCameraIntrinsic`` JSON, a meshwright cameras JSON (its first camera; a
            second one is the colour camera, see :func:`open_rgbd_folder`), any camera JSON
            or OpenCV YAML/XML meshwright reads, or a text file with the 3x3 matrix (7-Scenes'
            ``camera-intrinsics.txt``) or the four numbers.
        width, height: the depth images' size; a file that states no size gets this one.

    Returns:
        Camera of that size at the origin (identity pose).

    Raises:
        ValidationError: a value that is neither 4 numbers nor a file, a principal point
            outside the image, lens distortion.
        FormatError: an unreadable file, or one whose camera has another image size.
    """
    return _intrinsics_cameras(spec, int(width), int(height))[0]


# ----------------------------------------------------------------------------- open


def _png_size(path: Path) -> tuple[int, int] | None:
    try:
        with path.open("rb") as fh:
            head = fh.read(24)
    except OSError:
        return None
    if len(head) < 24 or head[:8] != b"\x89PNG\r\n\x1a\n" or head[12:16] != b"IHDR":
        return None
    w, h = struct.unpack(">II", head[16:24])
    return int(w), int(h)


def _check_sizes(paths: Sequence[Path], width: int, height: int) -> None:
    for p in paths:
        size = _png_size(p)
        if size is not None and size != (width, height):
            raise FormatError(
                f"depth image is {size[0]}x{size[1]} but the others (first: {paths[0].name}) "
                f"are {width}x{height}: every frame of a sequence must have the same size "
                "(remove or resize this frame)",
                path=p,
            )


def _count(value: Any, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValidationError(f"`{name}` must be an integer >= {minimum}, got {value!r}")
    return int(value)


def open_rgbd_folder(
    folder: str | os.PathLike[str],
    *,
    intrinsics: str | os.PathLike[str] | Camera | None = None,
    depth_scale: float | None = None,
    poses: str | os.PathLike[str] | Trajectory | np.ndarray | None = None,
    first: int = 0,
    count: int | None = None,
    color_camera: Camera | None = None,
) -> RGBDSource:
    """Open a folder of RGB-D frames; its layout is detected (see the module docstring).

    Args:
        folder: the sequence folder.
        intrinsics: the depth camera (see :func:`parse_intrinsics`) instead of the folder's
            intrinsics file.
        depth_scale: stored depth units per metre; default the layout's (1000, TUM 5000).
        poses: camera-to-world poses instead of the folder's: a file (Redwood ``.log``, TUM,
            one 4x4 per line, meshwright ``trajectory.txt``), a Trajectory or an (n, 4, 4)
            array, with one pose per frame of the folder or of the selection (TUM files of a
            TUM folder are associated by time).
        first, count: use frames ``first .. first + count - 1`` (in pairing order).
        color_camera: the colour camera, posed relative to the depth camera
            (``x_color = R x_depth + t``), when colour and depth are not registered.

    Returns:
        RGBDSource (nothing decoded beyond the first frame).

    Raises:
        FormatError: not a folder, an empty folder, a folder in no known layout (listing the
            layouts), depth and colour images that do not pair, depth images of different
            sizes, unreadable intrinsics or pose files, poses of another count than frames.
        ValidationError: no intrinsics found or given (naming ``--intrinsics fx,fy,cx,cy``),
            a bad ``first``/``count``/``depth_scale``.
    """
    root = Path(folder)
    if not root.exists():
        raise FormatError("does not exist", path=root)
    if not root.is_dir():
        raise FormatError(
            f"is a file, not a folder of RGB-D frames (expected one of: {LAYOUT_HELP})",
            path=root,
        )
    entries = [e for e in root.iterdir() if not e.name.startswith(".")]
    if not entries:
        raise FormatError(f"is an empty folder; expected RGB-D frames ({LAYOUT_HELP})", path=root)
    layout = detect_layout(root)
    if layout is None:
        raise no_layout_error(root, entries)
    scan = SCANNERS[layout](root, poses is None)
    n_all = len(scan.depth)
    if n_all == 0:
        raise FormatError(f"holds no depth image ({layout} layout)", path=root)
    first = _count(first, "first", 0)
    if first >= n_all:
        raise ValidationError(
            f"`first` is {first} but the folder has {n_all} frames (0..{n_all - 1})"
        )
    stop = n_all if count is None else min(n_all, first + _count(count, "count", 1))
    scale = (
        DEFAULT_DEPTH_SCALE[layout]
        if depth_scale is None
        else check_positive(depth_scale, "depth_scale")
    )
    all_poses = scan.poses if poses is None else given_poses(poses, scan, first, stop)
    depth_paths = scan.depth[first:stop]
    probe = read_depth_image(depth_paths[0], depth_scale=scale)
    height, width = probe.shape
    _check_sizes(depth_paths, width, height)

    if intrinsics is not None:
        camera, file_color = _intrinsics_cameras(intrinsics, width, height)
    elif scan.intrinsics is not None:
        camera, file_color = _intrinsics_cameras(scan.intrinsics, width, height)
    elif layout == "tum":
        fx, fy, cx, cy = TUM_DEFAULT_INTRINSICS
        kinect = next((k for k in TUM_CALIBRATED if k in str(root.resolve()).lower()), None)
        calibrated = (
            f" (TUM's calibrated {kinect} colour camera: --intrinsics "
            f"{','.join(f'{v:g}' for v in TUM_CALIBRATED[kinect])})"
            if kinect
            else ""
        )
        warn_note(
            scan,
            f"{root}: no intrinsics given; using TUM's default {fx:g},{fy:g},{cx:g},{cy:g} for "
            f"its registered depth images{calibrated}; pass --intrinsics fx,fy,cx,cy to set them",
        )
        camera = Camera(
            width, height, np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]]), name="tum-default"
        )
        file_color = None
    else:
        example = " (7-Scenes' Kinect: --intrinsics 585,585,320,240)" if layout == "7scenes" else ""
        raise ValidationError(
            f"{root}: no camera intrinsics found (looked for "
            + ("camera*.json, *intrinsic*.json" if layout == "redwood" else "camera-intrinsics.txt")
            + f"); {_INTRINSICS_HELP}{example}"
        )
    if color_camera is not None:
        if not isinstance(color_camera, Camera):
            raise ValidationError(
                f"`color_camera` must be a Camera, got {type(color_camera).__name__}"
            )
        file_color = None if _same_camera(camera, color_camera) else color_camera
    color_paths = scan.color[first:stop]
    if color_paths and color_paths[0] is not None:
        probe_color = read_color_image(color_paths[0])
        expected = (height, width) if file_color is None else (file_color.height, file_color.width)
        if probe_color.shape[:2] != expected:
            whose = "depth images are" if file_color is None else "colour camera is"
            raise FormatError(
                f"colour image is {probe_color.shape[1]}x{probe_color.shape[0]} but the "
                f"{whose} {expected[1]}x{expected[0]}: colour and depth are not registered "
                "(give the colour camera, or resize the colour images)",
                path=color_paths[0],
            )
    return RGBDSource(
        layout=layout,
        root=root,
        depth_paths=tuple(depth_paths),
        color_paths=tuple(color_paths),
        names=tuple(scan.names[first:stop]),
        timestamps=None if scan.timestamps is None else scan.timestamps[first:stop].copy(),
        camera=camera.replace(name=camera.name or "depth"),
        depth_scale=scale,
        poses=select_poses(all_poses, first, stop),
        color_camera=file_color,
        notes=tuple(scan.notes),
    )


# ----------------------------------------------------------------------------- checks


def _length_text(metres: float) -> str:
    if metres < 0.1:
        return f"{metres * 1000:.3g} mm"
    if metres >= 1000:
        return f"{metres / 1000:.3g} km"
    return f"{metres:.3g} m"


def check_depth_scale(source: RGBDSource, *, samples: int = 5) -> float:
    """Median valid depth (metres) of a few frames spread over the source; refuse a depth
    scale that makes it implausible.

    Frames without any valid pixel are passed over (up to ``4 * samples`` frames are tried).

    Returns:
        the median depth in metres (within 0.2 m .. 15 m).

    Raises:
        ValidationError: the median lies outside 0.2 m .. 15 m (naming the scale that would
            make it plausible), or no sampled frame has any valid depth.
    """
    samples = _count(samples, "samples", 1)
    n = len(source)
    tried = np.unique(np.linspace(0, n - 1, min(n, 4 * samples)).round().astype(int))
    order = np.r_[tried[:: max(1, len(tried) // samples)], tried]
    medians: list[float] = []
    seen: set[int] = set()
    for i in order.tolist():
        if i in seen or len(medians) >= samples:
            continue
        seen.add(i)
        d = source.read_depth(i)
        valid = d[d > 0]
        if valid.size:
            medians.append(float(np.median(valid)))
    if not medians:
        raise ValidationError(
            f"{source.root}: the {len(seen)} depth frames sampled hold no valid depth (all "
            "pixels 0): are these depth images?"
        )
    median = float(np.median(medians))
    lo, hi = PLAUSIBLE_DEPTH
    if lo <= median <= hi:
        return median
    scale = source.depth_scale
    fits = [
        (abs(np.log(median * scale / c / 2.0)), c)
        for c in _SCALE_CANDIDATES
        if lo <= median * scale / c <= hi
    ]
    advice = ""
    if fits:
        best = min(fits)[1]
        advice = (
            f" with {best:g} it would be {_length_text(median * scale / best)}; "
            f"pass --depth-scale {best:g}"
        )
    else:
        advice = " no usual scale makes it plausible; are these depth images?"
    raise ValidationError(
        f"{source.root}: median depth {_length_text(median)} (of {len(medians)} frames) is "
        f"implausible for a depth camera: is the depth scale {scale:g} right?{advice}"
    )


# ----------------------------------------------------------------------------- colour


def register_color(
    color: np.ndarray,
    depth: np.ndarray,
    depth_camera: Camera | np.ndarray,
    color_camera: Camera,
    *,
    return_valid: bool = False,
) -> Any:
    """The colour of each depth pixel, seen through a colour camera that differs from the
    depth camera.

    Every valid depth pixel is back-projected with the depth intrinsics, moved into the colour
    camera (``x_color = R x_depth + t``, ``color_camera``'s pose relative to the depth
    camera), projected (with the colour camera's distortion) and sampled bilinearly
    (``cv2.remap``). Occlusion between the two views is not tested (a small baseline).

    Args:
        color: (hc, wc, 3) uint8 image of the colour camera.
        depth: (h, w) depth in metres, 0 = invalid.
        depth_camera: the depth camera (or its (3, 3) K).
        color_camera: the colour camera, posed relative to the depth camera.
        return_valid: also return the (h, w) bool mask of pixels that got a colour.

    Returns:
        (h, w, 3) uint8 registered to the depth image, black where the depth is invalid or
        the colour camera does not see the point (and the mask if ``return_valid``).
    """
    import cv2

    d = np.asarray(depth)
    if d.ndim != 2:
        raise ValidationError(f"`depth` must be (h, w), got shape {d.shape}")
    c = np.asarray(color)
    if c.ndim != 3 or c.shape[2] != 3 or c.dtype != np.uint8:
        raise ValidationError(f"`color` must be (h, w, 3) uint8, got {c.shape} {c.dtype}")
    if not isinstance(color_camera, Camera):
        raise ValidationError(f"`color_camera` must be a Camera, got {type(color_camera).__name__}")
    if (c.shape[1], c.shape[0]) != (color_camera.width, color_camera.height):
        raise ValidationError(
            f"`color` is {c.shape[1]}x{c.shape[0]} but the colour camera is "
            f"{color_camera.width}x{color_camera.height}"
        )
    h, w = d.shape
    cam = (
        depth_camera
        if isinstance(depth_camera, Camera)
        else Camera(w, h, np.asarray(depth_camera, dtype=np.float64))
    )
    valid = np.isfinite(d) & (d > 0)
    vv, uu = np.nonzero(valid)
    z = d[vv, uu].astype(np.float64)
    xy = cam.replace(R=np.eye(3), t=np.zeros(3)).pixels_to_normalized(
        np.column_stack([uu, vv]).astype(np.float64)
    )
    pts = np.column_stack([xy * z[:, None], z])
    uv, zc = color_camera.project(pts, return_depth=True)
    seen = (zc > 0) & color_camera.in_image(uv)
    map_x = np.full((h, w), -1.0, dtype=np.float32)
    map_y = np.full((h, w), -1.0, dtype=np.float32)
    map_x[vv[seen], uu[seen]] = uv[seen, 0]
    map_y[vv[seen], uu[seen]] = uv[seen, 1]
    out = cv2.remap(
        np.ascontiguousarray(c),
        map_x,
        map_y,
        interpolation=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    )
    mask = np.zeros((h, w), dtype=bool)
    mask[vv[seen], uu[seen]] = True
    out[~mask] = 0
    return (out, mask) if return_valid else out
