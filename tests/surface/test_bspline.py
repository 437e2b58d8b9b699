"""B-spline / NURBS basis, evaluation, sampling and JSON: against independent references."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.interpolate import BSpline
from scipy.spatial.transform import Rotation

from meshwright.core.errors import FormatError, MeshwrightError, ValidationError
from meshwright.surface.bspline import (
    MAX_DEGREE,
    NurbsSurface,
    averaging_knots,
    basis_functions,
    basis_matrix,
    clamped_uniform_knots,
    evaluate,
    evaluate_derivatives,
    read_surface_json,
    sample_mesh,
    surface_from_dict,
    surface_from_json,
    surface_to_dict,
    surface_to_json,
    write_surface_json,
)

BEZIER_KNOTS = np.array([0.0] * 4 + [1.0] * 4)


@st.composite
def knot_vectors(draw: st.DrawFn) -> tuple[np.ndarray, int]:
    p = draw(st.integers(1, 5))
    n = draw(st.integers(p + 1, p + 8))
    ticks = draw(st.lists(st.integers(1, 99), min_size=n - p - 1, max_size=n - p - 1, unique=True))
    inner = np.sort(np.array(ticks, dtype=float)) / 100.0
    if len(inner) >= 2 and p >= 2 and draw(st.booleans()):
        inner[1] = inner[0]  # a double interior knot
    return np.concatenate([np.zeros(p + 1), inner, np.ones(p + 1)]), p


@given(knot_vectors(), st.integers(0, 2**32 - 1))
def test_basis_matches_scipy_bspline_and_partition_of_unity(kp, seed) -> None:
    t, p = kp
    n = len(t) - p - 1
    x = np.concatenate([np.random.default_rng(seed).uniform(0, 1, 40), [0.0, 1.0], t[p + 1 : n]])
    ref = BSpline(t, np.eye(n), p)
    B = basis_matrix(t, p, x).toarray()
    dB = basis_matrix(t, p, x, derivative=1).toarray()
    np.testing.assert_allclose(B, ref(x), atol=1e-12)
    np.testing.assert_allclose(dB, ref(x, nu=1), atol=1e-9 * max(1.0, np.abs(dB).max()))
    np.testing.assert_allclose(B.sum(axis=1), 1.0, atol=1e-12)  # partition of unity
    np.testing.assert_allclose(dB.sum(axis=1), 0.0, atol=1e-9 * max(1.0, np.abs(dB).max()))
    assert B.min() >= -1e-15


def test_bilinear_patch_is_exact() -> None:
    corners = np.array([[[0, 0, 0], [0, 2, 1]], [[3, 0, 2], [3, 2, -1]]], dtype=float)
    s = NurbsSurface.bspline(corners, degree=(1, 1))
    uv = np.random.default_rng(0).uniform(0, 1, (200, 2))
    u, v = uv[:, :1], uv[:, 1:]
    c = corners
    expected = (1 - u) * (1 - v) * c[0, 0] + (1 - u) * v * c[0, 1] + u * (1 - v) * c[1, 0]
    expected += u * v * c[1, 1]
    S, Su, Sv = evaluate_derivatives(s, uv)
    np.testing.assert_allclose(S, expected, atol=1e-13)
    np.testing.assert_allclose(Su, (1 - v) * (c[1, 0] - c[0, 0]) + v * (c[1, 1] - c[0, 1]))
    np.testing.assert_allclose(Sv, (1 - u) * (c[0, 1] - c[0, 0]) + u * (c[1, 1] - c[1, 0]))


def quarter_cylinder(radius: float = 2.0, height: float = 3.0) -> NurbsSurface:
    """Exact NURBS quarter cylinder: degree 2 arc x degree 1 line (The NURBS Book, ex. 7.1)."""
    arc = np.array([[radius, 0.0], [radius, radius], [0.0, radius]])
    P = np.zeros((3, 2, 3))
    P[:, :, :2] = arc[:, None, :]
    P[:, 1, 2] = height
    w = np.array([1.0, np.sqrt(0.5), 1.0])[:, None].repeat(2, axis=1)
    return NurbsSurface(P, w, np.array([0, 0, 0, 1, 1, 1.0]), np.array([0, 0, 1, 1.0]), 2, 1, "mm")


def test_nurbs_quarter_cylinder_is_an_exact_circle_arc() -> None:
    s = quarter_cylinder()
    assert s.is_rational
    u = np.linspace(0, 1, 101)
    uu, vv = np.meshgrid(u, [0.0, 0.3, 1.0], indexing="ij")
    S = evaluate(s, np.column_stack([uu.ravel(), vv.ravel()]))
    np.testing.assert_allclose(np.hypot(S[:, 0], S[:, 1]), 2.0, atol=1e-14)
    np.testing.assert_allclose(S[:, 2], 3.0 * vv.ravel(), atol=1e-14)
    angles = np.arctan2(S[:, 1], S[:, 0])
    assert angles.min() == pytest.approx(0.0, abs=1e-14)
    assert angles.max() == pytest.approx(np.pi / 2, abs=1e-14)


def test_rational_derivatives_match_central_differences() -> None:
    rng = np.random.default_rng(4)
    s = NurbsSurface(
        rng.normal(size=(5, 4, 3)),
        rng.uniform(0.5, 2.0, (5, 4)),
        np.array([0, 0, 0, 0.4, 0.7, 1, 1, 1.0]),
        BEZIER_KNOTS,
        2,
        3,
    )
    uv = rng.uniform(0.05, 0.95, (50, 2))
    _, Su, Sv = evaluate_derivatives(s, uv)
    h = 1e-6
    du, dv = np.array([h, 0.0]), np.array([0.0, h])
    fd_u = (evaluate(s, uv + du) - evaluate(s, uv - du)) / (2 * h)
    fd_v = (evaluate(s, uv + dv) - evaluate(s, uv - dv)) / (2 * h)
    np.testing.assert_allclose(Su, fd_u, atol=1e-6 * np.abs(Su).max())
    np.testing.assert_allclose(Sv, fd_v, atol=1e-6 * np.abs(Sv).max())


def test_rigid_motion_of_the_control_net_moves_the_surface() -> None:
    rng = np.random.default_rng(5)
    s = NurbsSurface(
        rng.normal(size=(4, 4, 3)), rng.uniform(0.5, 2, (4, 4)), BEZIER_KNOTS, BEZIER_KNOTS, 3, 3
    )
    R = Rotation.random(random_state=3).as_matrix()
    t = np.array([1.0, -2.0, 0.5])
    moved = NurbsSurface(s.control_points @ R.T + t, s.weights, s.knots_u, s.knots_v, 3, 3)
    uv = rng.uniform(0, 1, (100, 2))
    np.testing.assert_allclose(evaluate(moved, uv), evaluate(s, uv) @ R.T + t, atol=1e-12)


def test_knot_helpers() -> None:
    assert clamped_uniform_knots(5, 2).tolist() == [0, 0, 0, 1 / 3, 2 / 3, 1, 1, 1]
    params = np.sort(np.random.default_rng(1).uniform(0, 1, 60))
    t = averaging_knots(params, 9, 3)
    assert len(t) == 13 and np.all(np.diff(t) >= 0)
    assert t[0] == params[0] and t[-1] == params[-1]
    counts = np.histogram(params, bins=np.unique(t))[0]
    assert counts.min() >= 1  # every knot span holds data (Schoenberg-Whitney)
    with pytest.raises(ValidationError, match="distinct parameters"):
        averaging_knots(params[:5], 9, 3)


def test_sample_mesh_counts_orientation_and_points() -> None:
    gx, gy = np.meshgrid(np.linspace(0, 4, 4), np.linspace(0, 3, 4), indexing="ij")
    flat = NurbsSurface.bspline(np.dstack([gx, gy, np.zeros_like(gx)]), unit="m")
    mesh = sample_mesh(flat, 11, 7)
    assert mesh.vertex_normals is not None
    assert mesh.n_vertices == 77 and mesh.n_faces == 2 * 10 * 6 and mesh.unit == "m"
    np.testing.assert_allclose(mesh.face_normals(), [[0, 0, 1]] * mesh.n_faces, atol=1e-12)
    np.testing.assert_allclose(mesh.vertex_normals, [[0, 0, 1]] * 77, atol=1e-12)
    cyl = quarter_cylinder()
    m2 = sample_mesh(cyl, 20, 3)
    assert m2.vertex_normals is not None
    np.testing.assert_allclose(m2.vertices, evaluate(cyl, m2.vertex_attributes["uv"]))
    # normals of the outer cylinder side point away from the axis or all towards it
    radial = m2.vertices[:, :2] / np.linalg.norm(m2.vertices[:, :2], axis=1, keepdims=True)
    dots = np.einsum("ij,ij->i", m2.vertex_normals[:, :2], radial)
    assert np.allclose(np.abs(dots), 1.0, atol=1e-9) and len(np.unique(np.sign(dots))) == 1
    with pytest.raises(ValidationError, match="nu"):
        sample_mesh(cyl, 1, 5)


def test_separable_chunked_sampling_matches_pointwise_evaluation_and_trims_cells() -> None:
    rng = np.random.default_rng(3)
    ku = np.array([0, 0, 0, 0, 0.1, 0.5, 0.6, 0.7, 1, 1, 1, 1.0])
    kv = np.array([0, 0, 0, 0.2, 0.3, 0.5, 0.6, 0.7, 0.8, 1, 1, 1.0])
    s = NurbsSurface(rng.normal(size=(8, 9, 3)), rng.uniform(0.5, 2, (8, 9)), ku, kv, 3, 2)
    nu, nv = 400, 301  # 120,400 samples: two chunks of rows
    mesh = sample_mesh(s, nu, nv)
    uv = mesh.vertex_attributes["uv"]
    S, Su, Sv = evaluate_derivatives(s, uv)
    np.testing.assert_allclose(mesh.vertices, S, atol=1e-12)
    n = np.cross(Su, Sv)
    np.testing.assert_allclose(mesh.vertex_normals, n / np.linalg.norm(n, axis=1, keepdims=True),
                               atol=1e-9)  # fmt: skip
    cells = rng.uniform(size=(nu - 1, nv - 1)) < 0.3
    cells[:, :100] = False
    trimmed = sample_mesh(s, nu, nv, cells=cells)
    assert trimmed.n_faces == 2 * int(cells.sum())
    tuv = trimmed.vertex_attributes["uv"]
    np.testing.assert_allclose(trimmed.vertices, evaluate(s, tuv), atol=1e-12)
    assert tuv[:, 1].min() >= kv[2] + 100 / (nv - 1) * (kv[-3] - kv[2]) - 1e-12  # cut columns
    assert np.isin(np.arange(trimmed.n_vertices), trimmed.faces).all()  # no unused vertices
    empty = sample_mesh(s, 5, 5, cells=np.zeros((4, 4), dtype=bool))
    assert empty.n_vertices == 0 and empty.n_faces == 0
    with pytest.raises(ValidationError, match="cells"):
        sample_mesh(s, 5, 5, cells=np.ones((5, 5), dtype=bool))


def test_json_round_trip_is_exact(tmp_path: Path) -> None:
    rng = np.random.default_rng(7)
    s = NurbsSurface(
        rng.normal(size=(6, 5, 3)) * 1e3,
        rng.uniform(0.1, 3, (6, 5)),
        np.r_[0, 0, 0, np.sort(rng.uniform(0, 1, 3)), 1, 1, 1],
        np.r_[[0.0] * 4, rng.uniform(0, 1), [1.0] * 4],
        2,
        3,
        "mm",
    )
    back = surface_from_json(surface_to_json(s))
    for name in ("control_points", "weights", "knots_u", "knots_v"):
        assert np.array_equal(getattr(back, name), getattr(s, name)), name
    assert (back.degree_u, back.degree_v, back.unit) == (2, 3, "mm")
    path = write_surface_json(s, tmp_path / "s" / "surface.json")
    again = read_surface_json(path)
    assert np.array_equal(again.control_points, s.control_points)
    assert json.loads(path.read_text())["format"] == "meshwright.nurbs_surface"


def test_json_bad_input_raises_format_errors(tmp_path: Path) -> None:
    s = quarter_cylinder()
    good = surface_to_json(s)
    bad = tmp_path / "bad.json"
    bad.write_text(good[: len(good) // 2])
    with pytest.raises(FormatError, match=r"bad\.json.*not valid JSON"):
        read_surface_json(bad)
    with pytest.raises(FormatError, match="no such"):
        read_surface_json(tmp_path / "missing.json")
    bad.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(FormatError, match="cannot read"):
        read_surface_json(bad)
    d = surface_to_dict(s)
    with pytest.raises(FormatError, match="format"):
        surface_from_dict({**d, "format": "other"})
    with pytest.raises(FormatError, match="misses the keys"):
        surface_from_dict({k: v for k, v in d.items() if k != "weights"})
    with pytest.raises(FormatError, match="weights"):
        surface_from_dict({**d, "weights": [[1.0, 1.0]] * 2})
    with pytest.raises(FormatError, match="non-decreasing"):
        surface_from_dict({**d, "knots_u": [0, 0, 0.5, 0.4, 1, 1]}, path="x.json")
    with pytest.raises(FormatError, match="JSON object"):
        surface_from_json("[1, 2]")
    with pytest.raises(FormatError, match="degree"):
        surface_from_dict({**d, "degree": [2]})


def test_invalid_surfaces_and_parameters() -> None:
    P = np.zeros((4, 4, 3))
    for bad in (0, MAX_DEGREE + 1, 2.5, True):
        with pytest.raises(ValidationError, match="degree"):
            NurbsSurface.bspline(P, degree=(bad, 3))  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="at least 5 control points"):
        NurbsSurface.bspline(P, degree=(4, 3))
    with pytest.raises(ValidationError, match="non-finite"):
        NurbsSurface.bspline(np.full((4, 4, 3), np.nan))
    with pytest.raises(ValidationError, match="weights"):
        NurbsSurface(P, -np.ones((4, 4)), BEZIER_KNOTS, BEZIER_KNOTS, 3, 3)
    with pytest.raises(ValidationError, match="shape"):
        NurbsSurface(P, np.ones((4, 4)), np.array([0, 0, 1, 1.0]), BEZIER_KNOTS, 3, 3)
    with pytest.raises(ValidationError, match="repeats an interior knot"):
        basis_functions([0, 0, 0.5, 0.5, 1, 1], 1, [0.2])
    s = NurbsSurface.bspline(P)
    with pytest.raises(ValidationError, match="knot domain"):
        evaluate(s, [[0.5, 1.5]])
    with pytest.raises(MeshwrightError, match="non-finite"):
        evaluate(s, [[np.nan, 0.5]])
    with pytest.raises(ValidationError, match="derivative"):
        basis_matrix(s.knots_u, 3, [0.5], derivative=2)
    assert "B-spline" in repr(s) and "NURBS" in repr(quarter_cylinder())


def test_evaluation_matches_scipy_ndbspline_in_homogeneous_coordinates() -> None:
    """Independent reference: scipy's tensor-product NdBSpline on (W D, W), then divided."""
    from scipy.interpolate import NdBSpline

    rng = np.random.default_rng(12)
    ku = np.array([0, 0, 0, 0.2, 0.55, 1, 1, 1.0])
    kv = np.array([0, 0, 0, 0, 0.5, 1, 1, 1, 1.0])
    s = NurbsSurface(rng.normal(size=(5, 5, 3)), rng.uniform(0.3, 3.0, (5, 5)), ku, kv, 2, 3)
    Pw = np.concatenate([s.control_points * s.weights[:, :, None], s.weights[:, :, None]], axis=2)
    ref = NdBSpline((ku, kv), Pw, (2, 3))
    edges = np.array([[0, 0], [1, 1], [0.2, 0.5], [0.55, 1.0]])
    uv = np.vstack([rng.uniform(0, 1, (300, 2)), edges])
    H = ref(uv)
    np.testing.assert_allclose(evaluate(s, uv), H[:, :3] / H[:, 3:], atol=1e-12)
    Hu, Hv = ref(uv, nu=(1, 0)), ref(uv, nu=(0, 1))
    S, Su, Sv = evaluate_derivatives(s, uv)
    np.testing.assert_allclose(Su, (Hu[:, :3] - Hu[:, 3:] * S) / H[:, 3:], atol=1e-9)
    np.testing.assert_allclose(Sv, (Hv[:, :3] - Hv[:, 3:] * S) / H[:, 3:], atol=1e-9)
