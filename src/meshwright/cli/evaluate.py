"""``meshwright evaluate``: accuracy of results against ground truth.

``stereo`` scores a disparity PFM against a ground-truth disparity (bad-1/2/4 with holes
counted as bad, density, RMS), prints the table and writes it as JSON, atomically.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from meshwright.cli import common

app = typer.Typer(
    help="Evaluate results against ground truth.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


@common.command(app, "stereo", unit=False, out=None, outputs=("json_out",))
def stereo_command(
    disparity: Annotated[Path, typer.Argument(help="Estimated disparity PFM (inf = none).")],
    gt: Annotated[Path, typer.Argument(help="Ground truth: PGM/PNG (value = d * scale) or PFM.")],
    gt_scale: Annotated[
        float,
        typer.Option(
            "--gt-scale", help="Divisor of the stored GT values (tsukuba 16, venus 8, aloe 1)."
        ),
    ],
    json_out: Annotated[Path, typer.Option("--json", help="Write the scores here (JSON).")],
    mask: Annotated[
        Path | None,
        typer.Option("--mask", help="Non-occlusion mask image (255 = non-occluded)."),
    ] = None,
) -> None:
    """bad-1, bad-2, bad-4 (holes count as bad), density and RMS (px) of a disparity map."""
    from meshwright.core.atomic import write_text_atomic
    from meshwright.evaluate.stereo import evaluate_disparity, read_ground_truth, read_nonocc_mask
    from meshwright.io.pfm import read_disparity_pfm

    estimate = read_disparity_pfm(disparity)
    truth = read_ground_truth(gt, gt_scale=gt_scale)
    nonocc = read_nonocc_mask(mask) if mask is not None else None
    result = evaluate_disparity(estimate, truth, gt_scale=1.0, mask=nonocc)
    scores = result.to_dict()
    for region, values in scores.items():
        typer.echo(
            f"{region:7s} bad-1 {values['bad-1']:.2%}  bad-2 {values['bad-2']:.2%}  "
            f"bad-4 {values['bad-4']:.2%}  density {values['density']:.2%}  "
            f"rms {values['rms']:.3f} px  ({values['n_pixels']} px)"
        )
    payload = {"disparity": str(disparity), "ground_truth": str(gt), "gt_scale": gt_scale, **scores}
    write_text_atomic(json_out, json.dumps(payload, indent=2) + "\n")
