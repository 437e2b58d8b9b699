"""meshwright's cameras file (JSON)::

    {"format": "meshwright.cameras", "version": 1, "unit": "m" or null,
     "cameras": [Camera.to_dict(), ...]}

Each camera is ``Camera.to_dict()``: name, width, height, K (3x3 px), distortion
(``{"k1", "k2", "p1", "p2", "k3"}`` or a list of up to 5), R (3x3 world-to-camera), t (3,)
in ``unit``. A bare JSON list of camera dicts is read too. Floats are written by ``json``
with Python's shortest round-trip repr, so a round trip is exact.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from meshwright.core.atomic import write_text_atomic
from meshwright.core.camera import Camera
from meshwright.core.errors import FormatError, ValidationError

FORMAT_NAME = "meshwright.cameras"
FORMAT_VERSION = 1


class CameraList(list[Camera]):
    """The cameras a file holds (a ``list``), with what the reader noted in ``meta``.

    ``meta["warnings"]`` lists notes for the user (a guessed image size, a dropped field);
    ``meta["unit"]`` is the length unit of the translations, or None; ``meta["format"]`` names
    the file's layout.
    """

    def __init__(self, cameras: Any = (), meta: dict[str, Any] | None = None) -> None:
        super().__init__(cameras)
        self.meta: dict[str, Any] = dict(meta or {})

    @property
    def unit(self) -> str | None:
        """The length unit of the camera translations, or None when the file gives none."""
        unit = self.meta.get("unit")
        return unit if isinstance(unit, str) else None

    def replace(self, *, unit: str | None) -> CameraList:
        """A copy labelled with ``unit`` (the CLI's ``--unit`` for a file that states none)."""
        return CameraList(self, {**self.meta, "unit": unit})


def load_json(path: str | os.PathLike[str]) -> Any:
    try:
        text = Path(path).read_bytes().decode("utf-8-sig")
    except OSError as exc:
        raise FormatError(f"cannot read the file: {exc.strerror or exc}", path=path) from None
    except UnicodeDecodeError as exc:
        raise FormatError(
            f"is not UTF-8 text (byte {exc.start}); expected JSON", path=path
        ) from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise FormatError(
            f"is not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}", path=path
        ) from None
    except RecursionError:
        raise FormatError("is not a cameras file: JSON nested too deeply", path=path) from None


def read_cameras_and_unit(path: str | os.PathLike[str]) -> tuple[list[Camera], str | None]:
    """Read a cameras file; returns the cameras and the file's length unit (or None).

    Raises:
        FormatError: unreadable or invalid JSON, a wrong ``format``/``version``, or a camera
            with a missing field or a wrong shape (naming the camera's index and field).
    """
    cameras = cameras_from_doc(load_json(path), path)
    return list(cameras), cameras.unit


def cameras_from_doc(doc: Any, path: str | os.PathLike[str]) -> CameraList:
    """The cameras of a parsed meshwright cameras document (see :func:`read_cameras`)."""
    unit: str | None = None
    if isinstance(doc, dict):
        fmt = doc.get("format")
        if fmt is not None and fmt != FORMAT_NAME:
            raise FormatError(f"`format` is {fmt!r}, expected {FORMAT_NAME!r}", path=path)
        version = doc.get("version", FORMAT_VERSION)
        if version != FORMAT_VERSION:
            raise FormatError(
                f"is cameras file version {version!r}; this meshwright reads version "
                f"{FORMAT_VERSION}",
                path=path,
            )
        if "cameras" not in doc:
            raise FormatError("lacks the field `cameras` (a list of camera objects)", path=path)
        raw_unit = doc.get("unit")
        if raw_unit is not None and not isinstance(raw_unit, str):
            raise FormatError(f"`unit` must be a string or null, got {raw_unit!r}", path=path)
        unit = raw_unit
        entries = doc["cameras"]
    else:
        entries = doc
    if not isinstance(entries, list):
        raise FormatError(
            f"`cameras` must be a list of camera objects, got {type(entries).__name__}",
            path=path,
        )
    cameras = []
    for i, entry in enumerate(entries):
        label = f"camera {i}" + (
            f" ({entry['name']!r})" if isinstance(entry, dict) and "name" in entry else ""
        )
        if not isinstance(entry, dict):
            raise FormatError(
                f"{label} must be a JSON object, got {type(entry).__name__}", path=path
            )
        try:
            cameras.append(Camera.from_dict(entry))
        except ValidationError as exc:
            raise FormatError(f"{label}: {exc}", path=path) from None
        except (TypeError, ValueError, OverflowError) as exc:
            raise FormatError(f"{label}: malformed field: {exc}", path=path) from None
    return CameraList(cameras, {"unit": unit, "format": FORMAT_NAME})


def read_cameras(path: str | os.PathLike[str]) -> CameraList:
    """Read a meshwright cameras file (or a bare JSON list of camera dicts).

    Returns:
        CameraList (a list of Camera in file order; ``.unit`` is the file's length unit).

    Raises:
        FormatError: as :func:`read_cameras_and_unit`.
    """
    return cameras_from_doc(load_json(path), path)


def write_cameras(
    cameras: Camera | Sequence[Camera], path: str | os.PathLike[str], *, unit: str | None = None
) -> None:
    """Write cameras (one Camera or a sequence) as a meshwright cameras file, atomically.

    Args:
        cameras: the cameras.
        path: target ``.json``.
        unit: length unit of the translations (``"m"``, ``"mm"``); None takes the unit of a
            :class:`CameraList` (None if it has none).
    """
    if unit is None:
        unit = getattr(cameras, "unit", None)
    if not isinstance(cameras, Camera | Sequence):
        raise ValidationError(f"`cameras` must be Cameras, got {type(cameras).__name__}")
    items = [cameras] if isinstance(cameras, Camera) else list(cameras)
    for i, cam in enumerate(items):
        if not isinstance(cam, Camera):
            raise ValidationError(f"`cameras[{i}]` must be a Camera, got {type(cam).__name__}")
    if unit is not None and not isinstance(unit, str):
        raise ValidationError(f"`unit` must be a string or None, got {unit!r}")
    doc = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "unit": unit,
        "cameras": [c.to_dict() for c in items],
    }
    write_text_atomic(path, json.dumps(doc, indent=1, allow_nan=False) + "\n")
