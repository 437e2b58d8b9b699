"""``meshwright stereo disparity``: disparity map of a rectified pair, written as PFM.

The command parses options, calls :func:`meshwright.stereo.refine.stereo_disparity` and writes
the left-view disparity atomically as float32 PFM with ``+inf`` for invalid pixels.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from meshwright.cli import common
from meshwright.core.errors import ValidationError

_METHOD_HELP = (
    "Refinement: wls (default), fgs, wmf, bilateral, fill (hole filling only), or seed "
    "(eq. 8 joint bilateral, not dense)."
)
_MODE_HELP = "SGBM path mode: 3way (default), hh (8 paths, slower), sgbm, hh4."


def register(app: typer.Typer) -> None:
    """Add the ``disparity`` command to ``app`` (the ``stereo`` sub-app)."""

    @common.command(app, "disparity", unit=False)
    def disparity_command(
        left: Annotated[Path, typer.Argument(help="Rectified left image (PNG, JPEG, ...).")],
        right: Annotated[Path, typer.Argument(help="Rectified right image, same size.")],
        out: Annotated[Path, typer.Option("--out", help="Output PFM (float32, inf = invalid).")],
        max_disparity: Annotated[
            int | None,
            typer.Option(
                "--max-disparity",
                min=1,
                help="Largest disparity searched, px (default: estimated from the images).",
            ),
        ] = None,
        no_refine: Annotated[
            bool,
            typer.Option(
                "--no-refine",
                help="Write the matcher's map after the reliability tests (holes = inf).",
            ),
        ] = False,
        method: Annotated[str, typer.Option("--method", help=_METHOD_HELP)] = "wls",
        mode: Annotated[str, typer.Option("--mode", help=_MODE_HELP)] = "3way",
    ) -> None:
        """Disparity map of a rectified pair (left view, px) by SGBM + checks + refinement."""
        from meshwright.core.progress import info
        from meshwright.io._images import read_texture
        from meshwright.io.pfm import write_disparity_pfm
        from meshwright.stereo.refine import METHODS, stereo_disparity
        from meshwright.stereo.sgm import MODES

        if method not in METHODS:
            raise ValidationError(f"--method must be one of {', '.join(METHODS)}, got {method!r}")
        if mode not in MODES:
            raise ValidationError(f"--mode must be one of {', '.join(MODES)}, got {mode!r}")
        left_img, right_img = read_texture(left), read_texture(right)
        if left_img.shape != right_img.shape:
            raise ValidationError(
                f"{left} is {left_img.shape[1]}x{left_img.shape[0]} but {right} is "
                f"{right_img.shape[1]}x{right_img.shape[0]}: a rectified pair has one size"
            )
        result = stereo_disparity(
            left_img,
            right_img,
            max_disparity=max_disparity,
            mode=mode,  # type: ignore[arg-type]
            refine=None if no_refine else method,  # type: ignore[arg-type]
        )
        write_disparity_pfm(out, result.disparity)
        p = result.raw.params
        density = float(np.isfinite(result.disparity).mean())
        info(
            f"disparities {p.min_disparity}..{p.min_disparity + p.num_disparities - 1} px, "
            f"block {p.block_size}, reliable {result.masks.reliable.mean():.1%}, "
            f"density {density:.1%}"
        )
        info(f"wrote {out}")
