"""``meshwright stereo disparity``: disparity map of a rectified pair, written as PFM.

The command parses options, refuses a maximum disparity of the image width or more and SGBM
settings whose estimated memory exceeds the budget (``--memory``;
:func:`meshwright.stereo.sgm.check_sgbm_resources`) before matching, calls
:func:`meshwright.stereo.refine.stereo_disparity`, writes the left-view disparity atomically as
float32 PFM with ``+inf`` for invalid pixels and OUT-stem.metrics.json beside it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from meshwright.cli import common
from meshwright.core import progress
from meshwright.core.errors import ValidationError

_METHOD_HELP = (
    "Refinement: wls (default), fgs, wmf, bilateral, fill (hole filling only), or "
    "joint-bilateral (colour-weighted average of the reliable neighbours, not dense)."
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
        from meshwright.stereo.sgm import (
            MODES,
            check_disparity_limit,
            check_sgbm_resources,
            derive_sgm_params,
        )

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
        params = None
        if max_disparity is not None:
            option = f"--max-disparity {max_disparity}"
            check_disparity_limit(left_img.shape[1], max_disparity, option="--max-disparity")
            params = derive_sgm_params(
                left_img,
                right_img,
                max_disparity=max_disparity,
                mode=mode,  # type: ignore[arg-type]
            )
            check_sgbm_resources(
                left_img.shape,
                params,
                option=option if mode == "3way" else f"{option} --mode {mode}",
            )
        with progress.status("semi-global matching and refinement"):
            result = stereo_disparity(
                left_img,
                right_img,
                params=params,
                mode=mode,  # type: ignore[arg-type]
                refine=None if no_refine else method,  # type: ignore[arg-type]
            )
        write_disparity_pfm(out, result.disparity)
        p = result.raw.params
        density = float(np.isfinite(result.disparity).mean())
        reliable = float(result.masks.reliable.mean())
        common.write_output_metrics(
            out,
            "disparity",
            {
                "min_disparity": p.min_disparity,
                "max_disparity": p.min_disparity + p.num_disparities - 1,
                "num_disparities": p.num_disparities,
                "block_size": p.block_size,
                "mode": p.mode,
                "refine": None if no_refine else method,
                "reliable_share": reliable,
                "density": density,
                "width": int(left_img.shape[1]),
                "height": int(left_img.shape[0]),
            },
            command_name="stereo disparity",
        )
        info(
            f"disparities {p.min_disparity}..{p.min_disparity + p.num_disparities - 1} px, "
            f"block {p.block_size}, reliable {reliable:.1%}, density {density:.1%}"
        )
        info(f"wrote {out}")
