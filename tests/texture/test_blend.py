"""Blending weights (angle, average, best, smooth) and eq. 2.17 blending, against ground truth."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from meshwright.core.errors import ValidationError
from meshwright.core.mesh import Mesh
from meshwright.synth import Ground, Scene, default_photo_cameras, default_scene, photo_set
from meshwright.texture.blend import (
    WEIGHT_MODES,
    blend,
    blend_weights,
    drop_clipped,
    smoothstep,
)
from meshwright.texture.colours import sample_colours
from meshwright.texture.fill import fill_unseen
from meshwright.texture.radiometric import apply_radiometric, radiometric_gains
from meshwright.texture.visibility import visibility
from tests.texture.truth import (
    FLAT,
    GAINS,
    TrueVisibility,
    psnr,
    seed_setup,
    true_visibility,
    visible_surface,
)


def _vis(**fields: np.ndarray) -> TrueVisibility:
    visible = fields["visible"]
    n, k = visible.shape
    base = {
        "pixels": np.zeros((n, k, 2)),
        "cos_angle": np.ones((n, k)),
        "depth": np.ones((n, k)),
        "border_distance": np.full((n, k), 100.0),
        "occlusion_distance": np.full((n, k), 64.0),
        "footprint": np.ones((n, k)),
    }
    base.update(fields)
    return TrueVisibility(**base)  # type: ignore[arg-type]


VISIBLE = np.array([[True, True, False], [True, False, True], [False, False, False]])
COS = np.array([[0.9, 0.5, 0.99], [0.2, 0.8, 0.6], [0.7, 0.7, 0.7]])
FOOT = np.array([[100.0, 300.0, 500.0], [400.0, 100.0, 100.0], [1.0, 1.0, 1.0]])


def test_smoothstep() -> None:
    x = np.array([-1.0, 0.0, 0.25, 0.5, 1.0, 2.0, np.nan])
    np.testing.assert_allclose(smoothstep(x), [0, 0, 0.15625, 0.5, 1, 1, 0])


def test_angle_weights_are_the_cosine_masked_by_visibility() -> None:
    cos = COS.copy()
    cos[0, 1] = -0.3  # back-facing but flagged visible: weight 0, never negative
    w = blend_weights(_vis(visible=VISIBLE, cos_angle=cos), "angle")
    np.testing.assert_array_equal(w, np.where(VISIBLE, np.maximum(cos, 0), 0.0))


def test_average_weights_are_one_where_visible() -> None:
    w = blend_weights(_vis(visible=VISIBLE, cos_angle=COS), "average")
    np.testing.assert_array_equal(w, VISIBLE.astype(float))


def test_best_weights_pick_the_largest_cos_times_footprint() -> None:
    w = blend_weights(_vis(visible=VISIBLE, cos_angle=COS, footprint=FOOT), "best")
    # Row 0: 0.9*100=90 vs 0.5*300=150 (photo 2 is not visible): photo 1. Row 1: 80 vs 60.
    np.testing.assert_array_equal(w, [[0, 1, 0], [1, 0, 0], [0, 0, 0]])


def test_smooth_weights_formula() -> None:
    border = np.array([[100.0, 5.0, 100.0], [10.0, 100.0, -1.0], [100.0, 100.0, 100.0]])
    occl = np.array([[64.0, 64.0, 64.0], [0.0, 64.0, 15.0], [64.0, 64.0, 64.0]])
    vis = _vis(
        visible=VISIBLE,
        cos_angle=COS,
        footprint=FOOT,
        border_distance=border,
        occlusion_distance=occl,
    )
    w = blend_weights(vis, "smooth", feather_px=20.0, edge_margin_px=0.0)
    s = smoothstep(border / 20.0) * smoothstep(occl / 20.0)
    np.testing.assert_allclose(w, np.where(VISIBLE, COS * FOOT**2 * s, 0.0))
    # The default margin: 0 within 1 px of an occlusion edge, the ramp starts there.
    wm = blend_weights(vis, "smooth")
    sm = smoothstep(border / 20.0) * smoothstep((occl - 1.0) / 20.0)
    np.testing.assert_allclose(wm, np.where(VISIBLE, COS * FOOT**2 * sm, 0.0))
    near = _vis(visible=VISIBLE, occlusion_distance=np.full((3, 3), 0.9))
    assert not blend_weights(near).any()
    assert blend_weights(near, edge_margin_px=0.5)[VISIBLE].all()
    assert w[0, 0] == pytest.approx(0.9 * 100.0**2)  # far from borders and edges: cos f^2
    assert w[0, 1] == pytest.approx(0.5 * 300.0**2 * smoothstep(np.array(0.25)))
    assert w[1, 0] == 0.0  # on an occlusion edge
    assert w[1, 2] == 0.0  # outside the image
    # feather 0: no ramps
    w0 = blend_weights(vis, "smooth", feather_px=0.0)
    np.testing.assert_allclose(w0, np.where(VISIBLE, COS * FOOT**2, 0.0))


def test_weight_errors() -> None:
    vis = _vis(visible=VISIBLE)
    with pytest.raises(ValidationError, match="`mode` must be one of smooth, angle, average, best"):
        blend_weights(vis, "median")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="`feather_px` must be a finite number >= 0 px"):
        blend_weights(vis, feather_px=-1.0)
    with pytest.raises(ValidationError, match="`edge_margin_px` must be a finite number >= 0"):
        blend_weights(vis, edge_margin_px=float("nan"))
    bad = _vis(visible=VISIBLE, cos_angle=np.ones((3, 2)))
    with pytest.raises(ValidationError, match=r"`vis.cos_angle` must have shape \(3, 3\)"):
        blend_weights(bad, "angle")


def test_blend_is_the_weighted_mean_of_eq_2_17() -> None:
    colours = np.array(
        [
            [[10.0, 20.0, 30.0], [30.0, 40.0, 50.0], [np.nan] * 3],
            [[100.0, 0.0, 0.0], [np.nan] * 3, [200.0, 0.0, 0.0]],
            [[np.nan] * 3] * 3,
        ]
    )
    weights = np.array([[1.0, 3.0, 0.0], [2.0, 0.0, 2.0], [0.0, 0.0, 0.0]])
    out, seen = blend(colours, weights)
    np.testing.assert_allclose(out[0], [25.0, 35.0, 45.0])
    np.testing.assert_allclose(out[1], [150.0, 0.0, 0.0])
    np.testing.assert_array_equal(seen, [True, True, False])
    assert np.isnan(out[2]).all()
    with pytest.raises(ValidationError, match=r"`colours` are NaN at 2 \(sample, photo\) pairs"):
        blend(colours, weights + np.array([0.0, 0.0, 1.0]))
    with pytest.raises(ValidationError, match="`weights` must be >= 0"):
        blend(colours, -weights)


def test_drop_clipped_keeps_a_clipped_colour_only_when_nothing_better_exists() -> None:
    colours = np.array(
        [
            [[255.0, 100.0, 90.0], [230.0, 90.0, 80.0], [np.nan] * 3],
            [[255.0, 100.0, 90.0], [np.nan] * 3, [np.nan] * 3],
            [[0.0, 10.0, 10.0], [5.0, 12.0, 12.0], [255.0, 255.0, 255.0]],
        ]
    )
    weights = np.array([[1.0, 0.5, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    out = drop_clipped(colours, weights)
    np.testing.assert_array_equal(out, [[0.0, 0.5, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    np.testing.assert_array_equal(weights[0], [1.0, 0.5, 0.0])  # the input is not changed


def test_smooth_blend_has_no_seam_where_a_photo_ends() -> None:
    """Samples along a line cross the right border of photo 1 at x = 50 px; photo 0 sees them
    all. The photos disagree by 20 DN. The colour may change from one sample to the next
    (1 px apart) by 10 DN with ``angle`` weights (a seam) but by less than 1.5 DN with
    ``smooth`` weights (a 20 px ramp)."""
    x = np.arange(0.0, 100.0)
    n = len(x)
    visible = np.column_stack([np.ones(n, bool), x < 50])
    border = np.column_stack([np.full(n, 100.0), 50.0 - x])
    vis = _vis(visible=visible, border_distance=border)
    colours = np.zeros((n, 2, 3))
    colours[:, 0] = 100.0
    colours[:, 1] = np.where(visible[:, 1, None], 120.0, np.nan)
    steps = {}
    for mode in ("angle", "smooth"):
        out, seen = blend(colours, blend_weights(vis, mode))
        assert seen.all()
        steps[mode] = float(np.abs(np.diff(out[:, 0])).max())
    assert steps["angle"] == pytest.approx(10.0)
    assert steps["smooth"] < 1.5


@pytest.mark.parametrize("method", ["zbuffer", "raycast"])
def test_seed_setup_psnr_per_mode_with_and_without_correction(method: str) -> None:
    """Seed 002's set-up (face, five photos, gains 0.8 to 1.2, per-photo gamma and white
    balance, flat light so that the reference photo shows the albedo), with the texture
    layer's visibility: per-vertex colour against the true albedo, after radiometric
    correction, >= 35 dB with the default weights; without correction it is lower. The
    unseen vertices (on the face's rim, 1 px from the mesh's outline in every photo) are
    filled from their neighbours; the PSNR is over all vertices."""
    _, mesh, photos = seed_setup()
    vis = visibility(mesh, photos.cameras, method=method)
    raw = sample_colours(photos.images, vis)
    truth = np.asarray(mesh.vertex_colors, dtype=float)
    radio = radiometric_gains(raw, blend_weights(vis, "smooth"))
    assert radio.problems == ()
    corrected = apply_radiometric(raw, radio)
    table = {}
    for mode in WEIGHT_MODES:
        w = blend_weights(vis, mode)
        row = []
        for colours in (raw, corrected):
            out, seen = blend(colours, w)
            filled, n_filled = fill_unseen(mesh, out, seen)
            row.append(psnr(filled, truth))
        table[mode] = (*row, n_filled)
    print(f"\nPSNR vs albedo (dB) with {method} visibility, without / with correction, filled:")
    for mode, (before, after, n_filled) in table.items():
        print(f"  {mode:8s} {before:6.2f} {after:6.2f} {n_filled:5d}")
    print(f"  rms between photos {radio.rms_before:.2f} -> {radio.rms_after:.2f} DN")
    assert table["smooth"][1] >= 35.0
    for mode in WEIGHT_MODES:
        assert table[mode][0] < table[mode][1] - 3.0
    # The default beats the seed's angle weights and the classic average / best photo.
    assert table["smooth"][1] > max(table[m][1] for m in ("angle", "average", "best"))
    assert 0 < table["smooth"][2] < 0.1 * mesh.n_vertices


def _away_from_other_parts(mesh: Mesh, distance: float) -> np.ndarray:
    """(n,) bool: the vertex is farther than ``distance`` from every vertex of another part
    (the albedo jumps where parts touch; bilinear lookup blurs that by a pixel)."""
    part = mesh.vertex_attributes["part"]
    far = np.ones(mesh.n_vertices, dtype=bool)
    for p in np.unique(part):
        others = np.flatnonzero(part != p)
        d, _ = cKDTree(mesh.vertices[part == p]).query(mesh.vertices[others])
        far[others[d < distance]] = False
    return far


@pytest.mark.parametrize("method", ["zbuffer", "raycast"])
def test_no_vertex_coloured_from_a_photo_that_cannot_see_it(method: str) -> None:
    """A self-occluding scene (a sphere and a box on the ground): with the texture layer's
    visibility, the weights are zero wherever exact ground-truth visibility is false, in
    every mode, except where two parts touch (within the depth tolerance, 2 x the median
    edge = 1 cm, of each other) and, in the modes without edge ramps, on the exact
    silhouette of the sphere. The vertices that some photo has in frame and front-facing
    but occluded (ground behind the objects) are coloured as well as the rest of the scene,
    and far better than with a visibility that ignores occlusion (which colours them from
    the occluder)."""
    full = default_scene()
    scene = Scene((Ground(radius=0.4), full.parts[2], full.parts[3]))
    mesh = visible_surface(scene, scene.mesh(0.005, ground_resolution=0.005))
    cams = default_photo_cameras(scene, n_photos=5)
    photos = photo_set(scene, cams, gains=GAINS, gammas=(1.0,) * 5, lighting=FLAT, seed=5)
    truth_vis = true_visibility(scene, mesh, cams)
    naive = true_visibility(scene, mesh, cams, occlusion=False)
    vis = visibility(mesh, cams, method=method)
    occluded = naive.visible & ~truth_vis.visible
    assert occluded.sum() > 3000  # the test needs real self-occlusion
    away = _away_from_other_parts(mesh, 0.01)
    for mode in WEIGHT_MODES:
        wrong = (blend_weights(vis, mode) > 0) & ~truth_vis.visible
        assert wrong.sum() < 10
        # Away from contacts, only exactly at a silhouette (< 1 px: the polyhedral sphere is
        # a little smaller than the true one), and never with the default weights.
        assert not (wrong & away[:, None] & (vis.occlusion_distance >= 1.0)).any()
        if mode == "smooth":
            assert not wrong[away].any()
        assert (blend_weights(naive, mode)[~truth_vis.visible] > 0).sum() > 1000
    truth = np.asarray(mesh.vertex_colors, dtype=float)
    rows = occluded.any(axis=1) & truth_vis.visible.any(axis=1) & away
    assert rows.sum() > 1000
    results = {}
    for name, v in (("visibility", vis), ("naive", naive)):
        raw = sample_colours(photos.images, v)
        corrected = apply_radiometric(raw, radiometric_gains(raw, blend_weights(v, "smooth")))
        for mode in WEIGHT_MODES:
            out, seen = blend(corrected, blend_weights(v, mode))
            assert seen[rows].mean() > 0.97
            keep = rows & seen
            results[name, mode] = psnr(out[keep], truth[keep])
    print(f"\nPSNR (dB) of the vertices hidden from some photo, {method} vs occlusion-blind:")
    for mode in WEIGHT_MODES:
        print(f"  {mode:8s} {results['visibility', mode]:6.2f} {results['naive', mode]:6.2f}")
    for mode in WEIGHT_MODES:
        assert results["visibility", mode] > 32.0
        assert results["naive", mode] < results["visibility", mode] - 7.0
