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
from scipy.spatial.transform import Rotation, Slerp

from meshwright.core import progress
from meshwright.core.camera import Camera
from meshwright.core.checks import check_positive
from meshwright.core.errors import FormatError, ValidationError
from meshwright.core.frames import RGBDFrame, Trajectory
from meshwright.core.transform import RigidTransform
from meshwright.io._textlines import read_text, split_lines, tokenize
from meshwright.io.depth import (
    _decode,
    _images,
    _pairs,
    read_color_image,
    read_depth_image,
    read_open3d_intrinsic,
)

__all__ = [
    "LAYOUTS",
    "RGBDSource",
    "check_depth_scale",
    "open_rgbd_folder",
    "parse_intrinsics",
    "register_color",
]

LAYOUTS = ("redwood", "tum", "7scenes")
DEFAULT_DEPTH_SCALE = {"redwood": 1000.0, "tum": 5000.0, "7scenes": 1000.0}
#: ROS default intrinsics that TUM recommends for its (registered) depth images.
TUM_DEFAULT_INTRINSICS = (525.0, 525.0, 319.5, 239.5)
#: TUM's calibrated colour-camera intrinsics per Kinect (named in the warning only).
TUM_CALIBRATED = {
    "freiburg1": (517.3, 516.5, 318.6, 255.3),
    "freiburg2": (520.9, 521.0, 325.1, 249.7),
    "freiburg3": (535.4, 539.2, 320.1, 247.6),
}
#: TUM associate.py's default largest time difference of a colour/depth pair, seconds.
TUM_MAX_DIFFERENCE = 0.02
#: largest gap between two ground-truth poses that a frame's pose is interpolated across, s.
TUM_MAX_GAP = 0.1
#: 7-Scenes poses come from KinectFusion and drift from orthonormal by ~2e-4; they are accepted
#: up to this and projected onto the nearest rotation.
SEVEN_SCENES_RIGID_TOL = 5e-3
#: plausible median depth of a scene, metres (check_depth_scale).
PLAUSIBLE_DEPTH = (0.2, 15.0)
_SCALE_CANDIDATES = (1.0, 10.0, 100.0, 1000.0, 5000.0, 10000.0, 100000.0)
_COLOR_DIRS = ("color", "rgb", "image")
_NUMBERS = re.compile(r"[\s,;\[\]()]+")
_LAYOUT_HELP = (
    "Redwood/Open3D: depth/ (16-bit PNG) and color/ folders, optional rgbd.match, "
    "camera*.json, trajectory.log; TUM RGB-D: rgb.txt and depth.txt ('timestamp filename' "
    "lines), optional groundtruth.txt; 7-Scenes: frame-NNNNNN.depth.png with "
    "frame-NNNNNN.color.png|jpg, optional frame-NNNNNN.pose.txt and camera-intrinsics.txt"
)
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


# ----------------------------------------------------------------------------- folder scan


@dataclass
class _Scan:
    depth: list[Path]
    color: list[Path | None]
    names: list[str]
    timestamps: np.ndarray | None = None
    intrinsics: Path | None = None
    poses: Trajectory | None = None  # frame_ids index the scanned frames
    notes: list[str] = field(default_factory=list)


def _note(scan: _Scan, text: str) -> None:
    scan.notes.append(text)
    progress.warn(text)


def _detect(root: Path) -> str | None:
    if (root / "depth.txt").is_file():
        return "tum"
    if any(root.glob("*.depth.png")):
        return "7scenes"
    if _images(root / "depth"):
        return "redwood"
    return None


def _unpaired_text(n_depth: int, n_color: int, n_pairs: int, where: str) -> str:
    parts = []
    if n_depth:
        parts.append(f"{n_depth} depth image{'s' if n_depth != 1 else ''} without a colour image")
    if n_color:
        parts.append(f"{n_color} colour image{'s' if n_color != 1 else ''} without a depth image")
    return f"{where}: {' and '.join(parts)}; using the {n_pairs} pairs"


