"""Shared helpers of the seed-model tests: the thesis' scans as world clouds, cached."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from meshwright.cloud.merge import merge
from meshwright.core.pointcloud import PointCloud
from meshwright.rgbd.clouds import frame_to_pointcloud
from meshwright.synth.seed_objects import SeedScan, seed_scan


@lru_cache(maxsize=4)
def scan(name: str) -> SeedScan:
    return seed_scan(name, seed=0)


def clouds(s: SeedScan) -> list[PointCloud]:
    """One world cloud per scan (all valid pixels, true poses)."""
    return [frame_to_pointcloud(f, frame_index=i) for i, f in enumerate(s.sequence.frames)]


def is_object(s: SeedScan, cloud: PointCloud) -> np.ndarray:
    """(n,) bool: the pixel each point came from shows the object (synthetic labels)."""
    n = len(s.sequence)
    labels = s.sequence.labels.reshape(n, -1)
    lab = labels[cloud.attributes["frame"], cloud.attributes["pixel_index"]]
    return np.isin(lab, s.object_parts)


def true_visible_object(s: SeedScan) -> np.ndarray:
    """(m, 3) exact points of the object surface seen by the scans (clean depth, labels)."""
    pts = []
    for i, f in enumerate(s.sequence.frames):
        depth = np.where(
            np.isin(s.sequence.labels[i], s.object_parts) & (f.depth > 0),
            s.sequence.depth_clean[i],
            0.0,
        )
        pts.append(frame_to_pointcloud(f.replace(depth=depth)).points)
    return np.concatenate(pts)


def merged(s: SeedScan) -> PointCloud:
    return merge(clouds(s))
