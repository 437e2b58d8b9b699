"""Validation helpers: fix dtypes at the boundary and raise errors that name the parameter.

Each helper returns a read-only *view* of the converted array, so the frozen data classes
cannot be mutated through their fields while the caller's own array stays writable.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from meshwright.core.errors import ValidationError

# One tolerance object for the toolkit (trimesh's ``tol`` idea).
ORTHONORMAL_TOL = 1e-6


def frozen(array: np.ndarray) -> np.ndarray:
    """Return a read-only view of ``array`` (no copy)."""
    view = array.view()
    view.flags.writeable = False
    return view


def _shape_text(shape: Sequence[int | None]) -> str:
    return "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"


def check_array(
    value: Any,
    name: str,
    *,
    shape: Sequence[int | None],
    dtype: npt.DTypeLike,
    finite: bool = True,
) -> np.ndarray:
    """Convert ``value`` to ``dtype`` and check its shape; ``None`` in ``shape`` matches any size.

    Raises:
        ValidationError: naming ``name``, the expected and the actual shape, or the count of
            non-finite values.
    """
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"`{name}` is not array-like: {exc}") from None
    if arr.dtype == object:
        raise ValidationError(f"`{name}` must be a numeric array, got ragged or object data")
    if arr.ndim != len(shape) or any(
        s is not None and a != s for a, s in zip(arr.shape, shape, strict=False)
    ):
        raise ValidationError(
            f"`{name}` must have shape {_shape_text(shape)}, got {tuple(arr.shape)}"
        )
    target = np.dtype(dtype)
    if np.issubdtype(target, np.integer) and arr.size and not np.issubdtype(arr.dtype, np.integer):
        if np.issubdtype(arr.dtype, np.bool_):
            pass
        elif not np.all(np.isfinite(arr)) or not np.all(np.equal(np.mod(arr, 1), 0)):
            raise ValidationError(f"`{name}` must hold integers, got non-integral values")
    if target == np.uint8 and arr.size and np.issubdtype(arr.dtype, np.number):
        lo, hi = arr.min(), arr.max()
        if lo < 0 or hi > 255:
            raise ValidationError(f"`{name}` must be in [0, 255] for uint8, got [{lo}, {hi}]")
    try:
        arr = arr.astype(target, copy=False)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"`{name}` cannot be converted to {target}: {exc}") from None
    if finite and np.issubdtype(arr.dtype, np.floating):
        bad = int(np.count_nonzero(~np.isfinite(arr)))
        if bad:
            raise ValidationError(f"`{name}` contains {bad} non-finite values (NaN or inf)")
    return frozen(arr)


def check_rotation(value: Any, name: str = "R") -> np.ndarray:
    """Check that ``value`` is a (3, 3) proper rotation matrix (orthonormal, det = +1)."""
    R = check_array(value, name, shape=(3, 3), dtype=np.float64)
    err = np.abs(R @ R.T - np.eye(3)).max()
    if err > ORTHONORMAL_TOL or np.linalg.det(R) < 0:
        raise ValidationError(
            f"`{name}` must be a rotation matrix (R R^T = I, det +1); "
            f"orthonormality error {err:.2e}, det {np.linalg.det(R):+.6f}"
        )
    return R


def check_positive(value: float, name: str) -> float:
    """Check that ``value`` is a finite number > 0 and return it as float."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValidationError(f"`{name}` must be a number, got {value!r}") from None
    if not np.isfinite(v) or v <= 0:
        raise ValidationError(f"`{name}` must be a finite number > 0, got {value!r}")
    return v
