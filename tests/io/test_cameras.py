"""meshwright cameras JSON: exact round trips, bare lists, errors naming camera and field."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from meshwright.core import Camera, FormatError, RigidTransform, ValidationError
from meshwright.io import load, save
from meshwright.io.cameras import read_cameras, read_cameras_and_unit, write_cameras


def _cameras() -> list[Camera]:
    rng = np.random.default_rng(8)
    out = []
    for k in range(3):
        pose = RigidTransform.from_rotvec(rng.normal(size=3), rng.normal(size=3))
        K = [[800 + rng.uniform(), 0.3, 320.25], [0, 801.5, 239.75], [0, 0, 1]]
        out.append(Camera(640, 480, K, rng.normal(size=5) * 0.01, pose.R, pose.t, f"cam{k}"))
    return out


def _same(a: Camera, b: Camera) -> None:
    assert (a.name, a.width, a.height) == (b.name, b.width, b.height)
    for field in ("K", "dist", "R", "t"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))


def test_round_trip_is_exact(tmp_path: Path) -> None:
    cams = _cameras()
    write_cameras(cams, tmp_path / "c.json", unit="mm")
    back, unit = read_cameras_and_unit(tmp_path / "c.json")
    assert unit == "mm" and len(back) == 3
    for a, b in zip(cams, back, strict=True):
        _same(a, b)
    doc = json.loads((tmp_path / "c.json").read_text())
    assert (doc["format"], doc["version"]) == ("meshwright.cameras", 1)


def test_single_camera_registry_and_bare_list(tmp_path: Path) -> None:
    cam = _cameras()[0]
    save(cam, tmp_path / "one.json")
    (back,) = load(tmp_path / "one.json")
    _same(cam, back)
    assert read_cameras_and_unit(tmp_path / "one.json")[1] is None
    bare = [
        {"width": 4, "height": 3, "K": [[2, 0, 1.5], [0, 2, 1], [0, 0, 1]], "distortion": [0.1]}
    ]
    (tmp_path / "bare.json").write_text(json.dumps(bare))
    (cam,) = read_cameras(tmp_path / "bare.json")
    np.testing.assert_array_equal(cam.dist, [0.1, 0, 0, 0, 0])
    np.testing.assert_array_equal(cam.R, np.eye(3))


K = [[2, 0, 1.5], [0, 2, 1], [0, 0, 1]]


@pytest.mark.parametrize(
    ("doc", "match"),
    [
        ("{not json", r"not valid JSON: .* at line 1 column 2"),
        ("[" * 100_000, "not valid JSON|nested too deeply"),
        ({"format": "colmap", "cameras": []}, "`format` is 'colmap'"),
        ({"format": "meshwright.cameras", "version": 2, "cameras": []}, "version 2"),
        ({"format": "meshwright.cameras", "version": 1}, "lacks the field `cameras`"),
        ({"cameras": {"a": 1}}, "`cameras` must be a list"),
        ({"cameras": [], "unit": 5}, "`unit` must be a string"),
        ({"cameras": [{"width": 4, "height": 3, "K": K}, 7]}, "camera 1 must be a JSON object"),
        (
            {
                "cameras": [
                    {"width": 4, "height": 3, "K": K},
                    {"name": "b", "width": 4, "height": 3},
                ]
            },
            r"camera 1 \('b'\): camera entry is missing the field 'K'",
        ),
        (
            {"cameras": [{"width": 4, "height": 3, "K": [[1, 0], [0, 1]]}]},
            r"camera 0: `K` must have shape \(3, 3\), got \(2, 2\)",
        ),
        (
            {"cameras": [{"width": 4, "height": 3, "K": K, "t": [1, 2]}]},
            r"camera 0: `t` must have shape \(3\), got \(2,\)",
        ),
        (
            {
                "cameras": [
                    {"width": 4, "height": 3, "K": K, "R": [[2, 0, 0], [0, 1, 0], [0, 0, 1]]}
                ]
            },
            "camera 0: `R` must be a rotation",
        ),
        ({"cameras": [{"width": -4, "height": 3, "K": K}]}, "camera 0: `width` must be a positive"),
        (
            {"cameras": [{"width": 4, "height": 3, "K": K, "distortion": {"k9": 1}}]},
            "unknown distortion",
        ),
        (
            {"cameras": [{"width": 4, "height": 3, "K": K, "distortion": {"k1": "a"}}]},
            "camera 0: malformed field",
        ),
        (
            {"cameras": [{"width": 4, "height": 3, "K": [[np.nan, 0, 0], [0, 1, 0], [0, 0, 1]]}]},
            "non-finite",
        ),
    ],
)
def test_errors_name_camera_and_field(tmp_path: Path, doc: object, match: str) -> None:
    path = tmp_path / "bad.json"
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    with pytest.raises(FormatError, match=match):
        read_cameras(path)


def test_unreadable_and_writer_validation(tmp_path: Path) -> None:
    with pytest.raises(FormatError, match="cannot read"):
        read_cameras(tmp_path / "missing.json")
    (tmp_path / "bin.json").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(FormatError, match="not UTF-8"):
        read_cameras(tmp_path / "bin.json")
    with pytest.raises(ValidationError, match=r"`cameras\[1\]` must be a Camera"):
        write_cameras([_cameras()[0], "x"], tmp_path / "w.json")  # type: ignore[list-item]
    with pytest.raises(ValidationError, match="`unit`"):
        write_cameras(_cameras(), tmp_path / "w.json", unit=1)  # type: ignore[arg-type]
    assert not (tmp_path / "w.json").exists()
