"""``meshwright calibrate chessboard`` and ``meshwright calibrate stereo``: board calibration.

The commands parse options, call :mod:`meshwright.calib.mono` / :mod:`meshwright.calib.stereo`,
print the summary, and write the cameras file, ``OUT-stem.metrics.json`` beside it and the
calibration report (:mod:`meshwright.report.calibration_report`) into ``OUT-stem_report/``
(``--report DIR`` elsewhere, ``--no-report`` none). Images whose size differs from that of
most images are skipped with a warning (``--strict`` refuses them). ``--left`` and
``--right`` each take any number of images (``--left a.jpg b.jpg --right c.jpg d.jpg``); click
options take one value each, so these two are read from the command's remaining arguments.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from meshwright.cli import common
from meshwright.core import progress
from meshwright.core.atomic import check_writable_folder
from meshwright.core.errors import ValidationError
from meshwright.report.metrics import quantity

if TYPE_CHECKING:
    from meshwright.calib.mono import CalibrationResult
    from meshwright.calib.stereo import StereoCalibrationResult
    from meshwright.core.camera import Camera

_PATTERN_HELP = (
    "Board size COLSxROWS: inner corners of a chessboard (10 x 7 squares = 9x6), or circles "
    "per row x per column of a circle grid."
)
_SQUARE_HELP = "Chessboard square side, or circle centre spacing, in metres."
_BOARD_HELP = "Board kind: chessboard, circles (symmetric grid) or acircles (asymmetric grid)."
_FLAGS_HELP = (
    "OpenCV calibration flags, comma-separated: fix-aspect-ratio, fix-principal-point, "
    "zero-tangent, fix-tangent, fix-k1, fix-k2, fix-k3; with --initial also fix-focal-length, "
    "use-intrinsic-guess; stereo also same-focal-length with --refine-intrinsics. "
    "rational-model is refused: cameras hold 5 distortion coefficients."
)
_MAX_RMS_HELP = "Reject views whose reprojection RMS exceeds this, in pixels (default: no limit)."
_FACTOR_HELP = (
    "Reject views whose RMS exceeds this multiple of the median view RMS (unitless; 0 = never)."
)
_DETECTOR_HELP = (
    "Chessboard detector: auto (findChessboardCorners + cornerSubPix, then the SB detector), "
    "classic or sb."
)
_WINDOW_HELP = "Fixed cornerSubPix half-window in pixels (default: adapted to the corner spacing)."
REPORT_HELP = (
    "Folder for the calibration report (report.html with per-view residuals, corner coverage "
    "and residual vector pictures, intrinsics with standard deviations); default: "
    "OUT-stem_report/ beside OUT."
)
NOREPORT_HELP = "Write no calibration report."


def report_folder(out: Path, report: Path | None, no_report: bool) -> Path | None:
    """The report folder (``--report`` or ``OUT-stem_report`` beside OUT), checked before any
    work; None with ``--no-report``.

    Raises:
        ValidationError: both ``--report`` and ``--no-report``. OutputError: not writable.
    """
    if no_report:
        if report is not None:
            raise ValidationError("give --report DIR or --no-report, not both")
        return None
    folder = Path(report) if report is not None else Path(out).with_name(f"{Path(out).stem}_report")
    check_writable_folder(folder)
    return folder


def command_line() -> list[str]:
    """The command line as typed (``meshwright ...``), for the report."""
    return ["meshwright", *sys.argv[1:]]


def _factor(value: float) -> float | None:
    return None if value == 0 else value


def write_command_metrics(
    out: Path, name: str, sections: Mapping[str, Any], report: Path | None
) -> Path:
    """Write ``OUT-stem.metrics.json``: the command record, ``sections`` and the report page.

    Returns:
        the metrics path.
    """
    from meshwright.report.metrics import write_metrics

    extra: dict[str, Any] = {"report": str(report / "report.html")} if report else {}
    record = common.command_record(name, **sections, **extra)
    return write_metrics(record, common.metrics_path_for(out))


def write_report(
    folder: Path | None, write: Callable[..., Path], *args: Any, **options: Any
) -> Path | None:
    """The calibration report, under a spinner: ``write(*args, folder, **options)`` with the
    command line and the run's warnings; None without a report folder (``--no-report``).

    Returns:
        the path of ``report.html``, or None.
    """
    if folder is None:
        return None
    with progress.status("writing the calibration report"):
        return write(
            *args,
            folder,
            command=command_line(),
            warnings=progress.collected_warnings(),
            **options,
        )


def wrote(out: Path, metrics: Path, report: Path | None) -> str:
    """The closing line: the files written."""
    text = f"wrote {out} and {metrics}"
    return text + (f"; report: {report}" if report is not None else "")


def _board_config(
    pattern: str,
    square: float,
    board: str,
    flags: Sequence[str],
    reject_factor: float,
    max_rms: float | None,
) -> dict[str, Any]:
    """The board and rejection options for the report's config."""
    return {
        "pattern": pattern,
        "square": quantity(square, "m"),
        "board": board,
        "flags": list(flags),
        "reject_factor": _factor(reject_factor),
        "max_rms": None if max_rms is None else quantity(max_rms, "px"),
    }


