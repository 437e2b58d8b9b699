"""Iso-surfaces of implicit fields: sample a function on a grid, extract a level set.

- :func:`sample_implicit` evaluates a vectorised ``f(x, y, z)`` on a regular grid (slab by slab,
  so large grids stay within memory) and returns an :class:`ImplicitGrid`.
- :func:`marching_cubes` extracts the ``level`` iso-surface of a (nx, ny, nz) field as a
  :class:`~meshwright.core.mesh.Mesh` in world coordinates, faces wound counter-clockwise seen
  from outside. The extraction is scikit-image's Lewiner marching cubes
  (``skimage.measure.marching_cubes``, doi:10.1080/10867651.2003.10487582); hand-written here
  only the grid-to-world mapping, the choice of which side is "inside", and the checks.
- :func:`mesh_implicit` chains the two.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from meshwright.core.checks import check_array
from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.core.mesh import Mesh

Inside = Literal["below", "above"]
_SLAB_VALUES = 4_000_000


@dataclass(frozen=True, eq=False)
class ImplicitGrid:
    """Samples of a scalar field on a regular grid.

    Attributes:
        values: (nx, ny, nz) float64; ``values[i, j, k]`` is the field at
            ``origin + (i, j, k) * spacing``.
        origin: (3,) float64 position of sample (0, 0, 0), in ``unit``.
        spacing: (3,) float64 sample step along x, y, z, in ``unit``.
        unit: length unit, or None.
    """

    values: np.ndarray
    origin: np.ndarray
    spacing: np.ndarray
    unit: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "values", _check_field(self.values))
        object.__setattr__(
            self, "origin", check_array(self.origin, "origin", shape=(3,), dtype=np.float64)
        )
        object.__setattr__(self, "spacing", _check_spacing(self.spacing))


def _check_field(field: Any) -> np.ndarray:
    values = check_array(field, "field", shape=(None, None, None), dtype=np.float64)
    if min(values.shape) < 2:
        raise ValidationError(
            f"`field` needs at least 2 samples along each axis, got shape {values.shape}"
        )
    return values


def _check_spacing(spacing: Any) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(spacing, dtype=np.float64), (3,)).copy()
    step = check_array(arr, "spacing", shape=(3,), dtype=np.float64)
    if np.any(step <= 0):
        raise ValidationError(f"`spacing` must be one or three numbers > 0, got {spacing!r}")
    return step


def sample_implicit(
    func: Callable[[np.ndarray, np.ndarray, np.ndarray], Any],
    *,
    bounds: Any,
    spacing: Any,
    unit: str | None = None,
) -> ImplicitGrid:
    """Evaluate ``func(x, y, z)`` on a regular grid covering ``bounds``.

    Args:
        func: vectorised scalar field: takes three float64 arrays of one shape (coordinates
            in ``unit``) and returns values of that shape (e.g. a signed distance, negative
            inside).
        bounds: (2, 3) float64 min and max corner, in ``unit``; the grid starts at the min
            corner and covers the max corner (the last sample may lie up to one step beyond).
        spacing: sample step, one number or (3,) float64, in ``unit``.
        unit: length unit of the coordinates, or None.

    Returns:
        an :class:`ImplicitGrid` with values (nx, ny, nz) float64.

    Raises:
        ValidationError: bad bounds or spacing, a grid of over 10**9 samples, or ``func``
            returning values of the wrong shape or non-finite values.

    Example:
        >>> g = sample_implicit(lambda x, y, z: x + y + z, bounds=[[0, 0, 0], [1, 1, 1]],
        ...                     spacing=0.5)
        >>> g.values.shape, float(g.values[2, 2, 2])
        ((3, 3, 3), 3.0)
    """
    box = check_array(bounds, "bounds", shape=(2, 3), dtype=np.float64)
    step = _check_spacing(spacing)
    if np.any(box[1] <= box[0]):
        raise ValidationError(f"`bounds` max corner must exceed the min corner, got {box.tolist()}")
    counts = np.ceil((box[1] - box[0]) / step - 1e-9).astype(np.int64) + 1
    if int(np.prod(counts)) > 10**9:
        raise ValidationError(
            f"a grid of {counts.tolist()} samples is too large: increase `spacing`"
        )
    axes = [box[0, i] + step[i] * np.arange(counts[i]) for i in range(3)]
    values = np.empty(tuple(int(c) for c in counts))
    slab = max(1, _SLAB_VALUES // int(counts[1] * counts[2]))
    for start in range(0, int(counts[0]), slab):
        x, y, z = np.meshgrid(axes[0][start : start + slab], axes[1], axes[2], indexing="ij")
        out = np.asarray(func(x, y, z), dtype=np.float64)
        if out.shape != x.shape:
            raise ValidationError(
                f"`func` must return an array shaped like its inputs {x.shape}, got {out.shape}"
            )
        values[start : start + slab] = out
    bad = int(np.count_nonzero(~np.isfinite(values)))
    if bad:
        raise ValidationError(f"`func` returned {bad} non-finite values (NaN or inf) on the grid")
    return ImplicitGrid(values, box[0], step, unit)


def marching_cubes(
    field: Any,
    *,
    level: float = 0.0,
    origin: Any = (0.0, 0.0, 0.0),
    spacing: Any = 1.0,
    inside: Inside = "below",
    unit: str | None = None,
) -> Mesh:
    """Iso-surface ``field == level`` as a triangle mesh in world coordinates.

    Args:
        field: (nx, ny, nz) float64 samples, >= 2 along each axis, finite; ``field[i, j, k]``
            lies at ``origin + (i, j, k) * spacing``. An :class:`ImplicitGrid` may be passed
            instead (its origin, spacing and unit are then used).
        level: iso-value, strictly between the field's minimum and maximum.
        origin: (3,) float64 position of sample (0, 0, 0), in ``unit``.
        spacing: sample step, one number or (3,) float64, in ``unit``.
        inside: ``"below"`` if values below ``level`` are inside (signed distances),
            ``"above"`` if above (densities, occupancy); faces are wound counter-clockwise
            and the vertex normals point seen from outside.
        unit: length unit of the mesh, or None.

    Returns:
        a new Mesh: vertices (v, 3) float64 in ``unit``, faces (f, 3) int64 (no degenerate
        faces), unit vertex_normals (v, 3) float64 pointing outwards.

    Raises:
        ValidationError: bad shapes, NaN, ``level`` outside the field's range.
        DegenerateGeometryError: the level set has no triangle.

    Example:
        >>> g = sample_implicit(lambda x, y, z: np.sqrt(x**2 + y**2 + z**2) - 1.0,
        ...                     bounds=[[-1.5] * 3, [1.5] * 3], spacing=0.1)
        >>> m = marching_cubes(g)
        >>> bool(np.abs(np.linalg.norm(m.vertices, axis=1) - 1).max() < 0.01)
        True
    """
    from skimage.measure import marching_cubes as _skimage_marching_cubes

    if isinstance(field, ImplicitGrid):
        values, start, step = field.values, field.origin, field.spacing
        unit = field.unit if unit is None else unit
    else:
        values = _check_field(field)
        start = check_array(origin, "origin", shape=(3,), dtype=np.float64)
        step = _check_spacing(spacing)
    if inside not in ("below", "above"):
        raise ValidationError(f"`inside` must be 'below' or 'above', got {inside!r}")
    try:
        iso = float(level)
    except (TypeError, ValueError):
        raise ValidationError(f"`level` must be a number, got {level!r}") from None
    lo, hi = float(values.min()), float(values.max())
    if not lo < iso < hi:
        raise ValidationError(
            f"`level` {iso:g} is outside the field's range [{lo:g}, {hi:g}]: the field never "
            "crosses it, so there is no surface"
        )
    # skimage winds faces and points normals by `gradient_direction`; measured on a sphere's
    # signed distance: "descent" gives counter-clockwise faces and outward normals when the
    # inside holds the smaller values
    direction = "descent" if inside == "below" else "ascent"
    verts, faces, normals, _ = _skimage_marching_cubes(
        np.ascontiguousarray(values),
        level=iso,
        spacing=tuple(float(s) for s in step),
        gradient_direction=direction,
        allow_degenerate=False,
    )
    if len(faces) == 0:
        raise DegenerateGeometryError(f"the level set {iso:g} of the field has no triangle")
    vertices = verts.astype(np.float64) + start
    # its normals point towards decreasing values (measured): outwards only for "above"
    nrm = normals.astype(np.float64) * (-1.0 if inside == "below" else 1.0)
    length = np.linalg.norm(nrm, axis=1, keepdims=True)
    nrm = np.divide(nrm, length, out=np.zeros_like(nrm), where=length > 0)
    return Mesh(vertices, faces.astype(np.int64), vertex_normals=nrm, unit=unit)


def mesh_implicit(
    func: Callable[[np.ndarray, np.ndarray, np.ndarray], Any],
    *,
    bounds: Any,
    spacing: Any,
    level: float = 0.0,
    inside: Inside = "below",
    unit: str | None = None,
) -> Mesh:
    """Sample ``func`` with :func:`sample_implicit` and extract its ``level`` iso-surface.

    Args:
        func: vectorised ``f(x, y, z)`` (see :func:`sample_implicit`).
        bounds: (2, 3) float64 min and max corner, in ``unit``.
        spacing: sample step, one number or (3,) float64, in ``unit``.
        level: iso-value.
        inside: ``"below"`` (signed distance) or ``"above"`` (density).
        unit: length unit, or None.

    Returns:
        the Mesh of :func:`marching_cubes`.
    """
    grid = sample_implicit(func, bounds=bounds, spacing=spacing, unit=unit)
    return marching_cubes(grid, level=level, inside=inside)
