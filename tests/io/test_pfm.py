"""PFM: exact round trips (grey/RGB, both byte orders, inf/NaN), bottom-up rows, corrupt files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from meshwright.core.errors import FormatError, ValidationError
from meshwright.io.pfm import (
    encode_pfm,
    parse_pfm,
    read_disparity_pfm,
    read_pfm,
    write_disparity_pfm,
    write_pfm,
)


@pytest.mark.parametrize("little", [True, False])
@pytest.mark.parametrize("shape", [(3, 5), (4, 2, 3)])
def test_round_trip_is_exact(tmp_path: Path, little: bool, shape: tuple[int, ...]) -> None:
    rng = np.random.default_rng(1)
    img = rng.normal(size=shape).astype(np.float32)
    img.flat[0] = np.inf
    img.flat[1] = -np.inf
    path = tmp_path / "a.pfm"
    write_pfm(path, img, little_endian=little)
    back = read_pfm(path)
    assert back.dtype == np.float32 and back.shape == shape
    assert np.array_equal(back, img)
    assert list(tmp_path.iterdir()) == [path]  # no temporary left behind


def test_rows_are_stored_bottom_up_with_scale_sign_as_byte_order() -> None:
    img = np.array([[1.0, 2.0], [3.0, 4.0]], dtype=np.float32)
    data = encode_pfm(img)
    assert data.startswith(b"Pf\n2 2\n-1.0\n")
    assert np.frombuffer(data[-16:], "<f4").tolist() == [3.0, 4.0, 1.0, 2.0]
    big = encode_pfm(img, little_endian=False)
    assert big.startswith(b"Pf\n2 2\n1.0\n")
    assert np.frombuffer(big[-16:], ">f4").tolist() == [3.0, 4.0, 1.0, 2.0]
    # a Middlebury-style header with a scale magnitude other than 1
    other = b"Pf\n2 2\n-0.003906\n" + np.array([3, 4, 1, 2], "<f4").tobytes()
    assert parse_pfm(other).tolist() == [[1.0, 2.0], [3.0, 4.0]]


def test_disparity_helpers_map_invalid_to_inf_and_nan(tmp_path: Path) -> None:
    d = np.array([[1.5, np.nan], [np.inf, 0.0]], dtype=np.float32)
    path = tmp_path / "d.pfm"
    write_disparity_pfm(path, d)
    raw = read_pfm(path)
    assert np.isposinf(raw[0, 1]) and np.isposinf(raw[1, 0])
    back = read_disparity_pfm(path)
    assert back[0, 0] == 1.5 and back[1, 1] == 0.0
    assert np.isnan(back[0, 1]) and np.isnan(back[1, 0])
    write_pfm(tmp_path / "rgb.pfm", np.zeros((2, 2, 3), np.float32))
    with pytest.raises(FormatError, match="one-channel"):
        read_disparity_pfm(tmp_path / "rgb.pfm")


@pytest.mark.parametrize(
    ("data", "text"),
    [
        (b"", "not a PFM"),
        (b"P6\n2 2\n255\n", "not a PFM"),
        (b"Pf\n2\n-1\n", "bad PFM header"),
        (b"Pf\n2 2\n0\n" + bytes(16), "non-zero"),
        (b"Pf\n2 2\n-1\n" + bytes(15), "truncated"),
        (b"PF\n2 2\n-1\n" + bytes(16), "truncated"),
        (b"Pf\n0 2\n-1\n", "bad PFM size"),
        (b"Pf\n2 2\n-1e\n" + bytes(16), "scale"),
    ],
)
def test_corrupt_files_raise_format_error(tmp_path: Path, data: bytes, text: str) -> None:
    path = tmp_path / "bad.pfm"
    path.write_bytes(data)
    with pytest.raises(FormatError, match=text) as info:
        read_pfm(path)
    assert info.value.path == path


def test_missing_file_and_bad_arrays() -> None:
    with pytest.raises(FormatError, match="cannot read"):
        read_pfm("/nonexistent/x.pfm")
    with pytest.raises(ValidationError, match="shape"):
        encode_pfm(np.zeros((2, 2, 2), np.float32))
    with pytest.raises(ValidationError, match="float"):
        write_disparity_pfm("/tmp/never.pfm", np.zeros((2, 2), np.int32))


@given(st.binary(max_size=64), st.sampled_from([b"Pf\n", b"PF\n", b"Pf\n3 2\n-1\n", b""]))
def test_fuzzed_bytes_raise_only_format_error(tail: bytes, head: bytes) -> None:
    try:
        out = parse_pfm(head + tail)
    except FormatError:
        return
    assert out.dtype == np.float32 and out.ndim in (2, 3)


@pytest.mark.slow  # 1000 hypothesis cases in CI take ~6 s
@given(
    hnp.arrays(
        np.float32,
        hnp.array_shapes(min_dims=2, max_dims=2, max_side=6),
        elements=st.floats(width=32, allow_nan=False),
    ),
    st.booleans(),
)
def test_encode_parse_round_trip(img: np.ndarray, little: bool) -> None:
    assert np.array_equal(parse_pfm(encode_pfm(img, little_endian=little)), img)
