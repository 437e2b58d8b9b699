"""The three RGB-D folder layouts (Redwood/Open3D, TUM RGB-D, 7-Scenes): file pairing, TUM's
time association, the poses a folder holds or a user gives.

Used by :mod:`meshwright.io.rgbd_folder` (see its docstring for the layouts); split out of it
to keep each module about one thing. Hand-written: no library reads these layouts.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from meshwright.core import progress
from meshwright.core.errors import FormatError, ValidationError
from meshwright.core.frames import Trajectory
from meshwright.core.transform import RigidTransform
from meshwright.io._textlines import read_text, split_lines, tokenize
from meshwright.io.depth import _images, _pairs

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
_COLOR_DIRS = ("color", "rgb", "image")
LAYOUT_HELP = (
    "Redwood/Open3D: depth/ (16-bit PNG) and color/ folders, optional rgbd.match, "
    "camera*.json, trajectory.log; TUM RGB-D: rgb.txt and depth.txt ('timestamp filename' "
    "lines), optional groundtruth.txt; 7-Scenes: frame-NNNNNN.depth.png with "
    "frame-NNNNNN.color.png|jpg, optional frame-NNNNNN.pose.txt and camera-intrinsics.txt"
)


# ----------------------------------------------------------------------------- folder scan


@dataclass
class Scan:
    depth: list[Path]
    color: list[Path | None]
    names: list[str]
    timestamps: np.ndarray | None = None
    intrinsics: Path | None = None
    poses: Trajectory | None = None  # frame_ids index the scanned frames
    notes: list[str] = field(default_factory=list)


def warn_note(scan: Scan, text: str) -> None:
    scan.notes.append(text)
    progress.warn(text)


def detect_layout(root: Path) -> str | None:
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


def _scan_redwood(root: Path, read_poses: bool) -> Scan:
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
        scan = Scan([d for _, d in pairs], [c for c, _ in pairs], [d.stem for _, d in pairs])
    else:
        depths = _images(root / "depth")
        colors: dict[str, Path] = {}
        for name in _COLOR_DIRS:
            colors = _images(root / name)
            if colors:
                break
        names, color_paths, notes = _pair_by_stem(root, depths, colors, str(root))
        scan = Scan([depths[s] for s in names], color_paths, names)
        for n in notes:
            warn_note(scan, n)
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


def _scan_7scenes(root: Path, read_poses: bool) -> Scan:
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
    scan = Scan([depths[s] for s in names], color_paths, names)
    for n in notes:
        warn_note(scan, n)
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


def _scan_tum(root: Path, read_poses: bool) -> Scan:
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
        scan = Scan(
            [d_files[i] for i in ids],
            [c_files[j] for _, j in pairs],
            [d_files[i].stem for i in ids],
            d_stamps[ids],
        )
        if len(pairs) < len(d_files) or len(pairs) < len(c_files):
            warn_note(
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
        scan = Scan(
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


def _by_time(tr: Trajectory, scan: Scan, path: Path) -> Trajectory:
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
        warn_note(scan, f"{path}: {n - len(at)} of {n} frames have no pose at their time")
    return at


SCANNERS = {"redwood": _scan_redwood, "tum": _scan_tum, "7scenes": _scan_7scenes}


def no_layout_error(root: Path, entries: list[Path]) -> FormatError:
    inside = [e for e in entries if e.is_dir() and detect_layout(e) is not None]
    hint = ""
    if inside:
        found = detect_layout(inside[0])
        hint = f"; the subfolder {inside[0].name}/ is in the {found} layout: pass it"
    shown = ", ".join(sorted(e.name + ("/" if e.is_dir() else "") for e in entries)[:6])
    more = f" (and {len(entries) - 6} more)" if len(entries) > 6 else ""
    return FormatError(
        f"holds no RGB-D frames in a layout meshwright knows (it holds {shown}{more}). "
        f"Expected one of the three layouts: {LAYOUT_HELP}{hint}",
        path=root,
    )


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


def given_poses(poses: Any, scan: Scan, first: int, stop: int) -> Trajectory:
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


def select_poses(tr: Trajectory | None, first: int, stop: int) -> Trajectory | None:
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
