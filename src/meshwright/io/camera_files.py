"""Camera files of other tools, read into and written from :class:`~meshwright.core.camera.Camera`.

- **Open3D** JSON: ``PinholeCameraIntrinsic`` (``width``, ``height``, ``intrinsic_matrix``: 9
  numbers, column-major), ``PinholeCameraParameters`` (``intrinsic`` + ``extrinsic``: the 4x4
  world-to-camera matrix, column-major) and ``PinholeCameraTrajectory`` (``parameters``: a list
  of those). Open3D's pinhole camera has no distortion.
- **OpenCV** ``FileStorage`` YAML / XML / JSON (via :mod:`meshwright.io.opencv_storage`):
  single-camera files (``camera_matrix`` / ``cameraMatrix`` / ``K`` with
  ``distortion_coefficients`` / ``distCoeffs`` / ``D``, ``image_width`` / ``image_height`` or
  ``imageSize``, as OpenCV's calibration sample and ROS write them), stereo files (``M1 D1 M2
  D2`` with ``R T``: the second camera relative to the first, which sits at the origin; when
  ``R``/``T`` are missing they are taken from an ``extrinsics`` file beside it, as OpenCV's
  stereo sample writes them) and a ``cameras`` sequence of single-camera maps (written by
  meshwright for other camera sets). A single camera's pose is ``R`` (3x3, or a Rodrigues
  vector, also as ``rvec``/``Rw``) and ``T`` (``tvec``/``Tw``), world to camera.

:func:`read_camera_json` tells the JSON layouts apart by content (meshwright cameras file,
Open3D, OpenCV) so that every ``.json`` camera file reads through one entry in the registry.
A file with no image size gets one guessed from the principal point (``2 cx + 1`` by
``2 cy + 1``), with a note. Writers keep K, distortion, image size, R and t exactly (floats as
their shortest exact text); what a format cannot hold (distortion in Open3D, camera names in
OpenCV stereo files without ``camera_names``) is said in a note.

Hand-written: no library reads these layouts into one camera model.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from meshwright.core import progress
from meshwright.core.atomic import write_text_atomic
from meshwright.core.camera import Camera
from meshwright.core.errors import FormatError, ValidationError
from meshwright.io.cameras import (
    FORMAT_NAME,
    CameraList,
    cameras_from_doc,
    load_json,
    write_cameras,
)
from meshwright.io.opencv_storage import format_storage, parse_storage, read_storage

__all__ = [
    "read_camera_json",
    "read_open3d_cameras",
    "read_opencv_cameras",
    "write_cameras",
    "write_open3d_cameras",
    "write_opencv_cameras",
]

_K_KEYS = ("camera_matrix", "cameraMatrix", "K", "intrinsic_matrix", "intrinsic", "M")
_D_KEYS = ("distortion_coefficients", "distCoeffs", "dist_coeffs", "distortion", "D", "dist")
_STEREO = (
    (("M1", "D1"), ("M2", "D2")),
    (("K1", "D1"), ("K2", "D2")),
    (("cameraMatrix1", "distCoeffs1"), ("cameraMatrix2", "distCoeffs2")),
    (("cameraMatrixL", "distCoeffsL"), ("cameraMatrixR", "distCoeffsR")),
)
_R_KEYS = ("R", "rotation_matrix", "rotation", "rvec", "Rw")
_T_KEYS = ("T", "t", "translation", "tvec", "Tw")
_SIZE_PAIRS = (("image_width", "image_height"), ("width", "height"), ("imageWidth", "imageHeight"))
_SIZE_KEYS = ("imageSize", "image_size", "img_size")
_NAME_KEYS = ("camera_name", "name")
_OPEN3D_VERSION = {"version_major": 1, "version_minor": 0}


# ----------------------------------------------------------------------------- JSON


def read_camera_json(path: str | os.PathLike[str]) -> CameraList:
    """Read any JSON camera file meshwright knows, recognised by its content.

    meshwright cameras files (``{"format": "meshwright.cameras", ...}`` or a list of camera
    objects), Open3D ``PinholeCameraIntrinsic`` / ``PinholeCameraParameters`` /
    ``PinholeCameraTrajectory`` JSON, and OpenCV FileStorage JSON with a camera matrix.

    Raises:
        FormatError: not JSON, or JSON that is none of these (saying what each needs).
    """
    doc = load_json(path)
    if isinstance(doc, list) or (
        isinstance(doc, dict) and ("cameras" in doc or doc.get("format") == FORMAT_NAME)
    ):
        return cameras_from_doc(doc, path)
    if isinstance(doc, dict) and _is_open3d(doc):
        return _open3d_cameras(doc, path)
    if isinstance(doc, dict) and any(
        isinstance(v, dict) and v.get("type_id") == "opencv-matrix" for v in doc.values()
    ):
        text = Path(path).read_bytes().decode("utf-8-sig")
        return _opencv_cameras(parse_storage(text, path=path), path)
    raise FormatError(
        "is JSON but not a camera file meshwright knows: expected a meshwright cameras file "
        '({"format": "meshwright.cameras", "cameras": [...]}), an Open3D camera JSON '
        '("width", "height", "intrinsic_matrix"; or "intrinsic" + "extrinsic") or OpenCV '
        "FileStorage JSON with a camera_matrix",
        path=path,
    )


def _is_open3d(doc: Mapping[str, Any]) -> bool:
    name = doc.get("class_name")
    if isinstance(name, str) and name.startswith("PinholeCamera"):
        return True
    return "intrinsic_matrix" in doc or ("intrinsic" in doc and "extrinsic" in doc)


# ----------------------------------------------------------------------------- Open3D


def read_open3d_cameras(path: str | os.PathLike[str]) -> CameraList:
    """Read an Open3D camera JSON (intrinsic, parameters or trajectory; see module docstring).

    Raises:
        FormatError: not JSON, not one of the three layouts, or a malformed field.
    """
    doc = load_json(path)
    if not isinstance(doc, dict) or not _is_open3d(doc):
        raise FormatError(
            "is not an Open3D camera JSON (expected width, height and intrinsic_matrix; or "
            "intrinsic and extrinsic; or parameters)",
            path=path,
        )
    return _open3d_cameras(doc, path)


def _open3d_cameras(doc: Mapping[str, Any], path: str | os.PathLike[str]) -> CameraList:
    name = Path(path).name.split(".")[0]
    if doc.get("class_name") == "PinholeCameraTrajectory" or (
        "parameters" in doc and "intrinsic_matrix" not in doc
    ):
        entries = doc.get("parameters")
        if not isinstance(entries, list):
            raise FormatError("Open3D camera trajectory: `parameters` must be a list", path=path)
        cameras = [
            _open3d_parameters(e, f"{name}_{i}", f"parameters[{i}]", path)
            for i, e in enumerate(entries)
        ]
        layout = "open3d.PinholeCameraTrajectory"
    elif "extrinsic" in doc:
        cameras = [_open3d_parameters(doc, name, "camera", path)]
        layout = "open3d.PinholeCameraParameters"
    else:
        cameras = [_open3d_intrinsic(doc, name, np.eye(4), "camera", path)]
        layout = "open3d.PinholeCameraIntrinsic"
    return CameraList(cameras, {"unit": None, "format": layout})


def _open3d_parameters(entry: Any, name: str, label: str, path: Any) -> Camera:
    if not isinstance(entry, dict) or not isinstance(entry.get("intrinsic"), dict):
        raise FormatError(f"Open3D {label}: needs an `intrinsic` object", path=path)
    try:
        m = np.asarray(entry.get("extrinsic"), dtype=np.float64)
    except (TypeError, ValueError):
        m = np.zeros(0)
    if m.shape != (16,) or not np.isfinite(m).all():
        raise FormatError(
            f"Open3D {label}: `extrinsic` must be 16 finite numbers (4x4, column-major)",
            path=path,
        )
    pose = m.reshape(4, 4).T
    if not np.allclose(pose[3], [0, 0, 0, 1]):
        raise FormatError(
            f"Open3D {label}: `extrinsic` is not a rigid 4x4 matrix (last row {pose[3].tolist()})",
            path=path,
        )
    return _open3d_intrinsic(entry["intrinsic"], name, pose, label, path)


def _open3d_intrinsic(
    d: Mapping[str, Any], name: str, pose: np.ndarray, label: str, path: Any
) -> Camera:
    missing = [k for k in ("width", "height", "intrinsic_matrix") if k not in d]
    if missing:
        raise FormatError(f"Open3D {label}: lacks {', '.join(missing)}", path=path)
    try:
        m = np.asarray(d["intrinsic_matrix"], dtype=np.float64)
    except (TypeError, ValueError):
        m = np.zeros(0)
    if m.shape != (9,):
        raise FormatError(
            f"Open3D {label}: `intrinsic_matrix` must hold 9 numbers (column-major 3x3)",
            path=path,
        )
    try:
        return Camera(d["width"], d["height"], m.reshape(3, 3).T, R=pose[:3, :3], t=pose[:3, 3],
                      name=name)  # fmt: skip
    except (ValidationError, TypeError, ValueError, OverflowError) as exc:
        raise FormatError(f"Open3D {label}: {exc}", path=path) from None


def _open3d_intrinsic_doc(cam: Camera) -> dict[str, Any]:
    return {
        "width": cam.width,
        "height": cam.height,
        "intrinsic_matrix": cam.K.T.ravel().tolist(),
    }


def _open3d_parameters_doc(cam: Camera) -> dict[str, Any]:
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = cam.R, cam.t
    return {
        "class_name": "PinholeCameraParameters",
        "extrinsic": pose.T.ravel().tolist(),
        "intrinsic": _open3d_intrinsic_doc(cam),
        **_OPEN3D_VERSION,
    }


def _at_origin(cam: Camera) -> bool:
    return bool(np.array_equal(cam.R, np.eye(3)) and not np.any(cam.t))


def write_open3d_cameras(cameras: Camera | Sequence[Camera], path: str | os.PathLike[str]) -> None:
    """Write cameras as Open3D JSON, atomically: one camera at the origin as a
    ``PinholeCameraIntrinsic``, one posed camera as ``PinholeCameraParameters``, several as a
    ``PinholeCameraTrajectory`` (what ``open3d.io.read_pinhole_camera_*`` read).

    Open3D's pinhole camera has no distortion: non-zero coefficients are dropped with a note.

    Raises:
        ValidationError: no cameras, or an item that is not a Camera.
    """
    items = _camera_items(cameras)
    distorted = [c.name or str(i) for i, c in enumerate(items) if np.any(c.dist)]
    if distorted:
        progress.note(
            f"{Path(path).name}: Open3D cameras have no lens distortion: the distortion of "
            f"{len(distorted)} camera{'s' if len(distorted) > 1 else ''} was dropped (keep it "
            "in a meshwright cameras .json or an OpenCV .yml)"
        )
    if len(items) == 1 and _at_origin(items[0]):
        doc: dict[str, Any] = _open3d_intrinsic_doc(items[0])
    elif len(items) == 1:
        doc = _open3d_parameters_doc(items[0])
    else:
        doc = {
            "class_name": "PinholeCameraTrajectory",
            "parameters": [_open3d_parameters_doc(c) for c in items],
            **_OPEN3D_VERSION,
        }
    write_text_atomic(path, json.dumps(doc, indent=1, allow_nan=False) + "\n")


def _camera_items(cameras: Camera | Sequence[Camera]) -> list[Camera]:
    items = [cameras] if isinstance(cameras, Camera) else list(cameras)
    if not items:
        raise ValidationError("no cameras to write")
    for i, cam in enumerate(items):
        if not isinstance(cam, Camera):
            raise ValidationError(f"`cameras[{i}]` must be a Camera, got {type(cam).__name__}")
    return items


# ----------------------------------------------------------------------------- OpenCV


def read_opencv_cameras(
    path: str | os.PathLike[str], *, image_size: tuple[int, int] | None = None
) -> CameraList:
    """Read the cameras of an OpenCV FileStorage calibration file (YAML, XML or JSON).

    Args:
        path: the ``.yml`` / ``.yaml`` / ``.xml`` / ``.json`` file.
        image_size: (width, height) for files that do not state it; None guesses it from
            the principal point, with a note.

    Returns:
        CameraList: one camera (single-camera file), two (stereo file: the first at the
        origin, the second at R, T) or as many as the ``cameras`` sequence holds.

    Raises:
        FormatError: not a FileStorage file, no camera matrix in it (naming the keys it has),
            a malformed matrix, or a distortion model other than Brown's five coefficients.
    """
    return _opencv_cameras(read_storage(path), path, image_size=image_size)


def _opencv_cameras(
    doc: Mapping[str, Any], path: Any, *, image_size: tuple[int, int] | None = None
) -> CameraList:
    notes: list[str] = []
    unit = doc.get("unit") if isinstance(doc.get("unit"), str) else None
    meta: dict[str, Any] = {"unit": unit}
    if isinstance(doc.get("cameras"), list):
        cameras = []
        for i, entry in enumerate(doc["cameras"]):
            if not isinstance(entry, dict):
                raise FormatError(f"cameras[{i}] is not a map of camera fields", path=path)
            cameras.append(_single(entry, path, f"cameras[{i}]", notes, image_size))
        meta["format"] = "opencv.cameras"
    elif any(a[0] in doc and b[0] in doc for a, b in _STEREO):
        cameras = _stereo(doc, path, notes, image_size)
        meta["format"] = "opencv.stereo"
    elif any(k in doc for k in _K_KEYS):
        cameras = [_single(doc, path, "camera", notes, image_size)]
        meta["format"] = "opencv.camera"
    else:
        keys = ", ".join(list(doc)[:12]) or "none"
        hint = ""
        if "R" in doc and "T" in doc:
            hint = " (stereo extrinsics: read the intrinsics file with M1, D1, M2, D2)"
        raise FormatError(
            f"holds no camera matrix (camera_matrix, cameraMatrix, K or M1/M2); its keys: "
            f"{keys}{hint}",
            path=path,
        )
    if notes:
        meta["warnings"] = notes
    return CameraList(cameras, meta)


def _first(doc: Mapping[str, Any], keys: Sequence[str]) -> tuple[str, Any] | tuple[None, None]:
    for k in keys:
        if k in doc:
            return k, doc[k]
    return None, None


def _array(value: Any, key: str, label: str, path: Any) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise FormatError(f"{label}: `{key}` is not a matrix of numbers", path=path) from None
    if arr.dtype != np.float64 or not np.isfinite(arr).all():
        raise FormatError(f"{label}: `{key}` holds non-finite or non-numeric values", path=path)
    return arr


def _k(value: Any, key: str, label: str, path: Any) -> np.ndarray:
    arr = _array(value, key, label, path)
    if arr.size != 9:
        raise FormatError(
            f"{label}: `{key}` must be a 3x3 matrix, got {arr.size} values", path=path
        )
    return arr.reshape(3, 3)


def _dist(doc: Mapping[str, Any], key: str | None, label: str, path: Any) -> np.ndarray:
    model = doc.get("distortion_model")
    if isinstance(model, str) and model.lower() in ("equidistant", "fisheye", "kannala_brandt"):
        raise FormatError(
            f"{label}: the {model} (fisheye) distortion model is not the Brown model "
            "(k1, k2, p1, p2, k3) meshwright cameras use",
            path=path,
        )
    if key is None:
        return np.zeros(5)
    arr = _array(doc[key], key, label, path).ravel()
    if arr.size > 5 and np.any(arr[5:]):
        raise FormatError(
            f"{label}: `{key}` holds {arr.size} coefficients with non-zero k4.. (the rational "
            "or thin-prism model); meshwright cameras use the Brown model (k1, k2, p1, p2, k3)",
            path=path,
        )
    if arr.size not in (0, 4, 5, 8, 12, 14):
        raise FormatError(f"{label}: `{key}` holds {arr.size} coefficients", path=path)
    return np.concatenate([arr[:5], np.zeros(5 - min(arr.size, 5))])


def _size(
    doc: Mapping[str, Any], K: np.ndarray, label: str, path: Any, notes: list[str],
    given: tuple[int, int] | None,
) -> tuple[int, int]:  # fmt: skip
    for wk, hk in _SIZE_PAIRS:
        if wk in doc and hk in doc:
            return _pixels(doc[wk], wk, label, path), _pixels(doc[hk], hk, label, path)
    key, value = _first(doc, _SIZE_KEYS)
    if key is not None:
        if not isinstance(value, list) or len(value) != 2:
            raise FormatError(f"{label}: `{key}` must be [width, height]", path=path)
        return _pixels(value[0], key, label, path), _pixels(value[1], key, label, path)
    if given is not None:
        return given
    w, h = round(2 * K[0, 2] + 1), round(2 * K[1, 2] + 1)
    if w <= 0 or h <= 0:
        raise FormatError(
            f"{label}: states no image size, and its principal point ({K[0, 2]:g}, "
            f"{K[1, 2]:g}) gives none; add image_width and image_height to the file",
            path=path,
        )
    notes.append(
        f"{label}: the file states no image size; took {w}x{h} from the principal point "
        "(add image_width and image_height to the file to set it)"
    )
    return w, h


def _pixels(value: Any, key: str, label: str, path: Any) -> int:
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or value != int(value)
        or value <= 0
    ):
        raise FormatError(
            f"{label}: `{key}` must be a positive whole number of pixels, got {value!r}", path=path
        )
    return int(value)


def _pose(
    doc: Mapping[str, Any], label: str, path: Any, notes: list[str]
) -> tuple[np.ndarray, np.ndarray]:
    rk, rv = _first(doc, _R_KEYS)
    tk, tv = _first(doc, _T_KEYS)
    R, t = np.eye(3), np.zeros(3)
    if rk is not None:
        r = _array(rv, rk, label, path)
        if r.size == 3:
            from scipy.spatial.transform import Rotation

            R = Rotation.from_rotvec(r.ravel()).as_matrix()
        elif r.size == 9:
            R = r.reshape(3, 3)
        else:
            raise FormatError(
                f"{label}: `{rk}` must be a 3x3 rotation matrix or a Rodrigues vector, got "
                f"{r.size} values",
                path=path,
            )
    if tk is not None:
        t = _array(tv, tk, label, path).ravel()
        if t.size != 3:
            raise FormatError(f"{label}: `{tk}` must hold 3 values, got {t.size}", path=path)
    if (rk is None) != (tk is None):
        notes.append(f"{label}: has {rk or tk} but not its partner; the other part taken as zero")
    return R, t


def _camera(w: int, h: int, K: np.ndarray, dist: np.ndarray, R: np.ndarray, t: np.ndarray,
            name: str, label: str, path: Any) -> Camera:  # fmt: skip
    try:
        return Camera(w, h, K, dist, R, t, name)
    except ValidationError as exc:
        raise FormatError(f"{label}: {exc}", path=path) from None


def _name(doc: Mapping[str, Any]) -> str:
    _, value = _first(doc, _NAME_KEYS)
    return value if isinstance(value, str) else ""


def _single(
    doc: Mapping[str, Any], path: Any, label: str, notes: list[str],
    image_size: tuple[int, int] | None,
) -> Camera:  # fmt: skip
    key, value = _first(doc, _K_KEYS)
    if key is None:
        raise FormatError(f"{label}: holds no camera matrix (camera_matrix, K)", path=path)
    K = _k(value, key, label, path)
    dist = _dist(doc, _first(doc, _D_KEYS)[0], label, path)
    w, h = _size(doc, K, label, path, notes, image_size)
    R, t = _pose(doc, label, path, notes)
    return _camera(w, h, K, dist, R, t, _name(doc), label, path)


def _stereo(
    doc: Mapping[str, Any], path: Any, notes: list[str], image_size: tuple[int, int] | None
) -> list[Camera]:
    (k1, d1), (k2, d2) = next((a, b) for a, b in _STEREO if a[0] in doc and b[0] in doc)
    K1, K2 = _k(doc[k1], k1, "camera 1", path), _k(doc[k2], k2, "camera 2", path)
    D1 = _dist(doc, d1 if d1 in doc else None, "camera 1", path)
    D2 = _dist(doc, d2 if d2 in doc else None, "camera 2", path)
    w, h = _size(doc, K1, "stereo pair", path, notes, image_size)
    relative: Mapping[str, Any] = doc
    if "R" not in doc or "T" not in doc:
        relative = _extrinsics_beside(path, notes)
    R, t = _pose({k: relative[k] for k in ("R", "T") if k in relative}, "camera 2", path, notes)
    names = doc.get("camera_names")
    n1, n2 = names if isinstance(names, list) and len(names) == 2 else ("", "")
    return [
        _camera(w, h, K1, D1, np.eye(3), np.zeros(3), str(n1), "camera 1", path),
        _camera(w, h, K2, D2, R, t, str(n2), "camera 2", path),
    ]


def _extrinsics_beside(path: Any, notes: list[str]) -> Mapping[str, Any]:
    """R and T of a stereo pair from ``extrinsics.yml`` (OpenCV's stereo sample writes the
    intrinsics and the extrinsics to two files) beside ``path``."""
    if path is None:
        return {}
    p = Path(path)
    for name in (
        p.name.replace("intrinsics", "extrinsics"),
        "extrinsics" + p.suffix,
        "extrinsics.yml",
        "extrinsics.xml",
    ):
        candidate = p.with_name(name)
        if candidate != p and candidate.is_file():
            found = read_storage(candidate)
            if "R" in found and "T" in found:
                notes.append(f"stereo pair: R and T read from {candidate.name} beside the file")
                return found
    notes.append(
        "stereo pair: no R and T (in the file or an extrinsics file beside it); the second "
        "camera is put at the origin"
    )
    return {}


def _single_doc(cam: Camera, *, pose: bool) -> dict[str, Any]:
    doc: dict[str, Any] = {}
    if cam.name:
        doc["camera_name"] = cam.name
    doc.update(
        image_width=cam.width,
        image_height=cam.height,
        camera_matrix=cam.K,
        distortion_coefficients=cam.dist.reshape(5, 1),
    )
    if pose:
        doc.update(R=cam.R, T=cam.t.reshape(3, 1))
    return doc


def write_opencv_cameras(
    cameras: Camera | Sequence[Camera], path: str | os.PathLike[str], *, unit: str | None = None
) -> None:
    """Write cameras as an OpenCV FileStorage file (``.xml``: XML, else YAML), atomically.

    Layouts: one camera as OpenCV's calibration sample writes it (``image_width``,
    ``image_height``, ``camera_matrix``, ``distortion_coefficients``, plus ``R``, ``T`` when it
    is not at the origin); two cameras of one size, the first at the origin, as a stereo file
    (``M1 D1 M2 D2 R T``, names in ``camera_names``); anything else as a ``cameras``
    sequence of single-camera maps. ``unit`` (or a CameraList's unit) is written as ``unit``.

    Raises:
        ValidationError: no cameras, or an item that is not a Camera.
    """
    items = _camera_items(cameras)
    if unit is None:
        unit = getattr(cameras, "unit", None)
    a = items[0]
    if len(items) == 1:
        doc = _single_doc(a, pose=not _at_origin(a))
    elif (
        len(items) == 2
        and _at_origin(a)
        and (a.width, a.height) == (items[1].width, items[1].height)
    ):
        b = items[1]
        doc = {"image_width": a.width, "image_height": a.height, "M1": a.K,
               "D1": a.dist.reshape(5, 1), "M2": b.K, "D2": b.dist.reshape(5, 1), "R": b.R,
               "T": b.t.reshape(3, 1)}  # fmt: skip
        if a.name or b.name:
            doc["camera_names"] = [a.name, b.name]
    else:
        doc = {"cameras": [_single_doc(c, pose=True) for c in items]}
    if unit:
        doc["unit"] = unit
    kind = "xml" if Path(path).suffix.lower() == ".xml" else "yaml"
    write_text_atomic(path, format_storage(doc, kind))
