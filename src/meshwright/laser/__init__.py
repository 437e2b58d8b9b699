"""Laser line scanner (seed 004): stripe extraction, laser plane calibration, triangulation,
scanner motion (turntable, linear) and assembly of the scan lines."""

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
    "calibrate_laser_plane",
    "calibrate_turntable",
    "extract_stripes",
    "fit_laser_plane",
    "fit_turntable",
    "linear_transforms",
    "triangulate_stripes",
    "turntable_transforms",
]
