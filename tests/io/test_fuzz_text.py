"""Fuzzing the non-mesh readers: random bytes, truncations and corruptions of a small valid file
raise only MeshwrightError (or give a valid object), never another exception.

One temporary folder per test (hypothesis re-runs the body for every example).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from meshwright.core import Camera, MeshwrightError, PointCloud, RigidTransform
from meshwright.core.frames import Trajectory
from meshwright.io.camera_files import (
    read_camera_json,
    read_opencv_cameras,
    write_open3d_cameras,
    write_opencv_cameras,
)
from meshwright.io.cameras import read_cameras, write_cameras
from meshwright.io.depth import read_depth_image, write_depth_image
from meshwright.io.las import read_las, write_las
from meshwright.io.middlebury import read_middlebury_par
from meshwright.io.pfm import write_disparity_pfm
from meshwright.io.raster import RasterImage, read_raster
from meshwright.io.seedlists import (
    read_colored_points,
    read_edges,
    read_trajectories,
    write_colored_points,
    write_edges,
    write_trajectories,
)
from meshwright.io.trajectory import (
    read_matrix_lines,
    read_redwood_log,
    read_tum,
    write_matrix_lines,
    write_redwood_log,
    write_tum,
)
from meshwright.io.xyz import read_xyz, write_xyz

pytestmark = pytest.mark.fuzz

NASTY_TOKENS = [
    "",
    " ",
    "\n",
    "\t",
    ",",
    ";",
    "-1",
    "0",
    "1",
    "nan",
    "-inf",
    "inf",
    "1e999",
    "-1e999",
    "1e-320",
    "99999999999999999999",
    "-9223372036854775809",
    "0x10",
    "1_0",
    "١",
    "x",
    "#",
    "//",
    "\x00",
    "\r",
    "\ufeff",
    "1,5",
    "255",
    "256",
    "2047",
    "-0",
    "1.",
    ".5",
    "+3",
]


@st.composite
def corrupted(draw: st.DrawFn, sample: bytes) -> bytes:
    """A valid file with tokens replaced, bytes flipped/inserted/deleted, or truncated."""
    kind = draw(st.sampled_from(["tokens", "bytes", "truncate", "random"]))
    if kind == "random":
        return draw(st.binary(max_size=600))
    if kind == "truncate":
        return sample[: draw(st.integers(0, len(sample)))]
    if kind == "tokens":
        tokens = sample.decode("utf-8", "replace").split(" ")
        for _ in range(draw(st.integers(1, 6))):
            i = draw(st.integers(0, len(tokens) - 1))
            tokens[i] = draw(st.sampled_from(NASTY_TOKENS))
        return " ".join(tokens).encode("utf-8", "replace")
    data = bytearray(sample)
    for _ in range(draw(st.integers(1, 8))):
        op = draw(st.sampled_from(["replace", "insert", "delete"]))
        pos = draw(st.integers(0, max(len(data) - 1, 0)))
        if op == "delete" and data:
            del data[pos]
        elif op == "insert":
            data.insert(pos, draw(st.integers(0, 255)))
        elif data:
            data[pos] = draw(st.integers(0, 255))
    return bytes(data)


def _valid(result: Any) -> None:
    """A reader that did not raise must return one of meshwright's valid objects."""
    if isinstance(result, RasterImage):
        assert result.values.ndim in (2, 3) and result.valid_mask().shape == result.values.shape[:2]
    elif isinstance(result, list):
        assert all(isinstance(r, Camera) for r in result)
    elif isinstance(result, np.ndarray):
        assert result.ndim == 2 and result.dtype == np.float64 and np.all(result >= 0)
    else:
        assert isinstance(result, PointCloud | Trajectory)
        if isinstance(result, PointCloud):
            assert np.isfinite(result.points).all()


@dataclass(frozen=True)
class Sample:
    """A valid seed file and the path the fuzzed variants are written to."""

    path: Path
    data: bytes

    def __repr__(self) -> str:  # keeps hypothesis' failure report short
        return f"Sample({self.path.name}, {len(self.data)} bytes)"


def _run(reader: Callable[[Path], Any], path: Path, data: bytes) -> None:
    path.write_bytes(data)
    try:
        result = reader(path)
    except MeshwrightError:
        return
    _valid(result)