def _board_outputs(
    name: str,
    result: CalibrationResult | StereoCalibrationResult,
    cameras: Camera | Sequence[Camera],
    out: Path,
    folder: Path | None,
    write: Callable[..., Path],
    *,
    config: dict[str, Any],
    inputs: dict[str, Any],
    reject_factor: float,
    max_rms: float | None,
) -> None:
    """Write a board calibration's cameras file (metres), its metrics and its report (the
    ``write`` function), then print the summary and the files written."""
    from meshwright.io.cameras import write_cameras

    write_cameras(cameras, out, unit="m")
    metrics = write_command_metrics(out, name, {"calibration": result.metrics()}, folder)
    page = write_report(
        folder,
        write,
        result,
        config=config,
        inputs={
            **inputs,
            "board": result.board.describe(),
            "cameras file": str(out),
            "metrics file": str(metrics),
        },
        reject_factor=_factor(reject_factor),
        max_rms=max_rms,
    )
    typer.echo(result.summary())
    typer.echo(wrote(out, metrics, page))


def split_left_right(args: list[str]) -> tuple[list[str], list[str]]:
    """Split ``--left A B --right C D`` (also ``--left=A``, repeated groups) into two lists.

    Raises:
        ValidationError: a token outside a ``--left`` / ``--right`` group, or an unknown option.
    """
    groups: dict[str, list[str]] = {"left": [], "right": []}
    current: str | None = None
    for token in args:
        if token.startswith("--"):
            name, eq, value = token[2:].partition("=")
            if name not in groups:
                raise ValidationError(f"unknown option {token!r} (see --help)")
            current = name
            if eq:
                groups[name].append(value)
            continue
        if current is None:
            raise ValidationError(
                f"unexpected argument {token!r}: give the images as --left IMG... --right IMG..."
            )
        groups[current].append(token)
    return groups["left"], groups["right"]


