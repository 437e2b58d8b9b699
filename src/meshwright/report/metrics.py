"""``metrics.json``: the numbers a run measured, as nested JSON, written atomically.

Convention (every pipeline follows it):

- Metrics are nested dicts, grouped by step: ``{"calibration": {"rms": ..., "n_images": 13}}``.
  The HTML report flattens them to dotted keys (``calibration.rms``).
- A value that has a unit is a **quantity**: ``{"value": 0.41, "unit": "px"}``, made with
  :func:`quantity`. The unit stays out of the key, so the report shows the number and its unit
  in separate columns and keys read as plain names (``rms``, not ``rms_px``). A quantity may
  carry a third key ``"note"`` (how it was measured, say), shown beside it.
- Unitless values are plain JSON: numbers, strings, booleans, null, or lists of them
  (counts, flags, per-image lists).
- Non-finite numbers (NaN, inf) are written as ``null`` (JSON has no NaN): a metric that could
  not be measured reads as null, and as ``None`` after :func:`read_metrics`.
- numpy scalars and arrays become Python numbers and (nested) lists; tuples become lists;
  paths become strings; pydantic models and dataclasses become dicts; dict keys become
  strings. Anything else is refused with the dotted key that held it.
- Keys are written sorted, so two runs' files diff cleanly.

Plain ``json`` does the writing; only the conversion (:func:`to_jsonable`) is ours.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import math
import os
from collections.abc import Iterator, Mapping
from pathlib import Path, PurePath
from typing import Any

import numpy as np

from meshwright.core.atomic import write_text_atomic
from meshwright.core.errors import FormatError, ValidationError

QUANTITY_KEYS = frozenset({"value", "unit"})


def quantity(value: Any, unit: str, *, note: str | None = None) -> dict[str, Any]:
    """A metric value with its unit: ``{"value": value, "unit": unit}`` (plus ``"note"``).

    Example:
        >>> quantity(0.41, "px")
        {'value': 0.41, 'unit': 'px'}
    """
    if not isinstance(unit, str):
        raise ValidationError(f"`unit` must be a string such as 'px' or 'mm', got {unit!r}")
    out: dict[str, Any] = {"value": value, "unit": unit}
    if note is not None:
        out["note"] = str(note)
    return out


def is_quantity(value: Any) -> bool:
    """Whether ``value`` is a ``{"value": ..., "unit": ...}`` quantity (optionally with note)."""
    return (
        isinstance(value, Mapping)
        and set(value) >= QUANTITY_KEYS
        and set(value) <= QUANTITY_KEYS | {"note"}
        and isinstance(value.get("unit"), str)
    )


def _float(x: float) -> float | None:
    return x if math.isfinite(x) else None


def to_jsonable(obj: Any, *, where: str = "metrics") -> Any:
    """Convert ``obj`` into plain JSON types (see the module docstring for the rules).

    Args:
        obj: nested mappings / sequences of numbers, strings, numpy values, paths, ...
        where: name used in error messages for the top level.

    Raises:
        ValidationError: a value of unsupported type, naming its dotted key.
    """
    if obj is None or isinstance(obj, str | bool):
        return obj
    if isinstance(obj, int):
        return int(obj)
    if isinstance(obj, float):
        return _float(float(obj))
    if isinstance(obj, np.generic):
        if isinstance(obj, np.bool_):
            return bool(obj)
        if isinstance(obj, np.integer):
            return int(obj)
        if isinstance(obj, np.floating):
            return _float(float(obj))
        if isinstance(obj, np.str_):
            return str(obj)
    if isinstance(obj, np.ndarray):
        if obj.dtype == object or np.issubdtype(obj.dtype, np.number) or obj.dtype == bool:
            return [to_jsonable(v, where=f"{where}[{i}]") for i, v in enumerate(obj.tolist())]
        if np.issubdtype(obj.dtype, np.str_):
            return obj.tolist()
        raise ValidationError(f"`{where}` is an array of dtype {obj.dtype}, which JSON cannot hold")
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v, where=f"{where}.{k}") for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v, where=f"{where}[{i}]") for i, v in enumerate(obj)]
    if isinstance(obj, set | frozenset):
        return sorted((to_jsonable(v, where=where) for v in obj), key=repr)
    if isinstance(obj, PurePath):
        return str(obj)
    if isinstance(obj, _dt.datetime | _dt.date):
        return obj.isoformat()
    model_dump = getattr(obj, "model_dump", None)
    if callable(model_dump):  # pydantic v2 model
        return to_jsonable(model_dump(mode="json"), where=where)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return to_jsonable(dataclasses.asdict(obj), where=where)
    raise ValidationError(
        f"`{where}` holds a {type(obj).__name__}, which metrics.json cannot store; "
        "use numbers, strings, booleans, None, lists or dicts"
    )


def dumps_metrics(metrics: Mapping[str, Any]) -> str:
    """The JSON text :func:`write_metrics` writes: sorted keys, indent 2, UTF-8, final newline."""
    if not isinstance(metrics, Mapping):
        raise ValidationError(f"`metrics` must be a mapping, got {type(metrics).__name__}")
    text = json.dumps(
        to_jsonable(metrics), indent=2, sort_keys=True, allow_nan=False, ensure_ascii=False
    )
    return text + "\n"


def write_metrics(metrics: Mapping[str, Any], path: str | os.PathLike[str]) -> Path:
    """Write ``metrics`` as JSON to ``path`` atomically.

    Args:
        metrics: nested mapping (see the module docstring: quantities, NaN -> null, ...).
        path: target file, usually ``<run folder>/metrics.json``.

    Returns:
        the path written.

    Example:
        >>> import tempfile, pathlib
        >>> p = pathlib.Path(tempfile.mkdtemp()) / "metrics.json"
        >>> _ = write_metrics({"rms": quantity(np.float32(0.5), "px"), "bad": float("nan")}, p)
        >>> read_metrics(p)
        {'bad': None, 'rms': {'unit': 'px', 'value': 0.5}}
    """
    target = Path(path)
    write_text_atomic(target, dumps_metrics(metrics))
    return target


def read_metrics(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a ``metrics.json`` file back (nulls come back as ``None``).

    Raises:
        FormatError: missing file, invalid JSON, or a top level that is not an object.
    """
    return read_json_object(path, what="metrics")


