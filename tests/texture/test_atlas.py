"""UV atlases (input UVs or xatlas), texel samples and texture baking: exact fill rule,
reproduction of a real texture, no chart overlap, padding against seams, OBJ/GLB round trips."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

import meshwright.io
from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.io._images import decode_texture
from meshwright.synth import default_scene
from meshwright.texture.atlas import (
    TexelSamples,
    bake_texture,
    ensure_uvs,
    sample_texture,
    texel_samples,
    texel_uvs,
    texel_vertex_colours,
    uv_charts,
    uv_claims,
    uv_problem,
    xatlas_uvs,
)
from meshwright.texture.bake import dilate_colours

MAGENTA = (255, 0, 255)


# -- helpers ----------------------------------------------------------------------------------
def _spot(data_dir: Path) -> Mesh:
    folder = data_dir / "meshes" / "spot_textured"
    mesh = meshwright.io.load(folder / "spot_triangulated.obj")
    texture = decode_texture((folder / "spot_texture.png").read_bytes(), path=None)
    return mesh.replace(texture=texture, meta={})


@pytest.fixture(scope="module")
def scene_atlas() -> tuple[Mesh, Mesh]:
    """The synthetic scene mesh (no UVs) and the same mesh with xatlas UVs for 1024 texels."""
    mesh = default_scene().mesh(0.004)
    return mesh, xatlas_uvs(mesh, texture_size=1024)


def _grid(n: int, size: int, *, jitter: float, seed: int = 0) -> Mesh:
    """An n x n vertex grid over the unit square, UVs = xy; inner vertices moved by up to
    ``jitter`` texels and every 3rd one snapped onto a texel centre (ties for the fill rule)."""
    rng = np.random.default_rng(seed)
    g = np.linspace(0.0, 1.0, n)
    xy = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    inner = (xy > 0).all(axis=1) & (xy < 1).all(axis=1)
    xy[inner] += rng.uniform(-jitter, jitter, (int(inner.sum()), 2)) / size
    snap = np.flatnonzero(inner)[::3]
    xy[snap] = (np.floor(xy[snap] * size) + 0.5) / size
    faces = []
    for i in range(n - 1):
        for j in range(n - 1):
            a = i * n + j
            faces += (
                [[a, a + 1, a + n + 1], [a, a + n + 1, a + n]]
                if (i + j) % 2
                else [[a, a + 1, a + n], [a + 1, a + n + 1, a + n]]
            )
    f = np.array(faces)
    verts = np.column_stack([xy, np.zeros(len(xy))])
    return Mesh(verts, f, uvs=xy[f])


# -- fill rule --------------------------------------------------------------------------------
@pytest.mark.parametrize("jitter", [0.0, 0.4])
def test_every_texel_centre_of_a_tiling_is_claimed_exactly_once(jitter: float) -> None:
    size = 64
    mesh = _grid(9, size, jitter=jitter)  # grid lines and snapped vertices lie on texel centres
    claims = uv_claims(mesh, size)
    assert claims.min() == 1 and claims.max() == 1
    texels = texel_samples(mesh, size)
    assert len(texels) == size * size and texels.covered.all()
    assert len(np.unique(texels.ij[:, 0] * size + texels.ij[:, 1])) == size * size
    # the point of each texel is its texel centre (the mesh lies in the UV plane)
    np.testing.assert_allclose(texels.samples.points[:, :2], texel_uvs(texels), atol=1e-12)
    np.testing.assert_allclose(texels.samples.area.sum(), 1.0)
    np.testing.assert_allclose(np.abs(texels.samples.normals[:, 2]), 1.0)


def test_a_fan_around_a_texel_centre_claims_it_once() -> None:
    size = 16
    centre = np.array([(7 + 0.5) / size, 1 - (7 + 0.5) / size])
    angles = np.linspace(0, 2 * np.pi, 7)[:-1] + 0.3
    ring = centre + 0.2 * np.column_stack([np.cos(angles), np.sin(angles)])
    uv2 = np.vstack([centre, ring])
    faces = np.array([[0, 1 + k, 1 + (k + 1) % 6] for k in range(6)])
    mesh = Mesh(np.column_stack([uv2, np.zeros(7)]), faces, uvs=uv2[faces])
    claims = uv_claims(mesh, size)
    assert claims[7, 7] == 1 and claims.max() == 1


def test_tiny_faces_get_their_centroid_texel() -> None:
    uv = np.array(
        [[[0.50, 0.50], [0.51, 0.50], [0.50, 0.51]], [[0.1, 0.1], [0.9, 0.1], [0.1, 0.9]]]
    )
    mesh = Mesh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]]), [[0, 1, 2], [0, 1, 2]], uvs=uv)
    texels = texel_samples(mesh, 8)  # face 0 spans 0.08 texel: no centre inside
    lonely = ~texels.covered
    assert texels.samples.face[lonely].tolist() == [0]
    centroid = uv[0].mean(axis=0)
    assert texels.ij[lonely].tolist() == [[int((1 - centroid[1]) * 8), int(centroid[0] * 8)]]
    np.testing.assert_allclose(texels.samples.points[lonely], [[1 / 3, 1 / 3, 0]])
    np.testing.assert_allclose(texels.samples.area[lonely], [0.5])  # the whole face
    np.testing.assert_allclose(texels.samples.area.sum(), 2 * 0.5)


# -- the real textured mesh -------------------------------------------------------------------
def test_spot_keeps_its_uvs_and_bakes_its_own_texture(data_dir: Path) -> None:
    spot = _spot(data_dir)
    assert uv_problem(spot) is None
    with pytest.warns(UserWarning, match=r"12 UV corners lie outside \[0, 1\] \(by up to 0\.05"):
        kept, source = ensure_uvs(spot, texture_size=1024)
    assert source == "input" and kept is spot
    texels = texel_samples(spot, 1024)
    assert texels.size == (1024, 1024)
    assert np.array_equal(np.unique(texels.samples.face), np.arange(spot.n_faces))
    claims = uv_claims(spot, 1024)
    assert claims.max() == 1  # spot's charts do not overlap
    np.testing.assert_allclose(texels.samples.area.sum(), spot.area(), rtol=1e-12)
    # texels lie where their barycentrics put them, in UV and in 3D
    face = texels.samples.face
    cov = texels.covered
    bary_uv = np.einsum("nk,nkd->nd", texels.barycentric, spot.uvs[face])
    np.testing.assert_allclose(bary_uv[cov], texel_uvs(texels)[cov], atol=1e-9)
    bary_xyz = np.einsum("nk,nkd->nd", texels.barycentric, spot.triangles()[face])
    np.testing.assert_allclose(bary_xyz, texels.samples.points, atol=1e-12)
    assert (texels.barycentric[cov] >= 0).all()
    # the texture sampled at the texel centres, baked: the input texture inside the charts
    colours = sample_texture(spot.texture, texel_uvs(texels))
    image = bake_texture(texels, colours, np.ones(len(texels), bool))
    chart = claims > 0
    assert np.abs(image[chart].astype(int) - spot.texture[chart]).max() <= 1


def _smooth_colours(points: np.ndarray) -> np.ndarray:
    """A colour that varies smoothly over the surface (so a fill error is measurable)."""
    return 127.5 + 100 * np.sin(np.column_stack([12 * points[:, 0], 15 * points[:, 1] + 1,
                                                 9 * points[:, 2] + 2]))  # fmt: skip


def test_bake_fills_holes_from_their_chart_and_with_a_fill_colour(data_dir: Path) -> None:
    spot = _spot(data_dir)
    texels = texel_samples(spot, 512)
    points = texels.samples.points
    truth = _smooth_colours(points)
    seen = np.random.default_rng(1).random(len(texels)) > 0.2  # speckled holes
    image = bake_texture(texels, truth, seen)
    ij = texels.ij
    got = image[ij[:, 0], ij[:, 1]].astype(float)
    err = np.abs(got - truth).max(axis=1)
    assert err[seen & texels.covered].max() <= 0.5 + 1e-4  # seen texels: exact (float32)
    hole = ~seen & texels.covered
    # holes: filled from their neighbours, a few DN from the truth at 512 texels
    assert np.median(err[hole]) < 1.5 and np.percentile(err[hole], 90) < 4
    # a fill colour paints exactly the unseen chart texels
    filled = bake_texture(texels, truth, seen, fill_colour=(10, 200, 30))
    seen_px = np.zeros(texels.size, bool)
    seen_px[ij[seen, 0], ij[seen, 1]] = True  # (a tiny face's sample may share a texel)
    lone = hole & ~seen_px[ij[:, 0], ij[:, 1]]
    assert lone.sum() > 0.9 * hole.sum()
    assert (filled[ij[lone, 0], ij[lone, 1]] == [10, 200, 30]).all()
    assert (filled[ij[seen, 0], ij[seen, 1]] == image[ij[seen, 0], ij[seen, 1]]).all()
    # NaN colours count as unseen
    nan = truth.copy()
    nan[~seen] = np.nan
    np.testing.assert_array_equal(bake_texture(texels, nan, np.ones(len(texels), bool)), image)


def test_a_chart_nothing_saw_gets_the_nearest_seen_colour_on_the_surface(data_dir: Path) -> None:
    spot = _spot(data_dir)
    texels = texel_samples(spot, 512)
    points = texels.samples.points
    truth = _smooth_colours(points)
    chart = texels.face_chart[texels.samples.face]
    biggest = np.bincount(chart).argmax()
    seen = chart != biggest
    image = bake_texture(texels, truth, seen)
    todo = ~seen & texels.covered
    got = image[texels.ij[todo, 0], texels.ij[todo, 1]].astype(float)
    primary = seen & texels.covered
    _, nearest = cKDTree(points[primary]).query(points[todo])
    want = np.clip(np.rint(truth[primary][nearest]), 0, 255)
    assert np.mean(np.abs(got - want).max(axis=1) <= 1) > 0.95
    # and it differs from filling with the chart's own (unknown) colours: the test can fail
    assert np.median(np.abs(got - truth[todo]).max(axis=1)) > 5


def _corner_lookups(mesh: Mesh, image: np.ndarray, level: int) -> np.ndarray:
    """Bilinear lookups at every face's three UV corners, in mip level ``level``."""
    mip = image.astype(np.float64)
    for _ in range(level):  # 2 x 2 box filter, as GPU mip chains are built
        h, w = mip.shape[0] // 2 * 2, mip.shape[1] // 2 * 2
        mip = 0.25 * (mip[0:h:2, 0:w:2] + mip[1:h:2, 0:w:2] + mip[0:h:2, 1:w:2] + mip[1:h:2, 1:w:2])
    uvs = mesh.uvs
    inside = ((uvs >= 0) & (uvs <= 1)).all(axis=(1, 2))
    return sample_texture(mip, uvs[inside].reshape(-1, 2))


