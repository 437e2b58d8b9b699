"""``meshwright evaluate``: accuracy of results against ground truth.

``stereo`` scores a disparity PFM against a ground-truth disparity (bad-1/2/4 with holes
counted as bad, density, RMS), prints the table and, with ``--json``, writes it as a metrics
file (:func:`meshwright.report.metrics.write_metrics`: atomic, no NaN; a score that cannot be
measured is null with a note). The ground truth's scale is taken from ``--gt-scale`` or
inferred from the file type (:func:`meshwright.evaluate.stereo.infer_gt_scale`), and the
output says which.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from meshwright.cli import common
from meshwright.core import progress

app = typer.Typer(
    help="Evaluate results against ground truth.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

_GT_SCALE_HELP = (
    "Divisor of the stored ground-truth values (disparity = value / scale). Default: from the "
    "file type: PFM 1 (float disparities), 16-bit PNG 256 (KITTI), 8-bit PNG 1 (Middlebury "
    "2005/2006, e.g. aloeGT.png). PGM files (Middlebury 2001) need it: tsukuba 16, venus 8."
)


def _score_line(region: str, values: dict[str, Any]) -> str:
    rms = values.get("rms")
    rms_text = f"rms {rms:.3f} px" if rms is not None else "rms n/a (no valid disparity)"
    return (
        f"{region:7s} bad-1 {values['bad-1']:.2%}  bad-2 {values['bad-2']:.2%}  "
        f"bad-4 {values['bad-4']:.2%}  density {values['density']:.2%}  "
        f"{rms_text}  ({values['n_pixels']} px)"
    )


@common.command(app, "stereo", unit=False, out=None, outputs=("json_out",))
def stereo_command(
    disparity: Annotated[Path, typer.Argument(help="Estimated disparity PFM (inf = none).")],
    gt: Annotated[Path, typer.Argument(help="Ground truth: PGM/PNG (value = d * scale) or PFM.")],
    gt_scale: Annotated[float | None, typer.Option("--gt-scale", help=_GT_SCALE_HELP)] = None,
    json_out: Annotated[
        Path | None,
        typer.Option("--json", help="Also write the scores here (JSON metrics file)."),
    ] = None,
    mask: Annotated[
        Path | None,
        typer.Option("--mask", help="Non-occlusion mask image (255 = non-occluded)."),
    ] = None,
) -> None:
    """bad-1, bad-2, bad-4 (holes count as bad), density and RMS (px) of a disparity map.

    Negative disparities count as holes. Prints the scores and the ground-truth scale used;
    --json writes them too.
    """
    from meshwright.evaluate.stereo import (
        evaluate_disparity,
        infer_gt_scale,
        read_ground_truth,
        read_nonocc_mask,
    )
    from meshwright.io.pfm import read_disparity_pfm
    from meshwright.report.metrics import write_metrics

    if gt_scale is not None:
        scale, why = float(gt_scale), "given with --gt-scale"
    else:
        scale, why = infer_gt_scale(gt)
    estimate = read_disparity_pfm(disparity)
    truth = read_ground_truth(gt, gt_scale=scale)
    nonocc = read_nonocc_mask(mask) if mask is not None else None
    result = evaluate_disparity(estimate, truth, gt_scale=1.0, mask=nonocc)
    if result.n_negative:
        progress.note(
            f"{disparity.name}: {result.n_negative:,} pixels hold a negative disparity; they "
            "are scored as holes (no estimate)"
        )
    if result.all.density == 0:
        progress.warn(
            f"{disparity.name} has no valid disparity on the {result.all.n_pixels:,} pixels "
            "with ground truth: every one is a hole, RMS is not defined"
        )
    scores = result.to_dict()
    typer.echo(f"ground truth scale {scale:g} ({why})")
    for region, values in scores.items():
        typer.echo(_score_line(region, values))
    if json_out is None:
        return
    record = common.command_record(
        "evaluate stereo",
        disparity=str(disparity),
        ground_truth=str(gt),
        gt_scale=scale,
        gt_scale_source=why,
        negative_disparities=result.n_negative,
        mask=None if mask is None else str(mask),
    )
    write_metrics({**record, **scores}, json_out)
