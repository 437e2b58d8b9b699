"""The up axis chosen for data that states none: file types, survey coordinates, camera frames,
and how the data rests (real bunny scans, an iPad LiDAR floor scan, synthetic terrains)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from meshwright.core.errors import ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.transform import RigidTransform
from meshwright.io import load
from meshwright.report.views import choose_up, resolve_up


def _terrain(n: int = 80, relief: float = 8.0) -> np.ndarray:
    """A 200 x 150 (data units) height field with ``relief`` of hills, z up."""
    x, y = np.meshgrid(np.linspace(0, 200, n), np.linspace(0, 150, n))
    z = relief * np.sin(x / 30) * np.cos(y / 25) + 0.02 * x
    return np.column_stack([x.ravel(), y.ravel(), z.ravel()])


def _points(obj: object) -> np.ndarray:
    return obj.vertices if isinstance(obj, Mesh) else obj.points  # type: ignore[attr-defined]


@pytest.mark.parametrize("source", [None, "terrain.ply", "terrain.xyz", "terrain.pcd"])
def test_a_terrain_is_z_up_whatever_its_file(source: str | None) -> None:
    assert choose_up(_terrain(), source) == ("+z", "flat data (a terrain, a relief) lies across z")


def test_hills_too_high_to_be_flat_still_rest_on_their_base() -> None:
    hills = _terrain(relief=25.0)  # a third of the width high: not flat
    assert choose_up(hills, "hills.xyz") == ("+z", "the data rests on its lowest z points")
    assert choose_up(hills[:, [0, 2, 1]]) == ("+y", "the data rests on its lowest y points")


def test_a_terrain_stored_y_up_is_drawn_y_up() -> None:
    pts = _terrain()[:, [0, 2, 1]]  # height along y
    assert choose_up(pts, "terrain.xyz") == ("+y", "flat data (a terrain, a relief) lies across y")


def test_file_types_that_define_their_axis_decide() -> None:
    flat_in_y = _terrain()[:, [0, 2, 1]]
    assert choose_up(flat_in_y, "site.las") == ("+z", "LAS files are z-up")
    assert choose_up(_terrain(), "model.OBJ") == ("+y", "OBJ files are y-up")
    assert choose_up(_terrain(), Path("a/b/scene.glb"))[0] == "+y"


def test_survey_coordinates_and_organised_camera_clouds() -> None:
    utm = _terrain()[:, [0, 2, 1]] + [512_000.0, 5_400_000.0, 300.0]  # flat in y, but UTM
    assert choose_up(utm) == ("+z", "survey coordinates (far from the origin) are z-up")
    rng = np.random.default_rng(0)
    camera_frame = np.column_stack([rng.uniform(-1, 1, (2, 3000)).T, rng.uniform(1, 3, 3000)])
    axis, why = choose_up(camera_frame, "frame.pcd", {"grid_shape": (50, 60)})
    assert axis == "-y" and "camera frame" in why
    assert choose_up(camera_frame, "frame.pcd")[0] != "-y"  # not organised: no camera frame


def test_no_evidence_falls_back_to_the_file_convention() -> None:
    rng = np.random.default_rng(1)
    ball = rng.normal(size=(4000, 3))
    ball /= np.linalg.norm(ball, axis=1, keepdims=True)  # a sphere rests on a point
    assert choose_up(ball, "ball.ply") == ("+y", "PLY scans are y-up by convention")
    assert choose_up(ball, "ball.xyz") == ("+z", "z-up by default")
    assert choose_up(None) == ("+z", "z-up by default")
    assert choose_up(np.zeros((10, 3)), "x.ply")[0] == "+y"


def test_a_ball_on_a_floor_rests_on_the_floor_after_any_turn_about_the_up_axis() -> None:
    rng = np.random.default_rng(2)
    floor = np.column_stack([rng.uniform(-4, 4, (2, 6000)).T, rng.normal(0, 0.01, 6000)])
    ball = rng.normal(size=(3000, 3))
    ball = 0.8 * ball / np.linalg.norm(ball, axis=1, keepdims=True) + [0.5, -1.0, 0.8]
    scene = np.vstack([floor, ball])
    for angle in (0.0, 33.0, 120.0):
        turned = RigidTransform.from_euler("z", [angle], degrees=True).apply(scene)
        assert choose_up(turned, "scan.xyz")[0] == "+z"
        assert choose_up(turned[:, [0, 2, 1]], "scan.xyz")[0] == "+y"


def test_resolve_up_validates_and_passes_axes_through() -> None:
    assert resolve_up(" -y ") == "-y"
    assert resolve_up("auto", _terrain()) == "+z"
    with pytest.raises(ValidationError, match="`up`"):
        resolve_up("upwards")


# -- real data ---------------------------------------------------------------------------------
BUNNY_Y_UP = [
    "scans/stanford_bunny/reconstruction/bun_zipper.ply",
    "scans/stanford_bunny/reconstruction/bun_zipper_res4.ply",
    "scans/stanford_bunny/bun000.ply",
    "scans/stanford_bunny/bun045.ply",
    "scans/stanford_bunny/bun090.ply",
    "scans/stanford_bunny/bun180.ply",
    "scans/stanford_bunny/bun270.ply",
    "scans/stanford_bunny/bun315.ply",
    "scans/pcl/bun0.pcd",
    "scans/pcl/bun4.pcd",
    "meshes/common3d/stanford-bunny.obj",
    "scans/known_geometry/Gym_Ball_iPad_1.xyz",  # ARKit: y-up, a ball on the floor
]


@pytest.mark.slow
@pytest.mark.parametrize("name", BUNNY_Y_UP)
def test_real_y_up_scans_are_drawn_y_up(data_dir: Path, name: str) -> None:
    obj = load(data_dir / name)
    assert choose_up(_points(obj), data_dir / name, obj.meta)[0] == "+y"


@pytest.mark.slow
def test_real_bunny_stands_on_its_feet_without_a_file_name(data_dir: Path) -> None:
    """Not only the PLY convention: the zippered bunny and the ARKit ball scan rest on +y."""
    for name in ("scans/stanford_bunny/reconstruction/bun_zipper.ply",
                 "scans/known_geometry/Gym_Ball_iPad_1.xyz", "scans/pcl/bun0.pcd"):  # fmt: skip
        obj = load(data_dir / name)
        assert choose_up(_points(obj)) == ("+y", "the data rests on its lowest y points"), name


@pytest.mark.slow
def test_real_organised_stereo_cloud_is_in_a_camera_frame(data_dir: Path) -> None:
    path = data_dir / "scans/pcl/table_scene_mug_stereo_textured.pcd"
    obj = load(path)
    assert choose_up(obj.points, path, obj.meta)[0] == "-y"