def read_json_object(path: str | os.PathLike[str], *, what: str = "JSON") -> dict[str, Any]:
    """Read a JSON file whose top level is an object; ``what`` names it in errors.

    Raises:
        FormatError: missing file, invalid JSON, or a top level that is not an object.
    """
    source = Path(path)
    try:
        text = source.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FormatError(f"no such {what} file", path=source) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise FormatError(f"cannot read {what} file: {exc}", path=source) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FormatError(
            f"{what} file is not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})",
            path=source,
        ) from None
    if not isinstance(data, dict):
        raise FormatError(
            f"{what} file must hold a JSON object at the top level, got {type(data).__name__}",
            path=source,
        )
    return data


def flatten_metrics(
    metrics: Mapping[str, Any], *, prefix: str = ""
) -> Iterator[tuple[str, Any, str | None, str | None]]:
    """Walk nested metrics in their order, yielding ``(dotted_key, value, unit, note)``.

    Quantities yield their value and unit; other leaves yield unit None. Empty mappings are
    skipped.

    Example:
        >>> list(flatten_metrics({"a": {"rms": quantity(0.4, "px"), "n": 3}}))
        [('a.rms', 0.4, 'px', None), ('a.n', 3, None, None)]
    """
    for key, value in metrics.items():
        name = f"{prefix}.{key}" if prefix else str(key)
        if is_quantity(value):
            yield name, value["value"], value["unit"], value.get("note")
        elif isinstance(value, Mapping):
            yield from flatten_metrics(value, prefix=name)
        else:
            yield name, value, None, None


def set_metric(metrics: dict[str, Any], key: str, value: Any) -> None:
    """Store ``value`` under a dotted ``key`` in nested dict ``metrics`` (creating levels).

    Raises:
        ValidationError: an empty key part, or a level that already holds a non-dict value.
    """
    parts = key.split(".") if isinstance(key, str) else []
    if not parts or any(not p for p in parts):
        raise ValidationError(f"metric key must be dotted names such as 'icp.rms', got {key!r}")
    level = metrics
    for i, part in enumerate(parts[:-1]):
        nxt = level.setdefault(part, {})
        if not isinstance(nxt, dict) or is_quantity(nxt):
            raise ValidationError(
                f"metric {'.'.join(parts[: i + 1])!r} already holds a value, cannot nest {key!r}"
            )
        level = nxt
    level[parts[-1]] = value


def format_number(value: float | int) -> str:
    """Text for a number in a table: ints with thousands separators, floats to 4 digits.

    Example:
        >>> [format_number(v) for v in (235412, 0.41234, 1234.567, 2.5e-05, float("nan"))]
        ['235,412', '0.4123', '1,234.6', '2.500e-05', 'n/a']
    """
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return f"{value:,}"
    if not math.isfinite(value):
        return "n/a"
    if value == 0:
        return "0"
    mag = abs(value)
    if mag >= 1e7 or mag < 1e-3:
        return f"{value:.3e}"
    if mag >= 1e3:
        return f"{value:,.1f}"
    return f"{value:.4g}"
