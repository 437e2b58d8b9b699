"""Observation and control-point CSV files: round trips and clear errors."""

from __future__ import annotations

import contextlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from meshwright.core import MeshwrightError
from meshwright.core.observations import ControlPoints, Observations
from meshwright.io.observations import (
    read_control_points,
    read_observations,
    write_control_points,
    write_observations,
)


def sample_observations() -> Observations:
    rng = np.random.default_rng(0)
    uv = rng.uniform(0, 640, size=(3, 5, 2))
    uv[1, 2] = np.nan
    return Observations.from_arrays(uv, camera_names=["a.jpg", "b.jpg", "c.jpg"], sigma=0.5)


def test_observations_roundtrip(tmp_path: Path) -> None:
    obs = sample_observations()
    write_observations(obs, tmp_path / "obs.csv")
    back = read_observations(tmp_path / "obs.csv")
    assert back.camera_names == obs.camera_names and back.point_names == obs.point_names
    assert np.array_equal(back.to_dense(), obs.to_dense(), equal_nan=True)
    assert np.array_equal(back.sigma, obs.sigma)
    assert len(back) == 14 and back.rays_per_point().tolist() == [3, 3, 2, 3, 3]


def test_control_points_roundtrip(tmp_path: Path) -> None:
    cp = ControlPoints(("p1", "p2"), [[0.1, 0.2, 0.3], [1.0, 2.0, 3.0]], unit="mm")
    write_control_points(cp, tmp_path / "cp.csv")
    back = read_control_points(tmp_path / "cp.csv")
    assert back.names == cp.names and np.array_equal(back.xyz, cp.xyz) and back.unit == "mm"
    assert np.array_equal(back.lookup(["p2"]), [[1.0, 2.0, 3.0]])


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("camera,point,u\na,p,1\n", "missing"),
        ("camera,point,u,v\na,p,1,x\n", "line 2.*not a number"),
        ("camera,point,u,v\na,p,1,nan\n", "not finite"),
        ("camera,point,u,v\na,p,1\n", "expected 4 fields"),
        ("camera,point,u,v\na,p,1,2\na,p,3,4\n", "observed twice"),
        ("camera,point,u,v\n", "no observation rows"),
        ("", "no header"),
    ],
)
def test_observation_errors(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / "obs.csv"
    path.write_text(text)
    with pytest.raises(MeshwrightError, match=match):
        read_observations(path)


@pytest.mark.fuzz
@given(st.binary(max_size=300))
def test_random_bytes_raise_only_meshwright_errors(data: bytes) -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "x.csv"
        path.write_bytes(b"camera,point,u,v\n" + data)
        for reader in (read_observations, read_control_points):
            with contextlib.suppress(MeshwrightError):
                reader(path)
