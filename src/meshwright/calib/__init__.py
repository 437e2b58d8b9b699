"""calib: camera calibration from boards (Zhang, via OpenCV): mono and stereo (seed 003).

DLT from control points and spatial resection live in :mod:`meshwright.geometry`.
"""

from meshwright.calib.board import (
    BOARD_KINDS,
    DETECTORS,
    CalibrationBoard,
    PatternDetection,
    detect_pattern,
    detect_patterns,
    parse_pattern,
    read_gray_image,
)
from meshwright.calib.mono import (
    CALIBRATION_FLAGS,
    INTRINSIC_NAMES,
    UNSUPPORTED_FLAGS,
    CalibrationResult,
    CalibrationView,
    RejectedView,
    calibrate_camera,
    calibrate_detections,
    parse_calibration_flags,
)
from meshwright.calib.stereo import (
    StereoCalibrationResult,
    StereoPairView,
    calibrate_stereo,
    calibrate_stereo_detections,
)

__all__ = [
    "BOARD_KINDS",
    "CALIBRATION_FLAGS",
    "DETECTORS",
    "INTRINSIC_NAMES",
    "UNSUPPORTED_FLAGS",
    "CalibrationBoard",
    "CalibrationResult",
    "CalibrationView",
    "PatternDetection",
    "RejectedView",
    "StereoCalibrationResult",
    "StereoPairView",
    "calibrate_camera",
    "calibrate_detections",
    "calibrate_stereo",
    "calibrate_stereo_detections",
    "detect_pattern",
    "detect_patterns",
    "parse_calibration_flags",
    "parse_pattern",
    "read_gray_image",
]
