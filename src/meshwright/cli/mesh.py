"""``meshwright mesh ...``: meshing strategies and surface editing commands."""

from __future__ import annotations

import typer

from meshwright.cli import (
    mesh_adaptive,
    mesh_delaunay,
    mesh_edit,
    mesh_hull,
    mesh_poisson,
    mesh_remesh,
    mesh_repair,
)

app = typer.Typer(
    help="Mesh point clouds (delaunay, grid, resample, adaptive, nodal, poisson, bpa), photos "
    "(hull: visual hull) and edit meshes (fill-holes, despike, smooth, decimate, remesh, "
    "repair).",
    no_args_is_help=True,
)
mesh_delaunay.register(app)
mesh_adaptive.register(app)
mesh_poisson.register(app)
mesh_edit.register(app)
mesh_remesh.register(app)
mesh_repair.register(app)
mesh_hull.register(app)
