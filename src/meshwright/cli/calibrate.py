"""``meshwright calibrate ...``: camera calibration commands (chessboard, stereo, DLT)."""

from __future__ import annotations

import typer

from meshwright.cli import calibrate_board, calibrate_dlt

app = typer.Typer(
    help="Calibrate cameras: chessboard / circle grid (mono, stereo) or DLT from control points.",
    no_args_is_help=True,
)
calibrate_board.register(app)
calibrate_dlt.register(app)
