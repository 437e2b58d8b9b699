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
