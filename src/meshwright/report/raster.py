"""Software rasteriser of the report renders: z-buffered triangles and point splats.

The fallback of :mod:`meshwright.report.render` when no OpenGL (EGL) context can be made. The
rasteriser itself lives in :mod:`meshwright.geometry.raster` (the texture layer's visibility
tests use the same z-buffer); this module keeps the names the report code imports.
"""

from __future__ import annotations

from meshwright.geometry.raster import (
    Fragments,
    clip_to_window,
    rasterize_points,
    rasterize_triangles,
)

__all__ = ["Fragments", "clip_to_window", "rasterize_points", "rasterize_triangles"]
