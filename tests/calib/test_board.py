"""Boards, pattern strings, point numbering and detection (chessboards and circle grids)."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from meshwright.calib.board import (
    CalibrationBoard,
    as_gray,
    canonical_grid_order,
    detect_pattern,
    detect_patterns,
    grid_symmetries,
    parse_pattern,
    read_gray_image,
)
from meshwright.core.errors import FormatError, ValidationError
from meshwright.synth import Chessboard, chessboard_views

OPENCV_SET = "calibration/opencv_stereo_chessboard_9x6"


@pytest.fixture(scope="module")
def synth_views():
    """Six rendered 9x6 views (about 1 s), shared by the detection tests."""
    return chessboard_views(n_views=6, seed=11)


# -- pattern strings and boards ---------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "expected"),
    [("9x6", (9, 6)), ("8X6", (8, 6)), (" 7 x 7 ", (7, 7)), ("4,11", (4, 11)), ((9, 6), (9, 6))],
)
def test_parse_pattern_accepts_cols_x_rows(text: object, expected: tuple[int, int]) -> None:
    assert parse_pattern(text) == expected


@pytest.mark.parametrize("text", ["9by6", "9x", "x6", "9x6x2", "nine", "", "9.5x6"])
def test_parse_pattern_rejects_bad_strings_with_the_expected_form(text: str) -> None:
    with pytest.raises(ValidationError, match="COLSxROWS") as info:
        parse_pattern(text)
    assert repr(text) in str(info.value)


@pytest.mark.parametrize("value", [(9,), (9.5, 6), (True, 6), "1x6", (9, 1), None])
def test_parse_pattern_rejects_bad_values(value: object) -> None:
    with pytest.raises(ValidationError, match="pattern"):
        parse_pattern(value)


def test_board_rejects_unknown_kind_and_bad_square() -> None:
    with pytest.raises(ValidationError, match="chessboard, circles, acircles"):
        CalibrationBoard((9, 6), 0.025, "checkers")
    with pytest.raises(ValidationError, match="square"):
        CalibrationBoard((9, 6), 0.0)
    with pytest.raises(ValidationError, match="square"):
        CalibrationBoard((9, 6), float("nan"))


def test_object_points_match_synth_and_opencv_layouts() -> None:
    board = CalibrationBoard((9, 6), 0.025)
    np.testing.assert_array_equal(board.object_points(), Chessboard((9, 6), 0.025).object_points())
    acircles = CalibrationBoard((4, 11), 0.02, "acircles").object_points()
    # OpenCV's calibration sample: Point3f((2 * j + i % 2) * s, i * s, 0), i rows, j cols
    expected = [[(2 * j + i % 2) * 0.02, i * 0.02, 0.0] for i in range(11) for j in range(4)]
    np.testing.assert_allclose(acircles, expected, rtol=0, atol=1e-15)
    assert not board.object_points().flags.writeable


# -- numbering --------------------------------------------------------------------------------


@pytest.mark.parametrize(("pattern", "count"), [((9, 6), 4), ((7, 7), 8), ((2, 3), 4)])
def test_grid_symmetries_are_distinct_permutations(pattern: tuple[int, int], count: int) -> None:
    perms = grid_symmetries(pattern)
    n = pattern[0] * pattern[1]
    assert len(perms) == count
    np.testing.assert_array_equal(perms[0], np.arange(n))
    assert len({p.tobytes() for p in perms}) == count
    for p in perms:
        np.testing.assert_array_equal(np.sort(p), np.arange(n))
    # each one maps the lattice onto itself: distances between points are kept
    cols, _ = pattern
    lattice = np.column_stack([np.arange(n) % cols, np.arange(n) // cols]).astype(float)
    d0 = np.linalg.norm(lattice[:, None] - lattice[None], axis=2)
    for p in perms:
        d = np.linalg.norm(lattice[p][:, None] - lattice[p][None], axis=2)
        np.testing.assert_allclose(d, d0)


@given(
    roll=st.floats(-40.0, 40.0),
    scale=st.floats(5.0, 80.0),
    shift=st.tuples(st.floats(-500, 500), st.floats(-500, 500)),
    which=st.integers(0, 7),
    square=st.booleans(),
)
def test_canonical_order_undoes_any_grid_symmetry(
    roll: float, scale: float, shift: tuple[float, float], which: int, square: bool
) -> None:
    pattern = (7, 7) if square else (9, 6)
    cols, rows = pattern
    j, i = np.mgrid[0:rows, 0:cols]
    a = math.radians(roll)
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    truth = (np.column_stack([i.ravel(), j.ravel()]) * scale) @ rot.T + np.array(shift)
    perms = grid_symmetries(pattern)
    detected = truth[perms[which % len(perms)]]
    np.testing.assert_allclose(canonical_grid_order(detected, pattern), truth, atol=1e-9)


def test_canonical_order_rejects_a_wrong_point_count() -> None:
    with pytest.raises(ValidationError, match="54 points"):
        canonical_grid_order(np.zeros((53, 2)), (9, 6))


# -- images -----------------------------------------------------------------------------------


def test_read_gray_image_errors_name_the_file(tmp_path: Path) -> None:
    garbage = tmp_path / "board.jpg"
    garbage.write_bytes(b"\xff\xd8 this is not a JPEG")
    with pytest.raises(FormatError, match=r"board\.jpg.*decode") as info:
        read_gray_image(garbage)
    assert info.value.path == garbage
    with pytest.raises(FormatError, match="no such file"):
        read_gray_image(tmp_path / "missing.png")
    with pytest.raises(FormatError, match="folder"):
        read_gray_image(tmp_path)
    empty = tmp_path / "empty.png"
    empty.write_bytes(b"")
    with pytest.raises(FormatError, match="decode"):
        read_gray_image(empty)


def test_read_gray_image_reads_png_as_grey(tmp_path: Path) -> None:
    rgb = np.zeros((20, 30, 3), np.uint8)
    rgb[..., 1] = 200
    path = tmp_path / "g.png"
    assert cv2.imwrite(str(path), rgb)
    grey = read_gray_image(path)
    assert grey.shape == (20, 30) and grey.dtype == np.uint8
    assert abs(int(grey[0, 0]) - round(0.587 * 200)) <= 1


def test_as_gray_converts_and_validates() -> None:
    rgb = np.full((16, 16, 3), (255, 0, 0), np.uint8)
    assert as_gray(rgb)[0, 0] == round(0.299 * 255)
    assert as_gray(np.full((16, 16), 99.6))[0, 0] == 100
    with pytest.raises(ValidationError, match="NaN"):
        as_gray(np.full((16, 16), np.nan))
    with pytest.raises(ValidationError, match=r"\[0, 255\]"):
        as_gray(np.full((16, 16), 300.0))
    with pytest.raises(ValidationError, match="shape"):
        as_gray(np.zeros((16, 16, 2)))
    with pytest.raises(ValidationError, match="too small"):
        as_gray(np.zeros((4, 4), np.uint8))


# -- detection --------------------------------------------------------------------------------


def test_classic_detection_is_subpixel_and_numbered_like_the_board(synth_views) -> None:
    board = CalibrationBoard(synth_views.pattern, synth_views.square)
    dets = detect_patterns(synth_views.images, board, detector="classic")
    errors = np.concatenate(
        [
            np.linalg.norm(d.points - gt, axis=1)
            for d, gt in zip(dets, synth_views.corners, strict=True)
        ]
    )
    # measured: mean 0.05 px, max 0.11 px against the analytic corners
    assert errors.mean() < 0.08 and errors.max() < 0.25
    assert all(d.detector == "classic" and 2 <= d.subpix_window <= 9 for d in dets)
    assert [d.name for d in dets] == [f"view{i}" for i in range(6)]


def test_sb_detection_is_numbered_like_classic(synth_views) -> None:
    board = CalibrationBoard(synth_views.pattern, synth_views.square)
    dets = detect_patterns(synth_views.images[:3], board, detector="sb")
    for d, gt in zip(dets, synth_views.corners[:3], strict=True):
        assert d.detector == "sb" and d.subpix_window is None
        # measured: mean 0.11 px, max 0.54 px (the classic detector is the default for this)
        assert np.linalg.norm(d.points - gt, axis=1).max() < 1.0


def test_subpix_window_adapts_to_the_corner_spacing(data_dir: Path) -> None:
    """left02.jpg has 21.8 px between its closest corners: half-window floor(0.4 x 21.8)."""
    image = read_gray_image(data_dir / OPENCV_SET / "left02.jpg")
    board = CalibrationBoard((9, 6), 0.025)
    adaptive = detect_pattern(image, board, name="left02.jpg")
    fixed = detect_pattern(image, board, name="left02.jpg", subpix_window=11)
    assert adaptive.subpix_window == 8 and fixed.subpix_window == 11
    # the effect on the calibration (per-view RMS 1.2 px -> 0.2 px) is checked in test_mono
    assert np.abs(adaptive.points - fixed.points).max() > 1.0


def test_not_found_gives_a_reason_not_an_error() -> None:
    blank = np.full((120, 160), 128, np.uint8)
    det = detect_pattern(blank, CalibrationBoard((9, 6), 0.025), name="blank")
    assert not det.found and det.points is None and det.image_size == (160, 120)
    assert det.reason is not None and "9x6" in det.reason and "not found" in det.reason
    det = detect_pattern(blank, CalibrationBoard((7, 7), 0.03, "circles"), name="blank")
    assert not det.found and "circles 7x7" in (det.reason or "")


def test_detect_rejects_bad_options() -> None:
    blank = np.full((60, 80), 128, np.uint8)
    board = CalibrationBoard()
    with pytest.raises(ValidationError, match="detector"):
        detect_pattern(blank, board, detector="fast")
    with pytest.raises(ValidationError, match="subpix_window"):
        detect_pattern(blank, board, subpix_window=0)
    with pytest.raises(ValidationError, match="one path"):
        detect_patterns("left01.jpg", board)
    with pytest.raises(ValidationError, match="empty"):
        detect_patterns([], board)
    with pytest.raises(ValidationError, match="names"):
        detect_patterns([blank], board, names=["a", "b"])


def _circle_grid_image(pattern: tuple[int, int], *, asymmetric: bool, radius: int) -> np.ndarray:
    """A frontal grid of black discs on white, drawn with anti-aliasing."""
    cols, rows = pattern
    step = 4 * radius
    width = (2 * cols + 3) * step // (2 if not asymmetric else 1)
    height = (rows + 3) * step
    image = np.full((height, width), 255, np.uint8)
    for j in range(rows):
        for i in range(cols):
            x = (2 * i + j % 2) * step / 2 if asymmetric else i * step
            centre = (round((x + 1.5 * step) * 16), round((j + 1.5) * step * 16))
            cv2.circle(image, centre, radius * 16, 0, -1, cv2.LINE_AA, shift=4)
    return image


@pytest.mark.parametrize(
    ("kind", "pattern", "radius"),
    [("circles", (5, 4), 12), ("circles", (5, 4), 60), ("acircles", (4, 5), 12)],
)
def test_circle_grids_are_found_including_large_discs(
    kind: str, pattern: tuple[int, int], radius: int
) -> None:
    """Discs of radius 60 px (area 11,300 px) exceed OpenCV's default blob area of 5,000."""
    image = _circle_grid_image(pattern, asymmetric=kind == "acircles", radius=radius)
    det = detect_pattern(image, CalibrationBoard(pattern, 0.02, kind))
    assert det.found and det.points.shape == (pattern[0] * pattern[1], 2)
    # the detected centres form the board's lattice up to a similarity (frontal view)
    obj = CalibrationBoard(pattern, 0.02, kind).object_points()[:, :2]
    H, _ = cv2.findHomography(obj, det.points)
    proj = cv2.perspectiveTransform(obj.reshape(-1, 1, 2), H).reshape(-1, 2)
    assert np.abs(proj - det.points).max() < 0.5
