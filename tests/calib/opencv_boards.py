"""OpenCV's stereo chessboard sample, shared by the calibration and calibration report tests.

``calibration/opencv_stereo_chessboard_9x6`` in the data folder: 13 left/right pairs
(``left01.jpg`` ... ``left14.jpg``, no 10) of a board with 9x6 inner corners and 25 mm squares
(see the data set's README).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from meshwright.calib.board import CalibrationBoard, PatternDetection, detect_patterns

OPENCV_SET = "calibration/opencv_stereo_chessboard_9x6"
OPENCV_IDS = (1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14)
BOARD_9x6 = CalibrationBoard((9, 6), 0.025)


def opencv_images(data_dir: Path, side: str = "left") -> list[Path]:
    """The 13 ``left`` or ``right`` images, in pair order."""
    return [data_dir / OPENCV_SET / f"{side}{i:02d}.jpg" for i in OPENCV_IDS]


def opencv_detections(
    data_dir: Path, side: str = "left", **options: Any
) -> tuple[PatternDetection, ...]:
    """The board found in the 13 ``left`` or ``right`` images (``options``: see
    :func:`meshwright.calib.board.detect_patterns`)."""
    return detect_patterns(opencv_images(data_dir, side), BOARD_9x6, **options)
