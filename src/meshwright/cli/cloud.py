"""``meshwright cloud ...``: point cloud processing commands (crop, downsample, denoise,
segment, normals, fit, merge, transform, icp)."""

from __future__ import annotations

import typer

from meshwright.cli import cloud_filters, cloud_fit, cloud_register, cloud_structure

app = typer.Typer(
    help="Process point clouds: crop, downsample, denoise, segment, normals, fit, merge, "
    "transform, icp.",
    no_args_is_help=True,
)
cloud_filters.register(app)
cloud_structure.register(app)
cloud_fit.register(app)
cloud_register.register(app)
