"""One-screen summaries of loaded objects (``meshwright info``): type, counts, bounds, fields."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from meshwright.core.camera import DISTORTION_NAMES, Camera
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud


def _bounds(points: np.ndarray) -> dict[str, list[float]] | None:
    if len(points) == 0:
        return None
    lo, hi = points.min(axis=0), points.max(axis=0)
    return {"min": lo.tolist(), "max": hi.tolist(), "size": (hi - lo).tolist()}


def _fields(attributes: Mapping[str, np.ndarray]) -> dict[str, str]:
    return {k: f"{v.dtype.name} {tuple(v.shape[1:]) or 'scalar'}" for k, v in attributes.items()}


def _meta(meta: Mapping[str, Any]) -> dict[str, Any]:
    return {
        k: v
        for k, v in meta.items()
        if k != "warnings" and isinstance(v, str | int | float | bool | list | tuple)
    }


def summarize(obj: Any) -> dict[str, Any]:
    """A JSON-ready summary of a ``PointCloud``, ``Mesh``, camera list, trajectory or image.

    Keys: ``type``, counts (``points`` / ``vertices``, ``faces``), ``bounds`` (min, max, size in
    the object's unit), ``unit``, ``fields`` (colours, normals, UVs, texture, attributes) and any
    reader ``warnings``.
    """
    if isinstance(obj, PointCloud):
        fields = [n for n, v in (("colors", obj.colors), ("normals", obj.normals)) if v is not None]
        return {
            "type": "point cloud",
            "points": len(obj),
            "unit": obj.unit,
            "bounds": _bounds(obj.points),
            "fields": fields,
            "attributes": _fields(obj.attributes),
            "meta": _meta(obj.meta),
        }
    if isinstance(obj, Mesh):
        fields = [
            n
            for n, v in (
                ("vertex_colors", obj.vertex_colors),
                ("vertex_normals", obj.vertex_normals),
                ("uvs", obj.uvs),
            )
            if v is not None
        ]
        if obj.texture is not None:
            fields.append(f"texture {obj.texture.shape[1]}x{obj.texture.shape[0]}")
        return {
            "type": "mesh",
            "vertices": obj.n_vertices,
            "faces": obj.n_faces,
            "unit": obj.unit,
            "bounds": _bounds(obj.vertices),
            "area": obj.area() if obj.n_faces else 0.0,
            "fields": fields,
            "attributes": {**_fields(obj.vertex_attributes), **_fields(obj.face_attributes)},
            "meta": _meta(obj.meta),
        }
    if isinstance(obj, Camera):
        obj = [obj]
    if isinstance(obj, Sequence) and obj and all(isinstance(c, Camera) for c in obj):
        centres = np.array([c.center for c in obj])
        meta = getattr(obj, "meta", {}) or {}
        first = obj[0]
        return {
            "type": "cameras",
            "cameras": len(obj),
            "layout": meta.get("format"),
            "unit": meta.get("unit"),
            "image_sizes": sorted({f"{c.width}x{c.height}" for c in obj}),
            "focal_px": [round(c.fx, 3) for c in obj][:8],
            "principal_point_px": [round(first.cx, 3), round(first.cy, 3)],
            "distortion": {
                "with distortion": sum(bool(np.any(c.dist)) for c in obj),
                **(
                    {k: float(v) for k, v in zip(DISTORTION_NAMES, first.dist, strict=True)}
                    if np.any(first.dist)
                    else {}
                ),
            },
            "centre_bounds": _bounds(centres),
            "names": [c.name for c in obj][:8],
        }
    if hasattr(obj, "valid_mask") and hasattr(obj, "kind"):
        return summarize_image(obj)
    poses = getattr(obj, "poses", None)
    if poses is not None:
        centres = np.array([p.t for p in poses]).reshape(-1, 3)
        steps = np.linalg.norm(np.diff(centres, axis=0), axis=1) if len(centres) > 1 else []
        return {
            "type": "trajectory",
            "poses": len(poses),
            "path_length": float(np.sum(steps)),
            "position_bounds": _bounds(centres),
            "meta": _meta(getattr(obj, "meta", {}) or {}),
        }
    return {"type": type(obj).__name__}


def summarize_image(image: Any) -> dict[str, Any]:
    """A JSON-ready summary of a :class:`~meshwright.io.raster.RasterImage` (disparity PFM,
    depth image or other image): size, valid share, value range and unit / scale.

    Keys: ``type`` (``disparity map``, ``depth image``, ``image``), ``size`` (``WxH``),
    ``channels``, ``stored_as`` (the file's pixel type), ``valid`` (pixels with a value),
    ``valid_share`` (0-1), ``range`` (min, max of the valid values) and ``median``, ``unit``
    (px, m) and ``scale`` (stored units per unit, for depth images).
    """
    values = np.asarray(image.values)
    valid = image.valid_mask()
    n = int(valid.size)
    count = int(valid.sum())
    picked = values[valid] if values.ndim == 2 else values[valid].reshape(-1)
    picked = picked[np.isfinite(picked)] if picked.dtype.kind == "f" else picked
    names = {"disparity": "disparity map", "depth": "depth image", "image": "image"}
    out: dict[str, Any] = {
        "type": names.get(image.kind, image.kind),
        "size": f"{image.width}x{image.height}",
        "channels": image.channels,
        "stored_as": image.stored_dtype,
        "valid": count,
        "valid_share": round(count / n, 6) if n else 0.0,
        "range": [float(picked.min()), float(picked.max())] if picked.size else None,
        "median": float(np.median(picked)) if picked.size else None,
    }
    if image.unit:
        out["unit"] = image.unit
    if image.scale is not None:
        out["scale"] = f"{image.scale:g} stored units per {image.unit}"
    out["meta"] = _meta(getattr(image, "meta", {}) or {})
    return out


def format_summary(summary: Mapping[str, Any]) -> str:
    """Plain-text rendering of :func:`summarize`'s dict, one ``key: value`` per line."""

    def fmt(value: Any) -> str:
        if isinstance(value, float):
            return f"{value:.6g}"
        if isinstance(value, list) and value and all(isinstance(v, float) for v in value):
            return "[" + ", ".join(f"{v:.6g}" for v in value) + "]"
        return str(value)

    lines = []
    for key, value in summary.items():
        if value in (None, {}, []) and key not in ("unit",):
            continue
        if isinstance(value, Mapping):
            lines.append(f"{key}:")
            lines.extend(f"  {k}: {fmt(v)}" for k, v in value.items())
        else:
            lines.append(f"{key}: {fmt(value) if value is not None else 'unknown'}")
    return "\n".join(lines)
