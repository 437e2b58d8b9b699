"""``meshwright stereo ...``: binocular stereo: rectify, disparity, the pipeline."""

from __future__ import annotations

import typer

from meshwright.cli import stereo_disparity, stereo_rectify, stereo_run

app = typer.Typer(
    help="Binocular stereo: rectify a pair, compute disparities, run the whole pipeline.",
    no_args_is_help=True,
)
stereo_rectify.register(app)
stereo_disparity.register(app)
stereo_run.register(app)
