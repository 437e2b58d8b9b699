"""rgbd: RGB-D (Kinect) sensor steps that turn depth frames into point clouds (seed 001)."""

from meshwright.rgbd.clouds import frame_to_pointcloud, frames_to_pointcloud

__all__ = ["frame_to_pointcloud", "frames_to_pointcloud"]
