"""Pose files of registration: ``poses.json`` and 4x4 matrix text files.

``poses.json`` (written by ``meshwright register``)::

    {"direction": "scan -> reference (p_ref = T @ p_scan)",
     "reference": "bun000.ply", "unit": "m",
     "poses": {"bun000.ply": [[1, 0, 0, 0], ...], "bun045.ply": [[...], ...]}}

Each matrix takes the points of the scan it is named after into the reference scan's frame.
Older files hold the bare mapping ``{name: 4x4}`` (same direction); :func:`read_poses`
reads both.

Matrix text (``OUT.matrix.txt`` of ``meshwright cloud icp``, or any 4x4 a user has): 16
numbers, or 12 (the top three rows, ``[R | t]``), separated by spaces, commas, semicolons,
brackets or line breaks; ``#`` starts a comment. Whether the matrix is a rigid motion or a
similarity is checked by :func:`meshwright.cloud.transforms.motion_from_matrix`.

Hand-written: two tiny formats (json and numpy do the parsing).
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from meshwright.core.atomic import write_text_atomic
from meshwright.core.errors import FormatError

DIRECTION = "scan -> reference (p_ref = T @ p_scan)"
_SEPARATORS = re.compile(r"[\s,;\[\]()]+")


@dataclass(frozen=True)
class Poses:
    """The content of a ``poses.json``.

    Attributes:
        poses: name -> (4, 4) float64 matrix taking that scan into the reference frame.
        reference: name of the reference scan (None in old files that do not say).
        unit: length unit of the translations (None when unstated).
        direction: the direction text of the file (old files: the documented default).
    """

    poses: dict[str, np.ndarray] = field(default_factory=dict)
    reference: str | None = None
    unit: str | None = None
    direction: str = DIRECTION


def poses_document(
    poses: dict[str, np.ndarray], *, reference: str, unit: str | None
) -> dict[str, Any]:
    """The JSON object of a ``poses.json`` (see the module docstring)."""
    return {
        "direction": DIRECTION,
        "reference": reference,
        "unit": unit,
        "poses": {name: np.asarray(M, dtype=np.float64).tolist() for name, M in poses.items()},
    }


def write_poses(
    path: str | os.PathLike[str],
    poses: dict[str, np.ndarray],
    *,
    reference: str,
    unit: str | None,
) -> None:
    """Write ``poses.json`` atomically."""
    doc = poses_document(poses, reference=reference, unit=unit)
    write_text_atomic(path, json.dumps(doc, indent=2) + "\n")


def _matrix(value: Any, name: str, path: Path) -> np.ndarray:
    try:
        M = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        M = np.zeros(0)
    if M.shape != (4, 4) or not np.all(np.isfinite(M)):
        raise FormatError(f"pose {name!r} is not a 4x4 matrix of finite numbers", path=path)
    return M


def read_poses(path: str | os.PathLike[str]) -> Poses:
    """Read a ``poses.json``: the current format or the old bare ``{name: 4x4}`` mapping.

    Raises:
        FormatError: not JSON, or not one of the two layouts, or a pose that is not a 4x4
            matrix of finite numbers.
    """
    p = Path(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise FormatError(f"cannot read: {exc.strerror or exc}", path=p) from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FormatError(f"not a poses JSON file ({exc})", path=p) from None
    if not isinstance(doc, dict):
        raise FormatError("not a poses file: expected a JSON object", path=p)
    if "poses" in doc and isinstance(doc["poses"], dict):
        raw, reference = doc["poses"], doc.get("reference")
        unit, direction = doc.get("unit"), str(doc.get("direction") or DIRECTION)
    else:
        raw, reference, unit, direction = doc, None, None, DIRECTION
    if not raw:
        raise FormatError("holds no poses", path=p)
    poses = {str(name): _matrix(value, str(name), p) for name, value in raw.items()}
    return Poses(
        poses,
        None if reference is None else str(reference),
        None if unit is None else str(unit),
        direction,
    )


def read_matrix_text(path: str | os.PathLike[str]) -> np.ndarray:
    """Read a 4x4 matrix from a text file (16 numbers, or 12 for the top three rows).

    Returns:
        (4, 4) float64 (with the row ``0 0 0 1`` added for 12 numbers); whether it is a
        rigid motion is not checked here.

    Raises:
        FormatError: unreadable, not numbers, or not 12 / 16 of them.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise FormatError(f"cannot read: {exc.strerror or exc}", path=p) from None
    except UnicodeDecodeError:
        raise FormatError("not a text file with a 4x4 matrix", path=p) from None
    words = [w for line in text.splitlines() for w in _SEPARATORS.split(line.split("#")[0]) if w]
    try:
        values = np.array([float(w) for w in words], dtype=np.float64)
    except ValueError:
        bad = next(w for w in words if not _is_number(w))
        raise FormatError(
            f"holds {bad!r}: a matrix file holds 12 or 16 numbers ('#' starts a comment)",
            path=p,
        ) from None
    if len(values) not in (12, 16):
        raise FormatError(
            f"holds {len(values)} numbers; a 4x4 matrix needs 16 (or 12: its top three rows)",
            path=p,
        )
    if not np.all(np.isfinite(values)):
        raise FormatError("the matrix holds non-finite numbers (NaN or inf)", path=p)
    if len(values) == 12:
        values = np.r_[values, 0.0, 0.0, 0.0, 1.0]
    return values.reshape(4, 4)


def _is_number(word: str) -> bool:
    try:
        float(word)
    except ValueError:
        return False
    return True


def write_matrix_text(path: str | os.PathLike[str], matrix: np.ndarray, *, comment: str) -> None:
    """Write a 4x4 matrix as four lines of text (full precision), after ``# comment`` lines."""
    M = np.asarray(matrix, dtype=np.float64)
    head = "".join(f"# {line}\n" for line in comment.splitlines())
    rows = "".join(" ".join(f"{v:.17g}" for v in row) + "\n" for row in M)
    write_text_atomic(path, head + rows)
