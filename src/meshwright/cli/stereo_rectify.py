"""``meshwright stereo rectify RIG.json LEFT RIGHT --out DIR``: rectify one stereo pair.

Reads the rig file (``meshwright calibrate stereo`` writes it), rectifies the pair with
:mod:`meshwright.stereo.rectify` and writes, atomically, into ``DIR``:
``left_rectified.png``, ``right_rectified.png``, ``epipolar.png`` (the pair side by side with
horizontal lines), ``rectified_cameras.json`` (the two rectified cameras) and
``metrics.json`` (baseline, doffs, focal length and, when a chessboard is found in both
images, the vertical disparity of its corners in px).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

from meshwright.cli import common
from meshwright.core.camera import Camera
from meshwright.core.errors import ValidationError


def _rig_cameras(cameras: list[Camera], path: Path) -> tuple[Camera, Camera]:
    if len(cameras) < 2:
        raise ValidationError(
            f"{path}: holds {len(cameras)} camera(s); a stereo rig file needs a left and a "
            "right camera (write one with `meshwright calibrate stereo`)"
        )
    names = {c.name: c for c in cameras}
    if "left" in names and "right" in names:
        return names["left"], names["right"]
    return cameras[0], cameras[1]


def _read_image(path: Path) -> np.ndarray:
    """(h, w) uint8 when the file is grey (all channels equal), else (h, w, 3) RGB."""
    from meshwright.io._images import read_texture

    rgb = read_texture(path)
    if np.array_equal(rgb[:, :, 0], rgb[:, :, 1]) and np.array_equal(rgb[:, :, 1], rgb[:, :, 2]):
        return np.ascontiguousarray(rgb[:, :, 0])
    return rgb


def _check_size(image: np.ndarray, camera: Camera, path: Path, rig: Path) -> None:
    h, w = image.shape[:2]
    if (w, h) != (camera.width, camera.height):
        raise ValidationError(
            f"{path}: the image is {w}x{h} px but the rig file {rig} was calibrated for "
            f"{camera.width}x{camera.height} px images: use the rig made for these images"
        )


def _write_png(path: Path, image: np.ndarray) -> None:
    from meshwright.core.atomic import write_bytes_atomic
    from meshwright.io._images import encode_png

    write_bytes_atomic(path, encode_png(image))


def register(app: typer.Typer) -> None:
    """Add the ``rectify`` command to ``app`` (the ``stereo`` sub-app)."""

    @common.command(app, "rectify", unit=False, out="folder")
    def rectify_command(
        rig: Annotated[
            Path, typer.Argument(help="Rig file (cameras JSON with a 'left' and a 'right').")
        ],
        left: Annotated[Path, typer.Argument(help="Left image (PNG, JPEG, ...).")],
        right: Annotated[Path, typer.Argument(help="Right image, taken with the left one.")],
        out: Annotated[Path, typer.Option(help="Output folder (created; files replaced).")],
        alpha: Annotated[
            float,
            typer.Option(
                help="Free scaling: 0 keeps only pixels valid in both images, 1 keeps every "
                "source pixel, -1 lets OpenCV choose."
            ),
        ] = 0.0,
        zero_disparity: Annotated[
            bool,
            typer.Option(
                help="Give both rectified cameras one principal point (doffs = 0); "
                "--no-zero-disparity keeps them apart (Middlebury-style doffs, px)."
            ),
        ] = True,
        pattern: Annotated[
            str,
            typer.Option(
                help="Chessboard inner corners COLSxROWS to measure the vertical disparity "
                "with, when the board is in both images; 'none' to skip."
            ),
        ] = "9x6",
        line_spacing: Annotated[
            int, typer.Option(min=2, help="Distance between the epipolar lines drawn, px.")
        ] = 32,
    ) -> None:
        """Rectify a stereo pair: rows of both images become epipolar lines."""
        from meshwright.core.atomic import ensure_folder
        from meshwright.io.cameras import read_cameras_and_unit, write_cameras
        from meshwright.report.metrics import quantity, write_metrics
        from meshwright.stereo.rectify import (
            board_rectification_check,
            epipolar_lines_image,
            rectify_pair,
            rectify_rig,
        )

        cameras, unit = read_cameras_and_unit(rig)
        cam_l, cam_r = _rig_cameras(cameras, rig)
        img_l, img_r = _read_image(left), _read_image(right)
        _check_size(img_l, cam_l, left, rig)
        _check_size(img_r, cam_r, right, rig)
        if img_l.ndim != img_r.ndim:
            img_l, img_r = (np.dstack([i] * 3) if i.ndim == 2 else i for i in (img_l, img_r))
        rect = rectify_rig(cam_l, cam_r, alpha=alpha, zero_disparity=zero_disparity)
        rect_l, rect_r = rectify_pair(rect, img_l, img_r)
        ensure_folder(out)
        _write_png(out / "left_rectified.png", rect_l)
        _write_png(out / "right_rectified.png", rect_r)
        _write_png(out / "epipolar.png", epipolar_lines_image(rect_l, rect_r, spacing=line_spacing))
        write_cameras(
            [rect.left_rectified, rect.right_rectified], out / "rectified_cameras.json", unit=unit
        )
        check: dict[str, Any] | None = None
        if pattern.lower() != "none":
            found = board_rectification_check(rect, img_l, img_r, rect_l, rect_r, pattern=pattern)
            check = found.as_dict()
        metrics = {
            "rectification": {
                "rig": str(rig),
                "image_size": list(rect.image_size),
                "alpha": rect.alpha,
                "baseline": quantity(rect.baseline, unit or "rig unit"),
                "focal": quantity(rect.focal, "px"),
                "doffs": quantity(rect.doffs, "px"),
                "roi_left": list(rect.roi_left),
                "roi_right": list(rect.roi_right),
                "vertical_disparity": check,
            }
        }
        path = write_metrics(metrics, out / "metrics.json")
        typer.echo(
            f"rectified {left.name} | {right.name}: baseline {rect.baseline:.6g} "
            f"{unit or '(rig unit)'}, f = {rect.focal:.2f} px, doffs = {rect.doffs:.2f} px"
        )
        if check is not None:
            for key, label in (
                ("detected_in_rectified", "corners detected in the rectified pair"),
                ("mapped_from_original", "corners mapped from the originals"),
            ):
                v = check[key]
                if v is None:
                    typer.echo(f"vertical disparity, {label}: board not found in both images")
                else:
                    typer.echo(
                        f"vertical disparity, {label}: mean {v['mean_px']:.3f} px, "
                        f"max {v['max_px']:.3f} px ({v['n']} corners)"
                    )
        typer.echo(
            f"wrote {out}/left_rectified.png, right_rectified.png, epipolar.png, {path.name}"
        )
