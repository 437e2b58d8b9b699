"""evaluate: accuracy of results against ground truth (distances, statistics, stereo)."""

from meshwright.evaluate.distances import distance_statistics, point_to_mesh_distances
from meshwright.evaluate.stereo import StereoEvaluation, evaluate_disparity, read_ground_truth

__all__ = [
    "StereoEvaluation",
    "distance_statistics",
    "evaluate_disparity",
    "point_to_mesh_distances",
    "read_ground_truth",
]
