"""surface: meshing strategies, editing, NURBS and quality measures."""

from meshwright.surface.depth_grid import depth_frame_to_mesh

__all__ = ["depth_frame_to_mesh"]