def register(app: typer.Typer) -> None:
    """Add the ``chessboard`` and ``stereo`` commands to ``app`` (the ``calibrate`` sub-app)."""

    @common.command(app, "chessboard", unit=False)
    def chessboard_command(
        images: Annotated[
            list[Path],
            typer.Argument(
                help="Board images (PNG, JPEG, ...) of one size; images of another size than "
                "most are skipped."
            ),
        ],
        out: Annotated[
            Path,
            typer.Option(
                help="Cameras file to write (JSON); OUT-stem.metrics.json goes beside it."
            ),
        ],
        pattern: Annotated[str, typer.Option(help=_PATTERN_HELP)] = "9x6",
        square: Annotated[float, typer.Option(help=_SQUARE_HELP)] = 0.025,
        board: Annotated[str, typer.Option(help=_BOARD_HELP)] = "chessboard",
        flags: Annotated[str, typer.Option(help=_FLAGS_HELP)] = "",
        max_rms: Annotated[float | None, typer.Option(help=_MAX_RMS_HELP)] = None,
        reject_factor: Annotated[float, typer.Option(help=_FACTOR_HELP)] = 3.0,
        detector: Annotated[str, typer.Option(help=_DETECTOR_HELP)] = "auto",
        subpix_window: Annotated[int | None, typer.Option(help=_WINDOW_HELP)] = None,
        initial: Annotated[
            Path | None,
            typer.Option(
                help="Cameras file whose first camera gives start values of K (px) and "
                "distortion (sets use-intrinsic-guess)."
            ),
        ] = None,
        report: Annotated[Path | None, typer.Option("--report", help=REPORT_HELP)] = None,
        no_report: Annotated[bool, typer.Option("--no-report", help=NOREPORT_HELP)] = False,
    ) -> None:
        """Calibrate one camera from images of a chessboard or circle grid (Zhang's method).

        Images whose size differs from that of most images are skipped with a warning
        (--strict refuses them). Writes the cameras file, OUT-stem.metrics.json and the
        calibration report.
        """
        from meshwright.calib.mono import calibrate_camera
        from meshwright.io.cameras import read_cameras
        from meshwright.report.calibration_report import write_calibration_report

        folder = report_folder(out, report, no_report)
        start = None
        if initial is not None:
            found = read_cameras(initial)
            if not found:
                raise ValidationError(f"{initial}: holds no camera to start from")
            start = found[0]

        result = calibrate_camera(
            images,
            pattern=pattern,
            square=square,
            board=board,
            flags=flags,
            reject_factor=_factor(reject_factor),
            max_rms=max_rms,
            detector=detector,
            subpix_window=subpix_window,
            initial=start,
            strict=common.STATE.strict,
        )
        _board_outputs(
            "calibrate chessboard",
            result,
            result.camera,
            out,
            folder,
            write_calibration_report,
            config={
                "images": [str(p) for p in images],
                **_board_config(pattern, square, board, result.flags, reject_factor, max_rms),
                "detector": detector,
                "subpix_window": subpix_window,
                "initial": None if initial is None else str(initial),
                "strict": common.STATE.strict,
            },
            inputs={"images": len(images)},
            reject_factor=reject_factor,
            max_rms=max_rms,
        )

    @common.command(
        app,
        "stereo",
        unit=False,
        context_settings={"allow_extra_args": True, "ignore_unknown_options": True},
    )
    def stereo_command(
        ctx: typer.Context,
        out: Annotated[
            Path,
            typer.Option(
                help="Cameras file to write (JSON: 'left' at the origin, 'right' posed by R, T "
                "in metres); OUT-stem.metrics.json goes beside it."
            ),
        ],
        pattern: Annotated[str, typer.Option(help=_PATTERN_HELP)] = "9x6",
        square: Annotated[float, typer.Option(help=_SQUARE_HELP)] = 0.025,
        board: Annotated[str, typer.Option(help=_BOARD_HELP)] = "chessboard",
        flags: Annotated[str, typer.Option(help=_FLAGS_HELP)] = "",
        max_rms: Annotated[float | None, typer.Option(help=_MAX_RMS_HELP)] = None,
        reject_factor: Annotated[float, typer.Option(help=_FACTOR_HELP)] = 3.0,
        refine_intrinsics: Annotated[
            bool,
            typer.Option(
                help="Refine both cameras' intrinsics in the stereo fit (default: keep the "
                "single-camera calibrations fixed)."
            ),
        ] = False,
        detector: Annotated[str, typer.Option(help=_DETECTOR_HELP)] = "auto",
        subpix_window: Annotated[int | None, typer.Option(help=_WINDOW_HELP)] = None,
        report: Annotated[Path | None, typer.Option("--report", help=REPORT_HELP)] = None,
        no_report: Annotated[bool, typer.Option("--no-report", help=NOREPORT_HELP)] = False,
    ) -> None:
        """Calibrate a stereo rig: --left IMG... --right IMG... (pairs in the same order).

        --left IMG...: the left camera's board images. --right IMG...: the right camera's,
        the n-th right image taken together with the n-th left one. Prints the baseline in
        metres and in squares. A pair with an image of another size than most is skipped
        with a warning (--strict refuses it). Writes the cameras file, OUT-stem.metrics.json
        and the calibration report.
        """
        from meshwright.calib.stereo import calibrate_stereo
        from meshwright.report.calibration_report import write_stereo_calibration_report

        folder = report_folder(out, report, no_report)
        left, right = split_left_right(list(ctx.args))
        if not left or not right:
            raise ValidationError(
                "give both image lists: --left IMG... --right IMG... "
                f"(got {len(left)} left, {len(right)} right)"
            )
        result = calibrate_stereo(
            left,
            right,
            pattern=pattern,
            square=square,
            board=board,
            flags=flags,
            reject_factor=_factor(reject_factor),
            max_rms=max_rms,
            refine_intrinsics=refine_intrinsics,
            detector=detector,
            subpix_window=subpix_window,
            strict=common.STATE.strict,
        )
        _board_outputs(
            "calibrate stereo",
            result,
            list(result.cameras),
            out,
            folder,
            write_stereo_calibration_report,
            config={
                "left": left,
                "right": right,
                **_board_config(pattern, square, board, result.flags, reject_factor, max_rms),
                "refine_intrinsics": refine_intrinsics,
                "detector": detector,
                "subpix_window": subpix_window,
                "strict": common.STATE.strict,
            },
            inputs={"pairs": len(left)},
            reject_factor=reject_factor,
            max_rms=max_rms,
        )
