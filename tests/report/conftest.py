"""Fixtures for the report tests: coloured test meshes and the list of working backends."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from meshwright.core.mesh import Mesh
from meshwright.report import gl

RED, GREEN, BLUE, YELLOW = (255, 0, 0), (0, 255, 0), (0, 0, 255), (255, 255, 0)
CYAN, MAGENTA = (0, 255, 255), (255, 0, 255)


def egl_or_skip() -> None:
    if not gl.gl_available():
        pytest.skip("no EGL OpenGL context on this machine")


@pytest.fixture(params=["egl", "software"])
def backend(request: pytest.FixtureRequest) -> str:
    """Each test using it runs on both backends (EGL skipped where it cannot start)."""
    if request.param == "egl":
        egl_or_skip()
    return str(request.param)


def face_colored_cube() -> Mesh:
    """Unit cube centred at the origin, one flat colour per side.

    +x red, -x cyan, +y green, -y magenta, +z blue, -z yellow.
    """
    box = trimesh.creation.box()
    tri = np.asarray(box.vertices)[np.asarray(box.faces)]
    normals = np.asarray(box.face_normals)
    table = {
        (0, 1): RED,
        (0, -1): CYAN,
        (1, 1): GREEN,
        (1, -1): MAGENTA,
        (2, 1): BLUE,
        (2, -1): YELLOW,
    }
    colors = []
    for n in normals:
        axis = int(np.argmax(np.abs(n)))
        colors.append(table[(axis, int(np.sign(n[axis])))])
    vertex_colors = np.repeat(np.array(colors, dtype=np.uint8), 3, axis=0)
    return Mesh(tri.reshape(-1, 3), np.arange(3 * len(tri)).reshape(-1, 3), vertex_colors)


def quadrant_plane(right: np.ndarray, up: np.ndarray, *, offset: np.ndarray | None = None) -> Mesh:
    """A 2 x 2 square spanned by ``right`` and ``up``, coloured by quadrant.

    Seen with ``right`` to the right and ``up`` up: top-left red, top-right green, bottom-left
    blue, bottom-right yellow.
    """
    right, up = np.asarray(right, float), np.asarray(up, float)
    base = np.zeros(3) if offset is None else np.asarray(offset, float)
    verts, faces, colors = [], [], []
    for (a, b), color in (((-1, 0), RED), ((0, 0), GREEN), ((-1, -1), BLUE), ((0, -1), YELLOW)):
        corners = [
            base + (a + da) * right + (b + db) * up for da, db in ((0, 0), (1, 0), (1, 1), (0, 1))
        ]
        k = len(verts)
        verts += corners
        faces += [[k, k + 1, k + 2], [k, k + 2, k + 3]]
        colors += [color] * 4
    return Mesh(np.array(verts), np.array(faces), np.array(colors, dtype=np.uint8))


def silhouette(image: np.ndarray) -> np.ndarray:
    """(h, w) bool: pixels that differ from the white background."""
    return np.any(image[..., :3] < 250, axis=-1)


def color_bar_column(
    image: np.ndarray, table: np.ndarray, *, start: int | None = None
) -> tuple[int, int, int] | None:
    """Where ``image`` has a colour bar of the colormap ``table`` (256, 3) right of column
    ``start`` (default: in its right-hand third): (column, top row, bottom row) of the
    rightmost vertical run, at least 40 % of the height tall,
    whose colours are the colormap's from its high end at the top to its low end at the
    bottom, monotonically; None if there is none."""
    h, w = image.shape[:2]
    rgb = image[..., :3].astype(np.int32)
    tab = table.astype(np.int32)
    for col in range(w - 1, (2 * w // 3 if start is None else start) - 1, -1):
        pixels = rgb[:, col]
        d2 = ((pixels[:, None, :] - tab[None, :, :]) ** 2).sum(axis=2)
        index, err = d2.argmin(axis=1), d2.min(axis=1)
        on = err <= 12  # exactly (up to rounding) a colormap colour
        rows = np.flatnonzero(on)
        if rows.size < 0.4 * h:
            continue
        top, bottom = rows.min(), rows.max()
        if not on[top : bottom + 1].all():
            continue
        run = index[top : bottom + 1]
        if np.all(np.diff(run) <= 0) and run[0] - run[-1] >= 240:
            return col, int(top), int(bottom)
    return None


def has_text_right_of(image: np.ndarray, col: int, top: int, bottom: int) -> bool:
    """Whether dark label pixels (numbers) are written right of column ``col`` beside the
    bar's top, middle and bottom."""
    region = image[:, col + 1 :, :3].astype(int)
    dark = np.all(region < 110, axis=2)
    mid = (top + bottom) // 2
    return all(dark[max(0, r - 6) : r + 7].sum() >= 5 for r in (top, mid, bottom))
