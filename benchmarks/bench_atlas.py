"""UV atlas, texel rasterisation and texture baking at seed 002's scale.

Run: ``.venv/bin/python benchmarks/bench_atlas.py [RESOLUTION]`` (default 0.00105 m: ~247k
vertices, ~493k triangles of meshwright.synth's default scene; seed 002's face scan has 261,760
vertices and ~485k triangles). Prints the wall time of :func:`meshwright.texture.atlas.xatlas_uvs`
(pieces, charts, utilisation), then the best-of-3 wall time of
:func:`~meshwright.texture.atlas.texel_samples` and :func:`~meshwright.texture.atlas.bake_texture`
(every texel seen; 10 % of the texels unseen, filled from their chart) at 2048 and 4096 texels,
and checks that no texel is claimed by two faces.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np


def best_of(fn: Callable[[], Any], repeat: int = 3) -> tuple[float, Any]:
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main() -> None:
    from meshwright.synth.scene import default_scene
    from meshwright.texture.atlas import bake_texture, texel_samples, uv_claims, xatlas_uvs

    res = float(sys.argv[1]) if len(sys.argv) > 1 else 0.00105
    mesh = default_scene().mesh(res)
    print(f"mesh: {mesh.n_vertices} vertices, {mesh.n_faces} triangles")
    t0 = time.perf_counter()
    atlas = xatlas_uvs(mesh, texture_size=4096)
    info = atlas.meta["uv_atlas"]
    print(
        f"  xatlas_uvs (4096)      {time.perf_counter() - t0:6.2f} s  ({info['pieces']} pieces, "
        f"{info['charts']} charts, {info['utilization']:.0%} of the texture covered, gaps "
        f"{info['padding_texels']:.1f} texels, charting {info['seconds_charts']:.2f} s)"
    )
    small = texel_samples(atlas, 64)  # compile the kernels
    bake_texture(small, np.zeros((len(small), 3)), np.ones(len(small), bool))
    for size in (2048, 4096):
        t, texels = best_of(lambda s=size: texel_samples(atlas, s))  # type: ignore[misc]
        print(f"  texel_samples {size}     {t:6.3f} s  ({len(texels)} texels)")
        colours = np.full((len(texels), 3), 128.0)
        for what, seen in (
            ("every texel seen", np.ones(len(texels), bool)),
            ("10 % unseen", np.random.default_rng(0).random(len(texels)) > 0.1),
        ):
            t, _ = best_of(lambda s=seen, x=texels, c=colours: bake_texture(x, c, s))  # type: ignore[misc]
            print(f"  bake_texture {size}      {t:6.3f} s  ({what})")
        del texels
    claims = uv_claims(atlas, 4096)
    print(f"  texels claimed by two faces at 4096: {int((claims > 1).sum())}")


if __name__ == "__main__":
    main()