@pytest.mark.parametrize("source", ["input", "xatlas"])
def test_padding_keeps_background_out_of_bilinear_and_mip_lookups(
    data_dir: Path, source: str, scene_atlas: tuple[Mesh, Mesh]
) -> None:
    mesh = _spot(data_dir) if source == "input" else scene_atlas[1]
    texels = texel_samples(mesh, 1024)
    colour = np.tile([10.0, 200.0, 30.0], (len(texels), 1))
    every = np.ones(len(texels), bool)
    padded = bake_texture(texels, colour, every, padding=4, background=MAGENTA)
    assert (padded == MAGENTA).all(axis=2).any()  # there is background to keep out
    for level in (0, 1):
        lookups = _corner_lookups(mesh, padded, level)
        np.testing.assert_allclose(lookups, np.tile([10, 200, 30], (len(lookups), 1)), atol=1e-9)
    # without padding the background leaks in at the chart borders (the check can fail)
    bare = bake_texture(texels, colour, every, padding=0, background=MAGENTA)
    leaked = np.abs(_corner_lookups(mesh, bare, 0) - [10, 200, 30]).max(axis=1) > 1
    assert leaked.mean() > 0.05


def test_dilation_averages_known_neighbours() -> None:
    image = np.zeros((5, 5, 3), np.float32)
    known = np.zeros((5, 5), bool)
    image[2, 1], image[2, 3] = 10.0, 30.0
    known[2, 1] = known[2, 3] = True
    out, done = dilate_colours(image, known, 1)
    assert out[2, 2, 0] == 20.0 and out[1, 0, 0] == 10.0 and out[1, 4, 0] == 30.0
    assert done.sum() == 2 * 9 - 3  # two 3 x 3 blocks sharing a column
    allowed = np.zeros((5, 5), bool)
    allowed[2] = True
    out, done = dilate_colours(image, known, 3, allowed=allowed)
    assert done.sum() == 5 and out[2, 0, 0] == 10.0 and out[2, 4, 0] == 30.0
    # labels: colours spread only inside their own label; None: until all is reached
    labels = np.zeros((5, 5), np.int64)
    labels[:, 3:] = 1
    out, done = dilate_colours(image, known, None, labels=labels)
    assert done.all() and (out[:, :3, 0] == 10.0).all() and (out[:, 3:, 0] == 30.0).all()


