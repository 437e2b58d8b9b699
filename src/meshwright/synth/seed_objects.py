"""The Kinect thesis' objects and rooms (seed 001, tables 2 and 3) as synthetic RGB-D scans.

Each scene is built from the analytic parts (boxes, a ground disc, a truncated cone) at the
thesis' sizes, and scanned from the thesis' viewpoints by :func:`meshwright.synth.rgbd_sequence`
(640 x 480, Kinect v1 depth noise, 0.8-3.5 m):

================  ======  ===============================  ======================================
name              scans   size L x W x H                   model / viewpoints
================  ======  ===============================  ======================================
``chair``         1       48.77 x 48.77 x 91.44 cm         seat, four legs, backrest; the front
``bucket``        3       36.58 x 30.48 x 36.58 cm         open cone (rim 36.58 cm across, bottom
                                                           30.48 cm); 0, 135 and 225 deg
``sofa``          4       76.34 x 76.34 x 64.26 cm         seat, backrest, two armrests; front,
                                                           back, left, right
``room1``         2       1.4 x 2.2 x 1.7 m                floor, two walls, table, cabinet,
                                                           chair; two sides
``room2``         3       2.8 x 3.0 x 1.4 m                floor, three walls, desks, monitors,
                                                           chairs, cabinet; west, south, east
================  ======  ===============================  ======================================

The bucket's "30.48" is read as its bottom diameter (a bucket's rim and bottom differ; the
thesis gives one width). Objects stand on a floor (the ground disc, part 0), so object mode
has a floor to remove; the rooms' walls are thin boxes. ``SeedScan.object_parts`` names the
parts that belong to the object (everything but floor and walls), for checks against the
per-pixel labels ``sequence.labels``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from meshwright.core.camera import Camera
from meshwright.core.errors import ValidationError
from meshwright.synth.frustum import Frustum
from meshwright.synth.parts import Box, Ground
from meshwright.synth.rgbd import KinectNoise, RGBDSequence, kinect_camera, rgbd_sequence
from meshwright.synth.scene import Part, Scene
from meshwright.synth.viewpoints import look_at, view_from

__all__ = [
    "NAMES",
    "THESIS_TABLE",
    "SeedScan",
    "ThesisRow",
    "seed_cameras",
    "seed_object_parts",
    "seed_scan",
    "seed_scene",
]


@dataclass(frozen=True)
class ThesisRow:
    """One row of the thesis' tables 2 (objects) and 3 (environments).

    Attributes:
        name: scene name.
        kind: "object" or "environment".
        scans: number of scans.
        size: (L, W, H) metres.
        raw_points, sampled_points, triangles: the thesis' counts.
        runtime_s: the thesis' runtime (MATLAB, 2016 laptop), seconds.
    """

    name: str
    kind: str
    scans: int
    size: tuple[float, float, float]
    raw_points: int
    sampled_points: int
    triangles: int
    runtime_s: float


THESIS_TABLE: dict[str, ThesisRow] = {
    "chair": ThesisRow("chair", "object", 1, (0.4877, 0.4877, 0.9144), 282058, 49955, 99876, 9.964),
    "bucket": ThesisRow(
        "bucket", "object", 3, (0.3658, 0.3048, 0.3658), 560316, 110555, 36387, 4.711
    ),
    "sofa": ThesisRow("sofa", "object", 4, (0.7634, 0.7634, 0.6426), 717077, 145888, 126918, 8.229),
    "room1": ThesisRow("room1", "environment", 2, (1.4, 2.2, 1.7), 300458, 280479, 436419, 20.82),
    "room2": ThesisRow("room2", "environment", 3, (2.8, 3.0, 1.4), 640341, 439266, 878407, 29.81),
}
NAMES = tuple(THESIS_TABLE)

_WALL = 0.05  # wall thickness, metres


def _check_name(name: str) -> str:
    if name not in THESIS_TABLE:
        raise ValidationError(f"unknown seed scene {name!r}; choose one of {', '.join(NAMES)}")
    return name


def _box(lo: tuple[float, float, float], hi: tuple[float, float, float]) -> Box:
    """An axis-aligned box from its corners (metres)."""
    a, b = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    c, s = 0.5 * (a + b), b - a
    return Box(
        center=(float(c[0]), float(c[1]), float(c[2])),
        size=(float(s[0]), float(s[1]), float(s[2])),
    )


def _chair() -> tuple[Part, ...]:
    L, W, H = THESIS_TABLE["chair"].size
    hx, hy, leg, seat_z, seat_t, back_t = L / 2, W / 2, 0.035, 0.43, 0.04, 0.035
    legs = [
        _box((sx * hx - (leg if sx > 0 else 0), sy * hy - (leg if sy > 0 else 0), 0.0),
             (sx * hx + (0 if sx > 0 else leg), sy * hy + (0 if sy > 0 else leg), seat_z))
        for sx in (-1, 1) for sy in (-1, 1)
    ]  # fmt: skip
    seat = _box((-hx, -hy, seat_z), (hx, hy, seat_z + seat_t))
    back = _box((-hx, hy - back_t, seat_z + seat_t), (hx, hy, H))
    return (Ground(radius=3.0), seat, back, *legs)


def _bucket() -> tuple[Part, ...]:
    L, W, H = THESIS_TABLE["bucket"].size
    return (
        Ground(radius=3.0),
        Frustum(center=(0.0, 0.0), bottom_radius=W / 2, top_radius=L / 2, height=H),
    )


def _sofa() -> tuple[Part, ...]:
    L, W, H = THESIS_TABLE["sofa"].size
    hx, hy = L / 2, W / 2
    arm, back, seat_h, arm_h = 0.14, 0.16, 0.40, 0.55
    return (
        Ground(radius=3.0),
        _box((-hx + arm, -hy, 0.0), (hx - arm, hy - back, seat_h)),  # seat block
        _box((-hx, hy - back, 0.0), (hx, hy, H)),  # backrest
        _box((-hx, -hy, 0.0), (-hx + arm, hy - back, arm_h)),  # left armrest
        _box((hx - arm, -hy, 0.0), (hx, hy - back, arm_h)),  # right armrest
    )


def _room1() -> tuple[Part, ...]:
    L, W, H = THESIS_TABLE["room1"].size  # x in [-0.7, 0.7], y in [-1.1, 1.1]
    return (
        Ground(radius=4.0, tile=0.3),
        _box((-L / 2, W / 2, 0.0), (L / 2, W / 2 + _WALL, H)),  # back wall (+y)
        _box((L / 2, -W / 2, 0.0), (L / 2 + _WALL, W / 2 + _WALL, H)),  # side wall (+x)
        _box((-0.45, 0.55, 0.0), (0.35, 1.05, 0.75)),  # table against the back wall
        _box((0.25, -0.60, 0.0), (0.65, -0.15, 1.05)),  # cabinet against the side wall
        _box((-0.30, 0.05, 0.0), (0.10, 0.45, 0.45)),  # a stool in front of the table
    )


def _room2() -> tuple[Part, ...]:
    L, W, H = THESIS_TABLE["room2"].size  # x in [-1.4, 1.4], y in [-1.5, 1.5]
    hx, hy = L / 2, W / 2
    return (
        Ground(radius=5.0, tile=0.3),
        _box((-hx - _WALL, -hy - _WALL, 0.0), (-hx, hy, H)),  # west wall (-x)
        _box((-hx, -hy - _WALL, 0.0), (hx, -hy, H)),  # south wall (-y)
        _box((hx, -hy - _WALL, 0.0), (hx + _WALL, hy, H)),  # east wall (+x)
        _box((-1.25, -1.48, 0.0), (-0.05, -0.88, 0.75)),  # desk 1
        _box((0.15, -1.48, 0.0), (1.35, -0.88, 0.75)),  # desk 2
        _box((-0.90, -1.30, 0.75), (-0.40, -1.25, 1.10)),  # monitor 1
        _box((0.50, -1.30, 0.75), (1.00, -1.25, 1.10)),  # monitor 2
        _box((-0.85, -0.70, 0.0), (-0.40, -0.25, 0.48)),  # chair 1
        _box((0.55, -0.70, 0.0), (1.00, -0.25, 0.48)),  # chair 2
        _box((-1.38, 0.20, 0.0), (-0.95, 1.10, 1.20)),  # cabinet on the west wall
        _box((0.95, 0.40, 0.0), (1.38, 1.00, 0.72)),  # low shelf on the east wall
    )


_BUILDERS = {"chair": _chair, "bucket": _bucket, "sofa": _sofa, "room1": _room1, "room2": _room2}
_N_WALLS = {"chair": 0, "bucket": 0, "sofa": 0, "room1": 2, "room2": 3}


def seed_scene(name: str, *, texture_seed: int = 0) -> Scene:
    """The scene of one of the thesis' samples (``NAMES``); part 0 is the floor.

    Raises:
        ValidationError: unknown name.
    """
    return Scene(_BUILDERS[_check_name(name)](), texture_seed=texture_seed)


def seed_object_parts(name: str) -> tuple[int, ...]:
    """Part indices of the object proper (not floor, not walls) in :func:`seed_scene`."""
    n_parts = len(_BUILDERS[_check_name(name)]())
    return tuple(range(1 + _N_WALLS[name], n_parts))


def seed_cameras(name: str, *, width: int = 640, height: int = 480) -> tuple[Camera, ...]:
    """The thesis' viewpoints for scene ``name`` (a Kinect, 640 x 480 by default).

    Objects: a camera on a circle around the object, looking at its centre (chair: the front,
    1.5 m, 20 deg down; bucket: 0, 135 and 225 deg, 1.15 m, 35 deg down; sofa: front, right,
    back, left, 1.6 m, 30 deg down). Rooms: a Kinect at 1.3 m height looking at each side.
    """
    kinect = kinect_camera(width, height)
    _check_name(name)
    if name == "chair":
        return (view_from(kinect, (0.0, 0.0, 0.46), distance=1.5, elevation_deg=20.0,
                          name="front"),)  # fmt: skip
    if name == "bucket":
        return tuple(
            view_from(kinect, (0.0, 0.0, 0.18), distance=1.15, azimuth_deg=a, elevation_deg=35.0,
                      name=f"bucket_{a:03d}")
            for a in (0, 135, 225)
        )  # fmt: skip
    if name == "sofa":
        return tuple(
            view_from(kinect, (0.0, 0.0, 0.32), distance=1.6, azimuth_deg=a, elevation_deg=30.0,
                      name=side)
            for a, side in ((0, "front"), (90, "right"), (180, "back"), (270, "left"))
        )  # fmt: skip
    if name == "room1":
        return (
            look_at(kinect, (-0.35, -1.05, 1.3), (0.0, 1.1, 0.6), name="back_wall"),
            look_at(kinect, (-0.55, 0.2, 1.3), (0.7, -0.3, 0.6), name="side_wall"),
        )
    return (
        look_at(kinect, (0.2, 1.3, 1.3), (-1.4, 0.1, 0.5), name="west"),
        look_at(kinect, (0.0, 1.2, 1.3), (0.0, -1.5, 0.5), name="south"),
        look_at(kinect, (-0.2, 1.3, 1.3), (1.4, 0.1, 0.5), name="east"),
    )


@dataclass(frozen=True, eq=False)
class SeedScan:
    """A synthetic scan of one of the thesis' samples.

    Attributes:
        name: scene name; row: the thesis' figures for it.
        scene: the analytic scene (``scene.mesh()`` is the true surface).
        sequence: the rendered RGB-D frames (true poses, per-pixel part ``labels``).
        object_parts: part indices of the object (empty for rooms: everything is the model).
    """

    name: str
    row: ThesisRow
    scene: Scene
    sequence: RGBDSequence
    object_parts: tuple[int, ...]

    @property
    def poses(self) -> list[np.ndarray]:
        """Camera-to-world 4x4 float64 of each scan (the true ones)."""
        return [f.camera.pose.inverse().as_matrix() for f in self.sequence.frames]


def seed_scan(name: str, *, seed: int = 0, noise: KinectNoise | None = None) -> SeedScan:
    """Render the thesis' scans of ``name`` (see the module docstring) with Kinect noise.

    Args:
        name: one of ``NAMES``.
        seed: noise seed of :func:`meshwright.synth.rgbd_sequence`.
        noise: depth error model (default Kinect v1, 0.8-3.5 m).
    """
    scene = seed_scene(name)
    cams = seed_cameras(name)
    seq = rgbd_sequence(scene, cams, noise=KinectNoise() if noise is None else noise, seed=seed)
    parts = seed_object_parts(name) if THESIS_TABLE[name].kind == "object" else ()
    return SeedScan(name, THESIS_TABLE[name], scene, seq, parts)


def thesis_dimensions_text(row: ThesisRow) -> str:
    """The size as the thesis prints it (cm for objects, m for rooms)."""
    if row.kind == "object":
        return " x ".join(f"{100 * v:.2f}" for v in row.size) + " cm"
    return " x ".join(f"{v:.1f}" for v in row.size) + " m"
