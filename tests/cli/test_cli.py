"""The command line as a user meets it: exit codes, one-line errors, real outputs."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from meshwright import __version__
from meshwright.core import Mesh, PointCloud
from meshwright.io import load, save


def run_cli(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "meshwright", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


def test_version() -> None:
    res = run_cli("--version")
    assert res.returncode == 0 and res.stdout.strip() == f"meshwright {__version__}"


def test_help_documents_units() -> None:
    res = run_cli("render", "--help")
    assert res.returncode == 0
    assert "pixels" in res.stdout and "degrees" in res.stdout


@pytest.mark.parametrize(
    ("name", "content"),
    [
        (
            "corrupt.ply",
            b"ply\nformat binary_little_endian 1.0\nelement vertex 10\nproperty float x\n",
        ),
        ("garbage.pcd", b"\x00\x01\x02 not a pcd"),
        ("empty.obj", b""),
    ],
)
def test_info_on_corrupt_file_prints_one_line_and_exits_2(
    tmp_path: Path, name: str, content: bytes
) -> None:
    path = tmp_path / name
    path.write_bytes(content)
    res = run_cli("info", path)
    assert res.returncode == 2, res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), res.stderr
    assert "Traceback" not in res.stderr


def test_info_missing_and_unknown_files(tmp_path: Path) -> None:
    res = run_cli("info", tmp_path / "nothere.ply")
    assert res.returncode == 2 and "no such file" in res.stderr
    (tmp_path / "a.weird").write_text("1 2 3\n")
    res = run_cli("info", tmp_path / "a.weird")
    assert res.returncode == 2 and "unknown file type" in res.stderr


def test_info_convert_render_roundtrip(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    cloud = PointCloud(rng.normal(size=(500, 3)), colors=rng.integers(0, 256, (500, 3)), unit="m")
    src = tmp_path / "cloud.ply"
    save(cloud, src)
    res = run_cli("info", src, "--json")
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)
    assert summary["type"] == "point cloud" and summary["points"] == 500
    assert np.allclose(summary["bounds"]["min"], cloud.points.min(axis=0))
    res = run_cli("convert", src, tmp_path / "cloud.pcd")
    assert res.returncode == 0, res.stderr
    back = load(tmp_path / "cloud.pcd")
    assert np.allclose(back.points, cloud.points, atol=1e-6)
    res = run_cli("convert", src, tmp_path / "cloud.obj")
    assert res.returncode == 2 and "point cloud without faces" in res.stderr
    png = tmp_path / "cloud.png"
    res = run_cli("render", src, png, "--view", "front", "--width", "200", "--height", "150")
    assert res.returncode == 0, res.stderr
    from PIL import Image

    img = np.asarray(Image.open(png).convert("RGB"))
    assert img.shape == (150, 200, 3) and img.std() > 1.0


def test_render_bad_view_is_a_clear_error(tmp_path: Path) -> None:
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=float)
    save(Mesh(v, [[0, 1, 2]]), tmp_path / "t.ply")
    res = run_cli("render", tmp_path / "t.ply", tmp_path / "t.png", "--view", "sideways")
    assert res.returncode == 2 and "view" in res.stderr and "Traceback" not in res.stderr
