"""Laser line scanner (seed 004): stripe extraction, laser plane calibration, triangulation."""

from meshwright.laser.stripe import StripePoints, extract_stripes

__all__ = ["StripePoints", "extract_stripes"]
