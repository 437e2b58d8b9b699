"""Laser line scanner (seed 004): stripe extraction, laser plane calibration, triangulation,
scanner motion (turntable, linear), assembly and filtering of the scan lines."""

from meshwright.laser.filtering import bilateral_smooth, lms_filter, savgol_smooth
from meshwright.laser.motion import (
    TurntableFit,
    assemble,
    calibrate_turntable,
    fit_turntable,
    linear_transforms,
    turntable_transforms,
)
from meshwright.laser.plane import (
    LaserPlaneFit,
    ViewResidual,
    calibrate_laser_plane,
    fit_laser_plane,
)
from meshwright.laser.stripe import StripePoints, extract_stripes
from meshwright.laser.triangulate import triangulate_stripes

__all__ = [
    "LaserPlaneFit",
    "StripePoints",
    "TurntableFit",
    "ViewResidual",
    "assemble",
    "bilateral_smooth",
    "calibrate_laser_plane",
    "calibrate_turntable",
    "extract_stripes",
    "fit_laser_plane",
    "fit_turntable",
    "linear_transforms",
    "lms_filter",
    "savgol_smooth",
    "triangulate_stripes",
    "turntable_transforms",
]
