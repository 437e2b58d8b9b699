"""Middlebury ``_par.txt``: the templeSR ring against its README bounding box; errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from meshwright.core import FormatError, ValidationError
from meshwright.io import load
from meshwright.io.middlebury import read_middlebury_par

# README.txt: "The (tight) bounding box for the templeSparseRing model"
BOX_LO = np.array([-0.073568, 0.021728, -0.012445])
BOX_HI = np.array([0.028855, 0.181892, 0.062736])
CORNERS = np.array(
    [
        [x, y, z]
        for x in (BOX_LO[0], BOX_HI[0])
        for y in (BOX_LO[1], BOX_HI[1])
        for z in (BOX_LO[2], BOX_HI[2])
    ]
)


@pytest.fixture(scope="module")
def temple(data_dir: Path) -> Path:
    return data_dir / "multiview" / "temple_sparse_ring" / "templeSR_par.txt"


def test_temple_ring_cameras(temple: Path) -> None:
    cams = load(temple)  # dispatched on "_par.txt", not ".txt"
    assert len(cams) == 16
    assert [c.name for c in cams] == [f"templeSR{k:04d}.png" for k in range(1, 17)]
    assert all((c.width, c.height) == (640, 480) for c in cams)  # read from the PNG headers
    np.testing.assert_array_equal(cams[0].K, [[1520.4, 0, 302.32], [0, 1525.9, 246.87], [0, 0, 1]])
    np.testing.assert_array_equal(cams[0].t, [-0.0726637729648, 0.0223360353405, 0.614604845959])
    for cam in cams:
        uv, z = cam.project(CORNERS, return_depth=True)
        assert np.all(z > 0), cam.name  # every corner in front of every camera
        assert np.all(cam.in_image(uv)), cam.name  # and inside its image
        centre_px = cam.project([(BOX_LO + BOX_HI) / 2])[0]
        assert np.linalg.norm(centre_px - [319.5, 239.5]) < 100  # the object is in view centre


def test_temple_centres_form_a_ring(temple: Path) -> None:
    cams = read_middlebury_par(temple)
    C = np.array([c.center for c in cams])
    d = np.linalg.norm(C - (BOX_LO + BOX_HI) / 2, axis=1)
    assert d.min() > 0.5 and (d.max() - d.min()) / d.mean() < 0.05  # ~0.56 m from the object
    _, _, vt = np.linalg.svd(C - C.mean(axis=0))
    assert np.abs((C - C.mean(axis=0)) @ vt[2]).max() < 0.002  # coplanar within 2 mm
    # templeSR_ang.txt gives images 1 and 11 the same (lat, lon) (-180 and 180 deg)
    np.testing.assert_allclose(C[0], C[10], atol=1e-12)


def test_explicit_image_size_and_missing_image(tmp_path: Path, temple: Path) -> None:
    text = temple.read_text()
    (tmp_path / "copy_par.txt").write_text(text)
    with pytest.raises(
        FormatError, match=r"cannot find the image templeSR0001.png.*image_size=\(width, height\)"
    ):
        read_middlebury_par(tmp_path / "copy_par.txt")
    cams = read_middlebury_par(tmp_path / "copy_par.txt", image_size=(1280, 960))
    assert len(cams) == 16 and (cams[5].width, cams[5].height) == (1280, 960)
    with pytest.raises(ValidationError, match="image_size"):
        read_middlebury_par(tmp_path / "copy_par.txt", image_size=(640, 0))


def test_format_errors_name_the_line(tmp_path: Path, temple: Path) -> None:
    lines = temple.read_text().splitlines()
    path = tmp_path / "x_par.txt"
    rot = lines[1].split()
    rot[10] = "2.0"  # scale one rotation entry
    cases = [
        ("\n".join(["17", *lines[1:]]), "line 1 promises 17 cameras but the file holds only 16"),
        ("\n".join(["16", lines[1][:80], *lines[2:]]), r"line 2 \(camera 0\) must be 'imgname"),
        ("\n".join(["2", lines[1], " ".join(rot)]), r"camera 1 \(line 3\) is not rigid"),
        (
            "\n".join(["1", lines[1].replace("1520.400000", "-1520.4", 1)]),
            r"line 2 \(camera 0\): `K` focal",
        ),
        ("sixteen\n", "line 1 must hold the number of cameras"),
        ("", "is empty"),
    ]
    for text, match in cases:
        path.write_text(text)
        with pytest.raises(FormatError, match=match):
            read_middlebury_par(path, image_size=(640, 480))