def _pair_by_stem(
    root: Path, depths: dict[str, Path], colors: dict[str, Path], what: str
) -> tuple[list[str], list[Path | None], list[str]]:
    """Names, colour paths (None when there are no colour images) and notes."""
    if not colors:
        return list(depths), [None] * len(depths), []
    common = [s for s in depths if s in colors]
    if not common:
        if len(depths) == len(colors):
            note = (
                f"{what}: no depth and colour image share a name; paired the {len(depths)} "
                "of each in sorted order"
            )
            return list(depths), list(colors.values()), [note]
        raise FormatError(
            f"no depth image has a colour image of the same name ({len(depths)} depth, "
            f"{len(colors)} colour images, e.g. {next(iter(depths))!r} and "
            f"{next(iter(colors))!r}): depth and colour are paired by file name; rename them "
            "or add an rgbd.match file ('depth/NAME color/NAME' lines)",
            path=root,
        )
    notes = []
    if len(common) < len(depths) or len(common) < len(colors):
        notes.append(
            _unpaired_text(len(depths) - len(common), len(colors) - len(common), len(common), what)
        )
    return common, [colors[s] for s in common], notes


def _scan_redwood(root: Path, read_poses: bool) -> _Scan:
    match = root / "rgbd.match"
    if match.is_file():
        pairs = _pairs(root)
        if not pairs:
            raise FormatError("holds no 'depth/NAME color/NAME' line", path=match)
        for color, depth in pairs:
            for p in (depth, color):
                if p is not None and not p.is_file():
                    raise FormatError(
                        f"names {p.relative_to(root)}, which does not exist (fix or remove "
                        "rgbd.match to pair by file name)",
                        path=match,
                    )
        scan = _Scan([d for _, d in pairs], [c for c, _ in pairs], [d.stem for _, d in pairs])
    else:
        depths = _images(root / "depth")
        colors: dict[str, Path] = {}
        for name in _COLOR_DIRS:
            colors = _images(root / name)
            if colors:
                break
        names, color_paths, notes = _pair_by_stem(root, depths, colors, str(root))
        scan = _Scan([depths[s] for s in names], color_paths, names)
        for n in notes:
            _note(scan, n)
    candidates = sorted(root.glob("camera*.json")) + sorted(root.glob("*intrinsic*.json"))
    scan.intrinsics = candidates[0] if candidates else None
    log = root / "trajectory.log"
    if read_poses and log.is_file():
        from meshwright.io.trajectory import read_redwood_log

        tr = read_redwood_log(log)
        if len(tr) != len(scan.depth):
            raise FormatError(
                f"holds {len(tr)} poses but the folder has {len(scan.depth)} frames: a "
                "trajectory.log needs one pose per frame, in frame order (pass --poses with "
                "the right file to use another)",
                path=log,
            )
        scan.poses = tr.replace(frame_ids=np.arange(len(tr)))
    return scan


def _scan_7scenes(root: Path, read_poses: bool) -> _Scan:
    depths = {p.name[: -len(".depth.png")]: p for p in sorted(root.glob("*.depth.png"))}
    colors = {}
    for stem in depths:
        for suffix in (".color.png", ".color.jpg", ".color.jpeg"):
            if (root / (stem + suffix)).is_file():
                colors[stem] = root / (stem + suffix)
                break
    orphans = {
        p.name.split(".color.")[0]: p
        for p in sorted(root.glob("*.color.*"))
        if p.name.split(".color.")[0] not in depths
    }
    names, color_paths, notes = _pair_by_stem(root, depths, {**colors, **orphans}, str(root))
    scan = _Scan([depths[s] for s in names], color_paths, names)
    for n in notes:
        _note(scan, n)
    for candidate in (root / "camera-intrinsics.txt", root.parent / "camera-intrinsics.txt"):
        if candidate.is_file():
            scan.intrinsics = candidate
            break
    pose_files = [root / f"{s}.pose.txt" for s in names]
    have = [p.is_file() for p in pose_files]
    if read_poses and any(have):
        if not all(have):
            missing = [p.name for p, h in zip(pose_files, have, strict=True) if not h]
            raise FormatError(
                f"{sum(have)} of {len(names)} frames have a .pose.txt, {len(missing)} do not "
                f"(first: {missing[0]}): give every frame a pose, remove the pose files, or "
                "pass --poses",
                path=root,
            )
        from meshwright.io.poses import read_matrix_text
        from meshwright.io.trajectory import matrix_to_pose

        scan.poses = Trajectory(
            [
                matrix_to_pose(
                    read_matrix_text(p), what="pose", path=p, rigid_tol=SEVEN_SCENES_RIGID_TOL
                )
                for p in pose_files
            ]
        )
    return scan


