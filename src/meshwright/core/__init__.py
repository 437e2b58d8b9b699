"""core: the data model (point clouds, meshes, cameras, transforms), errors and helpers."""

from meshwright.core.atomic import atomic_path, atomic_write, write_bytes_atomic, write_text_atomic
from meshwright.core.camera import Camera, distort_normalized, undistort_normalized
from meshwright.core.collinearity import CollinearityCamera
from meshwright.core.errors import (
    CheckFailedError,
    ConfigError,
    DegenerateGeometryError,
    DependencyError,
    FormatError,
    MeshwrightError,
    OutputError,
    ResourceError,
    TooFewPointsError,
    UnsupportedFormatError,
    ValidationError,
)
from meshwright.core.frames import RGBDFrame, Trajectory
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.core.transform import RigidTransform, SimilarityTransform

__all__ = [
    "Camera",
    "CheckFailedError",
    "CollinearityCamera",
    "ConfigError",
    "DegenerateGeometryError",
    "DependencyError",
    "FormatError",
    "Mesh",
    "MeshwrightError",
    "OutputError",
    "PointCloud",
    "RGBDFrame",
    "ResourceError",
    "RigidTransform",
    "SimilarityTransform",
    "TooFewPointsError",
    "Trajectory",
    "UnsupportedFormatError",
    "ValidationError",
    "atomic_path",
    "atomic_write",
    "distort_normalized",
    "undistort_normalized",
    "write_bytes_atomic",
    "write_text_atomic",
]