# -- xatlas -----------------------------------------------------------------------------------
def test_xatlas_atlas_of_the_scene_mesh(scene_atlas: tuple[Mesh, Mesh]) -> None:
    mesh, atlas = scene_atlas
    assert mesh.uvs is None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        again, source = ensure_uvs(atlas, texture_size=1024)  # a clean atlas is kept silently
    assert source == "input" and again is atlas
    # the original vertices and faces, per-corner UVs in [0, 1]
    np.testing.assert_array_equal(atlas.vertices, mesh.vertices)
    np.testing.assert_array_equal(atlas.faces, mesh.faces)
    np.testing.assert_array_equal(atlas.face_attributes["part"], mesh.face_attributes["part"])
    assert atlas.uvs.shape == (mesh.n_faces, 3, 2)
    assert atlas.uvs.min() >= 0 and atlas.uvs.max() <= 1
    info = atlas.meta["uv_atlas"]
    assert info["charts"] > 1 and info["pieces"] == 8
    chart_share = float((uv_claims(atlas, 1024) > 0).mean())
    assert 0.45 < chart_share < 1
    np.testing.assert_allclose(info["utilization"], chart_share, atol=0.01)
    assert info["padding_texels"] >= 4
    # seams: some vertices carry several UVs (xatlas split them), most carry one
    corner_uv = atlas.uvs.reshape(-1, 2)
    pairs = np.unique(np.column_stack([atlas.faces.reshape(-1, 1), corner_uv]), axis=0)
    split = len(pairs) - mesh.n_vertices
    assert 0 < split < 0.2 * mesh.n_vertices
    # charts do not overlap: every texel centre is claimed by at most one face
    claims = uv_claims(atlas, 1024)
    assert claims.max() == 1
    # the parametrisation follows the surface: UV/3D area ratio nearly constant (a wrong
    # vertex mapping would scramble it), one orientation in each chart (no flipped faces)
    e1 = atlas.uvs[:, 1] - atlas.uvs[:, 0]
    e2 = atlas.uvs[:, 2] - atlas.uvs[:, 0]
    signed = 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    ratio = np.abs(signed) / mesh.face_areas()
    assert np.mean(np.abs(np.log(ratio / np.median(ratio))) < np.log(2)) > 0.95
    labels = uv_charts(atlas)
    assert labels.max() + 1 >= info["charts"]  # (a chart may be in several pieces' pieces)
    positive = np.bincount(labels, weights=signed > 0, minlength=labels.max() + 1)
    total = np.bincount(labels, minlength=labels.max() + 1)
    assert ((positive == 0) | (positive == total)).all()
    # every face gets texels; the areas add up to the surface area
    texels = texel_samples(atlas, 1024)
    assert np.array_equal(np.unique(texels.samples.face), np.arange(mesh.n_faces))
    np.testing.assert_allclose(texels.samples.area.sum(), mesh.area(), rtol=1e-12)


