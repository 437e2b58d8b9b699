"""View parsing, camera bases, framing, and the Camera -> OpenGL matrices."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from meshwright.core.camera import Camera
from meshwright.core.errors import ValidationError
from meshwright.core.transform import RigidTransform
from meshwright.report.views import (
    FRAME_MARGIN,
    ISO_ELEVATION_DEG,
    PRESETS,
    View,
    camera_matrices,
    framed_matrices,
    parse_view,
    up_basis,
    view_basis,
)


def _ndc(V: np.ndarray, P: np.ndarray, pts: np.ndarray) -> np.ndarray:
    clip = np.c_[pts, np.ones(len(pts))] @ V.T @ P.T
    return clip[:, :3] / clip[:, 3:]


@pytest.mark.parametrize("name", list(PRESETS))
def test_presets_parse_in_any_case(name: str) -> None:
    assert parse_view(name.upper()) == PRESETS[name]
    assert parse_view(f"  {name} ").name == name


@pytest.mark.parametrize(
    ("text", "az", "el"),
    [
        ("az=30,el=20", 30, 20),
        ("az = -45 , el = 10.5", -45, 10.5),
        ("azimuth=90", 90, 0),
        ("el=-90", 0, -90),
        ("elevation=1e1,azimuth=2", 2, 10),
    ],
)
def test_az_el_strings(text: str, az: float, el: float) -> None:
    view = parse_view(text)
    assert (view.azimuth, view.elevation, view.name) == (az, el, "")
    assert parse_view(view) is view


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("sideways", "unknown view 'sideways'"),
        ("", "unknown view"),
        ("az=30,tilt=5", "'tilt=5'"),
        ("az=abc", "'az=abc'"),
        ("az=1,az=2", "gives az twice"),
        ("el=95", r"\[-90, 90\]"),
        ("az=1..2", "not a number"),
        ("az=inf", "'az=inf'"),
    ],
)
def test_bad_view_strings_name_the_problem(text: str, message: str) -> None:
    with pytest.raises(ValidationError, match=message) as info:
        parse_view(text)
    if "unknown view" in message:
        assert "az=<deg>,el=<deg>" in str(info.value) and "iso" in str(info.value)


def test_view_label_and_iso_angle() -> None:
    assert PRESETS["iso"].label() == "iso" and View(30, 20).label() == "az=30,el=20"
    assert abs(ISO_ELEVATION_DEG - 35.2644) < 1e-4


@pytest.mark.parametrize("up", ["+x", "-x", "y", "+y", "-y", "z", "-z"])
def test_up_bases_are_right_handed(up: str) -> None:
    r0, f0, u0 = up_basis(up)
    assert np.allclose(np.cross(r0, f0), u0)
    axis = {"x": 0, "y": 1, "z": 2}[up[-1]]
    assert u0[axis] == (-1 if up.startswith("-") else 1)


def test_up_basis_rejects_nonsense() -> None:
    with pytest.raises(ValidationError, match="signed axis"):
        up_basis("w")


def test_front_and_top_bases_for_z_up() -> None:
    r, u, f = view_basis(PRESETS["front"], "+z")
    assert np.allclose([r, u, f], [[1, 0, 0], [0, 0, 1], [0, 1, 0]])
    r, u, f = view_basis(PRESETS["top"], "+z")
    assert np.allclose([r, u, f], [[1, 0, 0], [0, 1, 0], [0, 0, -1]])
    r, u, f = view_basis(PRESETS["right"], "+z")
    assert np.allclose(f, [-1, 0, 0]) and np.allclose(u, [0, 0, 1])


@given(
    az=st.floats(-360, 360),
    el=st.floats(-90, 90),
    up=st.sampled_from(["+z", "+y", "-y", "x"]),
)
def test_view_bases_are_orthonormal_right_handed(az: float, el: float, up: str) -> None:
    r, u, f = view_basis(View(az, el), up)
    M = np.array([r, u, -f])
    assert np.allclose(M @ M.T, np.eye(3), atol=1e-9)
    assert np.linalg.det(M) == pytest.approx(1.0)


@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
@pytest.mark.parametrize("view", ["iso", "front", "top", "az=130,el=-40"])
def test_framing_keeps_every_point_inside_with_margin(view: str, projection: str) -> None:
    rng = np.random.default_rng(4)
    pts = rng.normal(size=(500, 3)) * [3.0, 1.0, 0.2] + [1000.0, -50.0, 7.0]
    V, P, ortho = framed_matrices(
        pts, parse_view(view), width=320, height=200, projection=projection
    )
    assert ortho == (projection == "orthographic")
    ndc = _ndc(V, P, pts)
    limit = 1.0 - 2.0 * FRAME_MARGIN
    assert np.abs(ndc[:, :2]).max() <= limit + 1e-9
    # tight: the limiting axis is filled to the margin, and the extent is centred
    assert max(np.abs(ndc[:, 0]).max(), np.abs(ndc[:, 1]).max()) == pytest.approx(limit, abs=1e-2)
    for k in (0, 1):
        assert abs(ndc[:, k].min() + ndc[:, k].max()) < 0.02
    assert np.all(np.abs(ndc[:, 2]) < 1.0)


def test_framing_a_single_point_does_not_divide_by_zero() -> None:
    V, P, _ = framed_matrices(np.array([[2.0, 3.0, 4.0]]), PRESETS["iso"], width=10, height=10)
    assert np.all(np.isfinite(V)) and np.all(np.isfinite(P))
    assert np.allclose(_ndc(V, P, np.array([[2.0, 3.0, 4.0]]))[:, :2], 0, atol=1e-9)


def test_framing_rejects_bad_options() -> None:
    pts = np.eye(3)
    with pytest.raises(ValidationError, match="projection"):
        framed_matrices(pts, PRESETS["iso"], width=10, height=10, projection="fisheye")
    with pytest.raises(ValidationError, match="fov_deg"):
        framed_matrices(pts, PRESETS["iso"], width=10, height=10, fov_deg=0.1)


@pytest.mark.parametrize("size", [None, (320, 240), (200, 300)])
def test_camera_matrices_reproduce_camera_project(size: tuple[int, int] | None) -> None:
    T = RigidTransform.from_euler("xyz", [15, -30, 40], degrees=True)
    cam = Camera(640, 480, [[500, 1.5, 320.2], [0, 510, 241.7], [0, 0, 1]], R=T.R, t=[0.3, 0, 5])
    rng = np.random.default_rng(5)
    pts = cam.backproject(rng.uniform([0, 0], [639, 479], (50, 2)), rng.uniform(2, 9, 50))
    width, height = (None, None) if size is None else size
    V, P, w, h = camera_matrices(cam, pts, width=width, height=height)
    ndc = _ndc(V, P, pts)
    # NDC -> pixel coordinates with pixel (0, 0) centred on the top-left pixel
    u = (ndc[:, 0] + 1) / 2 * w - 0.5
    v = (1 - ndc[:, 1]) / 2 * h - 0.5
    sx, sy = w / cam.width, h / cam.height
    expected = (cam.project(pts) + 0.5) * [sx, sy] - 0.5
    assert np.allclose(np.c_[u, v], expected, atol=1e-7)
    assert np.all(np.abs(ndc[:, 2]) < 1)
