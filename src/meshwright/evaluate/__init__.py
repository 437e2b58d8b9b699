"""evaluate: accuracy of results against ground truth (distances, statistics)."""

from meshwright.evaluate.distances import distance_statistics, point_to_mesh_distances

__all__ = ["distance_statistics", "point_to_mesh_distances"]