def test_texel_points_and_normals_match_the_analytic_scene(
    scene_atlas: tuple[Mesh, Mesh],
) -> None:
    mesh, atlas = scene_atlas
    scene = default_scene()
    texels = texel_samples(atlas, 512)
    labels = mesh.face_attributes["part"][texels.samples.face]
    truth = scene.normals(texels.samples.points, labels=labels)
    cos = np.einsum("nd,nd->n", truth, texels.samples.normals)
    assert np.median(np.degrees(np.arccos(np.clip(cos, -1, 1)))) < 1.0
    # vertex colours interpolated at the texels: closer to the scene's albedo at the texel
    # points than the colour of the nearest vertex (the albedo varies within a face)
    true_albedo = scene.albedo(texels.samples.points, labels=labels).astype(float)
    err = np.abs(texel_vertex_colours(mesh, texels, mesh.vertex_colors) - true_albedo).mean()
    _, nearest = cKDTree(mesh.vertices).query(texels.samples.points)
    err_nearest = np.abs(mesh.vertex_colors[nearest] - true_albedo).mean()
    assert err < 0.9 * err_nearest


# -- UV checks ---------------------------------------------------------------------------------
def test_unusable_input_uvs_are_replaced_with_a_note(data_dir: Path) -> None:
    spot = _spot(data_dir)
    tiled = spot.replace(uvs=spot.uvs * 3.0)
    assert uv_problem(tiled) == (
        "92.8 % of the UV area lies outside [0, 1] (the UVs span -0.157 to 3)"
    )
    overlapping = spot.replace(uvs=np.tile(spot.uvs[:1], (spot.n_faces, 1, 1)))
    assert "the mesh's UV charts overlap (100.0 % of the covered texels" in uv_problem(overlapping)
    flat = spot.replace(uvs=np.zeros_like(spot.uvs))
    assert uv_problem(flat) == "the mesh's UVs are degenerate (zero UV area)"
    mirrored = spot.uvs.copy()
    mirrored[: spot.n_faces // 2] = spot.uvs[spot.n_faces // 2 : 2 * (spot.n_faces // 2)]
    assert "overlap" in uv_problem(spot.replace(uvs=mirrored))
    with pytest.warns(UserWarning, match=r"outside \[0, 1\].*: made a new UV atlas with xatlas"):
        remade, source = ensure_uvs(tiled, texture_size=512)
    assert source == "xatlas" and remade.texture is None
    assert uv_claims(remade, 512).max() == 1
    np.testing.assert_array_equal(remade.faces, spot.faces)


def test_errors(data_dir: Path) -> None:
    spot = _spot(data_dir)
    with pytest.raises(ValidationError, match=r"the mesh has no UVs: make an atlas first"):
        texel_samples(spot.replace(uvs=None, texture=None), 256)
    with pytest.raises(DegenerateGeometryError, match="the mesh has no faces"):
        ensure_uvs(Mesh(np.zeros((3, 3)), np.zeros((0, 3), int)))
    with pytest.raises(DegenerateGeometryError, match="no face with non-zero area"):
        xatlas_uvs(Mesh(np.zeros((3, 3)), [[0, 1, 2]]))
    with pytest.raises(ValidationError, match="`size` must be >= 1, got 0"):
        texel_samples(spot, 0)
    texels = texel_samples(spot, 64)
    n = len(texels)
    with pytest.raises(ValidationError, match=rf"`colours` must have shape \({n}, 3\)"):
        bake_texture(texels, np.zeros((n, 4)), np.ones(n, bool))
    with pytest.raises(ValidationError, match=rf"`seen` must have shape \({n},\)"):
        bake_texture(texels, np.zeros((n, 3)), np.ones(n + 1, bool))
    with pytest.raises(ValidationError, match="`padding` must be an integer >= 0, got -1"):
        bake_texture(texels, np.zeros((n, 3)), np.ones(n, bool), padding=-1)
    with pytest.raises(ValidationError, match=r"`fill_colour` must be three values in 0\.\.255"):
        bake_texture(texels, np.zeros((n, 3)), np.zeros(n, bool), fill_colour=(300, 0, 0))
    with pytest.raises(ValidationError, match="`ij` must index a 8 x 8 texture"):
        TexelSamples(texels.samples, texels.ij, (8, 8))
    with pytest.warns(UserWarning, match="no texel has a colour: the texture is filled with grey"):
        grey = bake_texture(texels, np.zeros((n, 3)), np.zeros(n, bool))
    assert (grey == 128).all()


# -- round trips through the writers ----------------------------------------------------------
@pytest.mark.parametrize("suffix", [".obj", ".glb"])
def test_baked_atlas_round_trips(
    tmp_path: Path, suffix: str, scene_atlas: tuple[Mesh, Mesh]
) -> None:
    mesh, atlas = scene_atlas
    texels = texel_samples(atlas, 256)
    colours = texel_vertex_colours(mesh, texels, mesh.vertex_colors)
    image = bake_texture(texels, colours, np.ones(len(texels), bool))
    textured = atlas.replace(texture=image, vertex_colors=None, meta={})
    meshwright.io.save(textured, tmp_path / f"textured{suffix}")
    back = meshwright.io.load(tmp_path / f"textured{suffix}")
    assert back.n_faces == mesh.n_faces
    np.testing.assert_array_equal(back.texture, image)
    np.testing.assert_allclose(back.triangles(), textured.triangles(), atol=1e-6)
    np.testing.assert_allclose(back.uvs, textured.uvs, atol=1e-6)
    if suffix == ".obj":
        assert (tmp_path / "textured.mtl").exists() and (tmp_path / "textured.png").exists()
        np.testing.assert_array_equal(back.uvs, textured.uvs)
    # what a viewer shows: the texture looked up at the face centres = the baked colours
    centres = back.uvs.mean(axis=1)
    want = sample_texture(image, textured.uvs.mean(axis=1))
    np.testing.assert_allclose(sample_texture(back.texture, centres), want, atol=0.5)


def test_invalid_xatlas_charts_are_split_down_to_one_chart_per_face(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import meshwright.texture.atlas_uv as atlas_module

    mesh = default_scene().mesh(0.02)
    monkeypatch.setattr(atlas_module, "_charts_valid", lambda *_: False)
    split = xatlas_uvs(mesh, texture_size=512, piece_faces=200)
    info = split.meta["uv_atlas"]
    assert info["charts"] == mesh.n_faces and info["pieces_split_again"] > 0
    assert uv_claims(split, 512).max() == 1
    # every face keeps its shape: UV area proportional to the 3D area
    e1 = split.uvs[:, 1] - split.uvs[:, 0]
    e2 = split.uvs[:, 2] - split.uvs[:, 0]
    ratio = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]) / mesh.face_areas()
    np.testing.assert_allclose(ratio, np.median(ratio), rtol=1e-6)