def _read_stamped_list(path: Path) -> tuple[np.ndarray, list[Path]]:
    lines, _ = split_lines(read_text(path, what="TUM file list"), comments=("#",))
    stamps, files = [], []
    for ln in lines:
        tokens = tokenize(ln.text, None)
        try:
            stamp = float(tokens[0])
        except (ValueError, IndexError):
            stamp = float("nan")
        if len(tokens) < 2 or not np.isfinite(stamp):
            raise FormatError(
                f"line {ln.number} must be 'timestamp filename', got {ln.text[:80]!r}", path=path
            )
        target = path.parent / tokens[1]
        if not target.is_file():
            raise FormatError(
                f"line {ln.number} names {tokens[1]}, which does not exist", path=path
            )
        stamps.append(stamp)
        files.append(target)
    if not files:
        raise FormatError("lists no images ('timestamp filename' lines)", path=path)
    return np.asarray(stamps, dtype=np.float64), files


def associate(
    first: np.ndarray, second: np.ndarray, *, max_difference: float = TUM_MAX_DIFFERENCE
) -> list[tuple[int, int]]:
    """Pair two lists of timestamps as TUM's ``associate.py``: closest pairs first.

    Every pair closer than ``max_difference`` seconds is a candidate; candidates are taken
    in order of their time difference, each stamp at most once.

    Returns:
        (index into ``first``, index into ``second``) pairs, sorted by ``first``'s stamp.
    """
    a = np.asarray(first, dtype=np.float64)
    b = np.asarray(second, dtype=np.float64)
    order = np.argsort(b, kind="stable")
    bs = b[order]
    lo = np.searchsorted(bs, a - max_difference, side="left")
    hi = np.searchsorted(bs, a + max_difference, side="right")
    counts = hi - lo
    ia = np.repeat(np.arange(len(a)), counts)
    offsets = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    ib = order[np.repeat(lo, counts) + offsets]
    diff = np.abs(a[ia] - b[ib])
    keep = diff < max_difference
    ia, ib, diff = ia[keep], ib[keep], diff[keep]
    used_a = np.zeros(len(a), dtype=bool)
    used_b = np.zeros(len(b), dtype=bool)
    pairs = []
    for k in np.lexsort((ib, ia, diff)).tolist():
        i, j = int(ia[k]), int(ib[k])
        if not used_a[i] and not used_b[j]:
            used_a[i] = used_b[j] = True
            pairs.append((i, j))
    pairs.sort(key=lambda p: (a[p[0]], p[0]))
    return pairs


def poses_at_times(
    trajectory: Trajectory,
    times: np.ndarray,
    *,
    max_gap: float = TUM_MAX_GAP,
    max_difference: float = TUM_MAX_DIFFERENCE,
) -> Trajectory:
    """Poses of a timestamped trajectory at ``times``: interpolated between the two poses
    around a time (linear translation, slerp rotation) when they are at most ``max_gap``
    apart, else the nearest pose when within ``max_difference``; times with neither get no
    pose.

    Returns:
        Trajectory with ``frame_ids`` = the indices into ``times`` that got a pose and
        ``timestamps`` = those times.
    """
    if trajectory.timestamps is None:
        raise ValidationError("the trajectory has no timestamps to associate frames by time")
    ts = np.asarray(trajectory.timestamps)
    order = np.argsort(ts, kind="stable")
    ts = ts[order]
    M = trajectory.as_matrices()[order]
    t = np.asarray(times, dtype=np.float64)
    right = np.clip(np.searchsorted(ts, t, side="left"), 0, len(ts) - 1)
    left = np.clip(right - 1, 0, len(ts) - 1)
    exact = ts[right] == t
    between = (ts[left] <= t) & (t <= ts[right]) & (ts[right] - ts[left] <= max_gap)
    nearest = np.where(np.abs(ts[left] - t) <= np.abs(ts[right] - t), left, right)
    near_ok = np.abs(ts[nearest] - t) <= max_difference
    ids, poses = [], []
    for k in range(len(t)):
        if exact[k]:
            R, p = M[right[k], :3, :3], M[right[k], :3, 3]
        elif between[k] and left[k] != right[k]:
            i, j = int(left[k]), int(right[k])
            w = (t[k] - ts[i]) / (ts[j] - ts[i])
            slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([M[i, :3, :3], M[j, :3, :3]])))
            R = slerp([w]).as_matrix()[0]
            p = (1 - w) * M[i, :3, 3] + w * M[j, :3, 3]
        elif near_ok[k]:
            R, p = M[nearest[k], :3, :3], M[nearest[k], :3, 3]
        else:
            continue
        ids.append(k)
        poses.append(RigidTransform(R, p))
    return Trajectory(poses, t[ids] if ids else np.zeros(0), np.asarray(ids, dtype=np.int64), {})


