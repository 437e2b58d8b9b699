"""evaluate: accuracy of results against ground truth (distances, statistics, stereo,
camera trajectories)."""

from meshwright.evaluate.distances import distance_statistics, point_to_mesh_distances
from meshwright.evaluate.stereo import StereoEvaluation, evaluate_disparity, read_ground_truth
from meshwright.evaluate.trajectory import (
    absolute_trajectory_error,
    align_trajectory,
    position_errors,
    relative_pose_error,
)

__all__ = [
    "StereoEvaluation",
    "absolute_trajectory_error",
    "align_trajectory",
    "distance_statistics",
    "evaluate_disparity",
    "point_to_mesh_distances",
    "position_errors",
    "read_ground_truth",
    "relative_pose_error",
]
