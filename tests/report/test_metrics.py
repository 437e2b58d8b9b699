"""metrics.json: conversion rules, round trips, stable order, errors."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pydantic import BaseModel

from meshwright.core.errors import FormatError, ValidationError
from meshwright.report.metrics import (
    dumps_metrics,
    flatten_metrics,
    format_number,
    is_quantity,
    quantity,
    read_metrics,
    set_metric,
    to_jsonable,
    write_metrics,
)


class _Model(BaseModel):
    voxel: float = 0.01
    name: str = "a"


@dataclasses.dataclass
class _Data:
    k: int = 3


def test_round_trip_converts_numpy_nan_and_friends(tmp_path: Path) -> None:
    metrics = {
        "calibration": {
            "rms": quantity(np.float32(0.5), "px"),
            "n_images": np.int64(13),
            "ok": np.bool_(True),
            "per_image": np.array([0.25, np.nan, 1.0]),
            "grid": np.arange(4, dtype=np.uint8).reshape(2, 2),
        },
        "icp": {"fitness": float("nan"), "inf": float("inf"), "pair": (1, 2)},
        "paths": {"input": Path("/data/a.ply")},
        "config": _Model(),
        "data": _Data(),
        "labels": np.array(["a", "b"]),
        7: "int key",
    }
    path = write_metrics(metrics, tmp_path / "m" / "metrics.json")
    back = read_metrics(path)
    assert back == {
        "7": "int key",
        "calibration": {
            "grid": [[0, 1], [2, 3]],
            "n_images": 13,
            "ok": True,
            "per_image": [0.25, None, 1.0],
            "rms": {"unit": "px", "value": 0.5},
        },
        "config": {"name": "a", "voxel": 0.01},
        "data": {"k": 3},
        "icp": {"fitness": None, "inf": None, "pair": [1, 2]},
        "labels": ["a", "b"],
        "paths": {"input": "/data/a.ply"},
    }
    text = path.read_text()
    assert "NaN" not in text and "Infinity" not in text and text.endswith("}\n")
    assert type(back["calibration"]["n_images"]) is int
    unicode = write_metrics({"area": quantity(2.0, "m²")}, tmp_path / "u.json")
    assert '"m²"' in unicode.read_text(encoding="utf-8")


def test_keys_are_written_in_sorted_order(tmp_path: Path) -> None:
    a = dumps_metrics({"b": 1, "a": {"z": 1, "y": 2}})
    b = dumps_metrics({"a": {"y": 2, "z": 1}, "b": 1})
    assert a == b
    assert a.index('"a"') < a.index('"b"') and a.index('"y"') < a.index('"z"')


finite_or_not = st.floats(allow_nan=True, allow_infinity=True)
leaves = (
    st.none() | st.booleans() | st.integers(-(2**60), 2**60) | finite_or_not | st.text(max_size=8)
)
nested = st.recursive(
    leaves,
    lambda children: (
        st.lists(children, max_size=4)
        | st.dictionaries(st.text(min_size=1, max_size=6), children, max_size=4)
    ),
    max_leaves=20,
)


def _expected(value: object) -> object:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _expected(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_expected(v) for v in value]
    return value


@pytest.mark.slow
@given(st.dictionaries(st.text(min_size=1, max_size=6), nested, max_size=5))
def test_any_nested_metrics_round_trip_with_nan_as_null(metrics: dict) -> None:
    assert json.loads(dumps_metrics(metrics)) == _expected(metrics)


def test_unsupported_values_name_their_key() -> None:
    with pytest.raises(ValidationError, match=r"`metrics\.a\.b` holds a object"):
        dumps_metrics({"a": {"b": object()}})
    with pytest.raises(ValidationError, match=r"metrics\.c\[1\]"):
        dumps_metrics({"c": [1, 1j]})
    with pytest.raises(ValidationError, match="must be a mapping"):
        dumps_metrics([1, 2])  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="dtype"):
        to_jsonable(np.array(["2020-01-01"], dtype="datetime64[D]"))


def test_read_errors_are_format_errors(tmp_path: Path) -> None:
    with pytest.raises(FormatError, match="no such metrics file"):
        read_metrics(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text('{"a": 1,')
    with pytest.raises(FormatError, match=r"bad\.json: metrics file is not valid JSON \(line 1"):
        read_metrics(bad)
    bad.write_text("[1, 2]")
    with pytest.raises(FormatError, match="JSON object at the top level, got list"):
        read_metrics(bad)
    bad.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(FormatError, match="cannot read"):
        read_metrics(bad)


def test_quantity_convention_and_flatten() -> None:
    q = quantity(1.5, "mm", note="RANSAC sphere fit")
    assert q == {"value": 1.5, "unit": "mm", "note": "RANSAC sphere fit"}
    assert is_quantity(q) and is_quantity({"value": None, "unit": "px"})
    assert not is_quantity({"value": 1}) and not is_quantity({"value": 1, "unit": "px", "x": 2})
    with pytest.raises(ValidationError, match="`unit`"):
        quantity(1.0, 5)  # type: ignore[arg-type]
    rows = list(
        flatten_metrics(
            {"a": {"rms": quantity(0.4, "px"), "n": 3, "empty": {}}, "sphere": {"r": q}, "top": "x"}
        )
    )
    assert rows == [
        ("a.rms", 0.4, "px", None),
        ("a.n", 3, None, None),
        ("sphere.r", 1.5, "mm", "RANSAC sphere fit"),
        ("top", "x", None, None),
    ]


def test_set_metric_nests_and_refuses_conflicts() -> None:
    metrics: dict = {}
    set_metric(metrics, "icp.rms", quantity(0.1, "mm"))
    set_metric(metrics, "icp.iterations", 12)
    set_metric(metrics, "n", 1)
    assert metrics == {"icp": {"rms": {"value": 0.1, "unit": "mm"}, "iterations": 12}, "n": 1}
    with pytest.raises(ValidationError, match="'n' already holds a value"):
        set_metric(metrics, "n.x", 2)
    with pytest.raises(ValidationError, match=r"'icp\.rms' already holds a value"):
        set_metric(metrics, "icp.rms.value", 2)
    with pytest.raises(ValidationError, match="dotted names"):
        set_metric(metrics, "a..b", 1)


@pytest.mark.parametrize(
    ("value", "text"),
    [
        (0, "0"),
        (235412, "235,412"),
        (0.0, "0"),
        (0.41234, "0.4123"),
        (-12.5, "-12.5"),
        (1234.567, "1,234.6"),
        (2.5e-05, "2.500e-05"),
        (3.2e9, "3.200e+09"),
        (float("nan"), "n/a"),
        (True, "yes"),
    ],
)
def test_format_number(value: float, text: str) -> None:
    assert format_number(value) == text