def _scan_tum(root: Path, read_poses: bool) -> _Scan:
    d_stamps, d_files = _read_stamped_list(root / "depth.txt")
    rgb = root / "rgb.txt"
    if rgb.is_file():
        c_stamps, c_files = _read_stamped_list(rgb)
        pairs = associate(d_stamps, c_stamps)
        if not pairs:
            raise FormatError(
                f"no depth image of depth.txt ({len(d_files)}, {d_stamps.min():.3f}-"
                f"{d_stamps.max():.3f} s) lies within {TUM_MAX_DIFFERENCE} s of a colour image "
                f"of rgb.txt ({len(c_files)}, {c_stamps.min():.3f}-{c_stamps.max():.3f} s): "
                "colour and depth are associated by time; are these files of the same sequence?",
                path=root,
            )
        ids = [i for i, _ in pairs]
        scan = _Scan(
            [d_files[i] for i in ids],
            [c_files[j] for _, j in pairs],
            [d_files[i].stem for i in ids],
            d_stamps[ids],
        )
        if len(pairs) < len(d_files) or len(pairs) < len(c_files):
            _note(
                scan,
                _unpaired_text(
                    len(d_files) - len(pairs),
                    len(c_files) - len(pairs),
                    len(pairs),
                    f"{root} (associated by time within {TUM_MAX_DIFFERENCE} s)",
                ),
            )
    else:
        order = np.argsort(d_stamps, kind="stable")
        scan = _Scan(
            [d_files[i] for i in order],
            [None] * len(order),
            [d_files[i].stem for i in order],
            d_stamps[order],
        )
    for name in ("camera.json", "intrinsics.json", "camera-intrinsics.txt", "intrinsics.txt"):
        if (root / name).is_file():
            scan.intrinsics = root / name
            break
    gt = root / "groundtruth.txt"
    if read_poses and gt.is_file():
        from meshwright.io.trajectory import read_tum

        assert scan.timestamps is not None
        scan.poses = _by_time(read_tum(gt), scan, gt)
    return scan


def _by_time(tr: Trajectory, scan: _Scan, path: Path) -> Trajectory:
    assert scan.timestamps is not None
    at = poses_at_times(tr, scan.timestamps)
    n = len(scan.depth)
    if not len(at):
        assert tr.timestamps is not None
        raise FormatError(
            f"holds no pose within {TUM_MAX_DIFFERENCE} s of a frame ({len(tr)} poses, "
            f"{tr.timestamps.min():.3f}-{tr.timestamps.max():.3f} s; frames "
            f"{scan.timestamps.min():.3f}-{scan.timestamps.max():.3f} s): is it the trajectory "
            "of this sequence?",
            path=path,
        )
    if len(at) < n:
        _note(scan, f"{path}: {n - len(at)} of {n} frames have no pose at their time")
    return at


_SCANNERS = {"redwood": _scan_redwood, "tum": _scan_tum, "7scenes": _scan_7scenes}


