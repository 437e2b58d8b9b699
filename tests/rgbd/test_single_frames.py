"""Single real frames from TUM, NYU and SUN (each with its own depth encoding): metric clouds
whose dominant plane (RANSAC, 2 cm) is planar within the sensor's noise.

The noise model is the Kinect v1's, sigma_z = 1.425e-3 z^2 (metres), per point at its own
depth; the spread is the robust (MAD) standard deviation of the plane residuals divided by it.
Measured: NYU 0.89, TUM 1.55, SUN 2.39 (its sensor is not a Kinect v1, and its intrinsics are
not given: the Kinect's are used).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from meshwright.cloud.fitting_ransac import ransac_plane
from meshwright.io.depth import read_rgbd_frame
from meshwright.rgbd import frame_to_pointcloud
from meshwright.synth.rgbd import kinect_camera

FRAMES = {
    "TUM": ("TUM_color.png", "TUM_depth.png", {"depth_scale": 5000.0}, 2.0),
    "NYU": ("NYU_color.ppm", "NYU_depth.pgm", {"encoding": "nyu"}, 1.3),
    "SUN": ("SUN_color.jpg", "SUN_depth.png", {"encoding": "sun"}, 3.0),
}


@pytest.mark.parametrize("name", sorted(FRAMES))
def test_dominant_plane_is_planar_within_the_sensor_noise(data_dir: Path, name: str) -> None:
    colour, depth, options, bound = FRAMES[name]
    folder = data_dir / "rgbd" / "single_frames_tum_nyu_sun"
    frame = read_rgbd_frame(folder / colour, folder / depth, kinect_camera(), **options)
    cloud = frame_to_pointcloud(frame, stride=2)
    assert cloud.unit == "m" and 1.0 < np.median(cloud.attributes["depth"]) < 4.0
    fit = ransac_plane(cloud, 0.02)
    assert fit.inlier_ratio > 0.2  # a floor or wall fills a fifth of the view at least
    z = cloud.attributes["depth"][fit.inliers]
    u = np.asarray(fit.fit.residuals) / (1.425e-3 * z**2)
    spread = 1.4826 * np.median(np.abs(u - np.median(u)))
    assert 0.5 < spread < bound, spread