@pytest.fixture(scope="module")
def samples(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Sample]:
    """Small valid files of every format, written by meshwright's own writers."""
    root = tmp_path_factory.mktemp("fuzz")
    rng = np.random.default_rng(9)
    n = 6
    cloud = PointCloud(
        np.round(rng.normal(size=(n, 3)), 3),
        rng.integers(0, 256, (n, 3)),
        attributes={
            "track_id": np.repeat([0, 1], 3),
            "frame": np.tile([1, 2, 3], 2),
            "value": np.round(rng.uniform(0, 1e-2, n), 4),
        },
    )
    poses = [RigidTransform.from_rotvec(rng.normal(size=3), rng.normal(size=3)) for _ in range(3)]
    traj = Trajectory(poses, np.array([1.0, 1.5, 2.0]))
    cam = Camera(8, 6, [[5.0, 0, 3.5], [0, 5.0, 2.5], [0, 0, 1]], name="c.png")
    posed = Camera(8, 6, cam.K, [0.1, -0.01, 0, 0, 0.001], poses[0].R, poses[0].t, "d")
    writers: dict[str, tuple[str, Callable[[Path], None]]] = {
        "xyz": ("a.xyz", lambda p: write_xyz(cloud, p)),
        "cpts": ("a.cpts", lambda p: write_colored_points(cloud, p)),
        "edg": ("a.edg", lambda p: write_edges(cloud, p)),
        "trj": ("a.trj", lambda p: write_trajectories(cloud, p)),
        "log": ("a.log", lambda p: write_redwood_log(traj, p)),
        "tum": ("a.tum", lambda p: write_tum(traj, p)),
        "mat": ("a.txt", lambda p: write_matrix_lines(traj, p)),
        "json": ("a.json", lambda p: write_cameras([cam, cam], p, unit="m")),
        "las": ("a.las", lambda p: write_las(cloud.replace(attributes={}), p)),
        "laz": ("a.laz", lambda p: write_las(cloud.replace(attributes={}), p)),
        "png": ("a.png", lambda p: write_depth_image(rng.uniform(0, 3, (6, 8)), p)),
        "pgm": ("a.pgm", lambda p: write_depth_image(rng.uniform(0, 3, (6, 8)), p)),
        "yml": ("a.yml", lambda p: write_opencv_cameras([cam], p, unit="mm")),
        "stereo_yml": ("s.yml", lambda p: write_opencv_cameras([cam, posed], p)),
        "cams_yml": ("c.yml", lambda p: write_opencv_cameras([posed, cam, posed], p)),
        "xml": ("a.xml", lambda p: write_opencv_cameras([cam, posed], p)),
        "open3d": ("a.open3d.json", lambda p: write_open3d_cameras([cam, posed], p)),
        "pfm": ("a.pfm", lambda p: write_disparity_pfm(p, rng.uniform(0, 9, (6, 8)))),
    }
    out = {}
    for key, (name, write) in writers.items():
        write(root / name)
        out[key] = Sample(root / f"fuzz_{name}", (root / name).read_bytes())
    par = "2\n" + "".join(
        f"c{k}.png 5 0 3.5 0 5 2.5 0 0 1 "
        + " ".join(map(str, p.R.ravel().tolist()))
        + " "
        + " ".join(map(str, p.t.tolist()))
        + "\n"
        for k, p in enumerate(poses[:2])
    )
    out["par"] = Sample(root / "fuzz_par.txt", par.encode())
    return out


def _case(key: str, reader: Callable[[Path], Any]) -> Callable[..., None]:
    @given(st.data())
    def test(samples: dict[str, Sample], data: st.DataObject) -> None:
        sample = samples[key]
        _run(reader, sample.path, data.draw(corrupted(sample.data)))

    test.__name__ = f"test_fuzz_{key}"
    return test


test_fuzz_xyz = _case("xyz", read_xyz)
test_fuzz_colored_points = _case("cpts", read_colored_points)
test_fuzz_edges_count = _case("edg", read_edges)
test_fuzz_edges_id = _case("edg", lambda p: read_edges(p, header="id"))
test_fuzz_trajectories = _case("trj", read_trajectories)
test_fuzz_redwood_log = _case("log", read_redwood_log)
test_fuzz_tum = _case("tum", read_tum)
test_fuzz_matrix_lines = _case("mat", read_matrix_lines)
test_fuzz_cameras_json = _case("json", read_cameras)
test_fuzz_middlebury = _case("par", lambda p: read_middlebury_par(p, image_size=(8, 6)))
test_fuzz_las = _case("las", read_las)
test_fuzz_laz = _case("laz", read_las)
test_fuzz_depth_png = _case("png", read_depth_image)
test_fuzz_depth_pgm = _case("pgm", read_depth_image)
test_fuzz_opencv_yml = _case("yml", read_opencv_cameras)
test_fuzz_opencv_stereo_yml = _case("stereo_yml", read_opencv_cameras)
test_fuzz_opencv_cameras_yml = _case("cams_yml", read_opencv_cameras)
test_fuzz_opencv_xml = _case("xml", read_opencv_cameras)
test_fuzz_open3d_json = _case("open3d", read_camera_json)
test_fuzz_camera_json = _case("json", read_camera_json)
test_fuzz_pfm = _case("pfm", read_raster)
test_fuzz_raster_png = _case("png", read_raster)


def test_samples_are_valid(samples: dict[str, Sample]) -> None:
    """The fuzzed seeds themselves read back (so corruptions start from valid files)."""
    readers = {
        "xyz": read_xyz,
        "cpts": read_colored_points,
        "edg": read_edges,
        "trj": read_trajectories,
        "log": read_redwood_log,
        "tum": read_tum,
        "mat": read_matrix_lines,
        "json": read_cameras,
        "las": read_las,
        "laz": read_las,
        "png": read_depth_image,
        "pgm": read_depth_image,
        "par": lambda p: read_middlebury_par(p, image_size=(8, 6)),
        "yml": read_opencv_cameras,
        "stereo_yml": read_opencv_cameras,
        "cams_yml": read_opencv_cameras,
        "xml": read_opencv_cameras,
        "open3d": read_camera_json,
        "pfm": read_raster,
    }
    for key, reader in readers.items():
        sample = samples[key]
        sample.path.write_bytes(sample.data)
        _valid(reader(sample.path))
    assert json.loads(samples["json"].data)["unit"] == "m"
    png = cv2.imdecode(np.frombuffer(samples["png"].data, np.uint8), cv2.IMREAD_UNCHANGED)
    assert png.dtype == np.uint16
