"""Texel colours interpolated from the vertices' visibility (the fast baking path) against
the exact per-texel path, on seed 002's set-up."""

from __future__ import annotations

import numpy as np

from meshwright.texture.atlas import ensure_uvs, texel_samples
from meshwright.texture.blend import blend, blend_weights
from meshwright.texture.colours import sample_colours
from meshwright.texture.radiometric import apply_radiometric, radiometric_gains
from meshwright.texture.samples import vertex_samples
from meshwright.texture.texel_colours import texel_colours_from_vertices
from meshwright.texture.visibility import visibility
from tests.texture.truth import seed_setup


def test_interpolated_texel_colours_match_the_exact_path() -> None:
    _, mesh, photos = seed_setup()
    bare = mesh.replace(vertex_colors=None)
    vis = visibility(bare, photos.cameras, vertex_samples(bare))
    weights = blend_weights(vis, "smooth")
    radio = radiometric_gains(sample_colours(photos.images, vis), weights)
    with_uvs, _ = ensure_uvs(bare, texture_size=512)
    texels = texel_samples(with_uvs, 512)
    fast, seen_fast = texel_colours_from_vertices(
        with_uvs, texels, vis.pixels, weights, photos.images, radio=radio
    )
    vt = visibility(with_uvs, photos.cameras, texels.samples)
    exact, seen_exact = blend(
        apply_radiometric(sample_colours(photos.images, vt), radio), blend_weights(vt, "smooth")
    )
    both = seen_fast & seen_exact
    # the fast path drops texels of faces with a corner of weight 0 (the mesh rim): filled later
    assert both.mean() > 0.9 and 0 <= seen_exact.mean() - seen_fast.mean() < 0.06
    diff = np.abs(fast[both] - exact[both])
    assert np.sqrt(np.mean(diff**2)) < 1.0 and np.percentile(diff, 99) < 4.0  # DN
    assert np.isnan(fast[~seen_fast]).all()
    # 'best': one photo per texel, each texel's colour is one photo's corrected sample
    best, seen_best = texel_colours_from_vertices(
        with_uvs, texels, vis.pixels, blend_weights(vis, "best"), photos.images, best=True
    )
    assert seen_best.mean() > 0.9 and np.isfinite(best[seen_best]).all()
