"""Laser line scanner (seed 004): stripe extraction, laser plane calibration, triangulation."""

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
    "ViewResidual",
    "calibrate_laser_plane",
    "extract_stripes",
    "fit_laser_plane",
    "triangulate_stripes",
]