def _no_layout(root: Path, entries: list[Path]) -> FormatError:
    inside = [e for e in entries if e.is_dir() and _detect(e) is not None]
    hint = ""
    if inside:
        hint = f"; the subfolder {inside[0].name}/ is in the {_detect(inside[0])} layout: pass it"
    shown = ", ".join(sorted(e.name + ("/" if e.is_dir() else "") for e in entries)[:6])
    more = f" (and {len(entries) - 6} more)" if len(entries) > 6 else ""
    return FormatError(
        f"holds no RGB-D frames in a layout meshwright knows (it holds {shown}{more}). "
        f"Expected one of the three layouts: {_LAYOUT_HELP}{hint}",
        path=root,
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


# ----------------------------------------------------------------------------- poses


def _read_pose_file(path: Path) -> Trajectory:
    from meshwright.io.trajectory import read_matrix_lines, read_redwood_log, read_tum

    if not path.is_file():
        raise FormatError("does not exist (--poses needs a trajectory file)", path=path)
    if path.suffix.lower() == ".log":
        return read_redwood_log(path)
    lines, _ = split_lines(read_text(path, what="trajectory"), comments=("#",))
    if not lines:
        raise FormatError("holds no poses", path=path)
    fields = len(tokenize(lines[0].text, None))
    if fields == 8:
        return read_tum(path)
    if fields in (12, 16, 17):  # 17: meshwright's trajectory.txt (frame index + 16 numbers)
        tr = read_matrix_lines(path)
        order = np.argsort(np.asarray(tr.frame_ids), kind="stable")
        return Trajectory([tr.poses[int(k)] for k in order], None, None, dict(tr.meta))
    raise FormatError(
        f"line {lines[0].number} holds {fields} fields: a poses file is a Redwood .log, a TUM "
        "trajectory (timestamp tx ty tz qx qy qz qw), one 4x4 camera-to-world matrix per line "
        "(16 numbers, row-major), or meshwright's trajectory.txt (frame index + 16 numbers)",
        path=path,
    )


def _given_poses(poses: Any, scan: _Scan, first: int, stop: int) -> Trajectory:
    """Poses given by the caller, indexed by the scanned frames (all of them)."""
    n_all, n_sel = len(scan.depth), stop - first
    where: Any = "the poses"
    if isinstance(poses, Trajectory):
        tr = poses
    elif isinstance(poses, (str, os.PathLike)):
        where = Path(poses)
        tr = _read_pose_file(where)
    else:
        M = np.asarray(poses, dtype=np.float64)
        if M.ndim != 3 or M.shape[1:] != (4, 4):
            raise ValidationError(
                f"poses must be a file, a Trajectory or an (n, 4, 4) array, got shape {M.shape}"
            )
        tr = Trajectory([RigidTransform.from_matrix(m) for m in M])
    if tr.timestamps is not None and scan.timestamps is not None:  # TUM poses, TUM frames
        return _by_time(tr, scan, where if isinstance(where, Path) else scan.depth[0].parent)
    if len(tr) == n_all:
        return tr.replace(frame_ids=np.arange(n_all), timestamps=None)
    if len(tr) == n_sel:
        return tr.replace(frame_ids=np.arange(first, stop), timestamps=None)
    sel = f" ({n_sel} selected)" if n_sel != n_all else ""
    message = (
        f"holds {len(tr)} poses but the folder has {n_all} frames{sel}: a poses file needs "
        "one camera-to-world pose per frame, in frame order"
        + (" (or TUM timestamps)" if scan.timestamps is not None else "")
    )
    if isinstance(where, Path):
        raise FormatError(message, path=where)
    raise ValidationError(f"{where} {message}")


def _select(tr: Trajectory | None, first: int, stop: int) -> Trajectory | None:
    if tr is None:
        return None
    ids = np.asarray(tr.frame_ids)
    keep = np.flatnonzero((ids >= first) & (ids < stop))
    return Trajectory(
        [tr.poses[int(k)] for k in keep],
        None if tr.timestamps is None else np.asarray(tr.timestamps)[keep],
        ids[keep] - first,
        dict(tr.meta),
    )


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
            f"is a file, not a folder of RGB-D frames (expected one of: {_LAYOUT_HELP})",
            path=root,
        )
    entries = [e for e in root.iterdir() if not e.name.startswith(".")]
    if not entries:
        raise FormatError(f"is an empty folder; expected RGB-D frames ({_LAYOUT_HELP})", path=root)
    layout = _detect(root)
    if layout is None:
        raise _no_layout(root, entries)
    scan = _SCANNERS[layout](root, poses is None)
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
    all_poses = scan.poses if poses is None else _given_poses(poses, scan, first, stop)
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
        _note(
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
        poses=_select(all_poses, first, stop),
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
