"""Inputs of the texture pipeline: the mesh, the photos and their cameras, found and checked.

Cameras come either from a cameras file (meshwright's, a bare JSON list of camera objects,
OpenCV or Open3D files: anything :func:`meshwright.io.load` reads as cameras) or, as in the
texture-mapping thesis behind seed 002, from control points marked on the mesh and in each
photo: a normalised DLT per photo (:func:`meshwright.geometry.dlt_calibration.calibrate_dlt`,
optionally refined, with shared intrinsics).

Cameras are matched to photos by name (camera ``name`` = the photo's file stem), else by order
when the counts agree; anything else is a clear error naming both lists. Every check runs
before the pipeline writes anything.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from meshwright.core.camera import Camera
from meshwright.core.errors import FormatError, TooFewPointsError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.io._images import read_texture


@dataclass(frozen=True, eq=False)
class Photos:
    """The photos and their cameras, in one order.

    Attributes:
        paths: the photo files.
        images: (h, w, 3) uint8 RGB each.
        cameras: one camera per photo, named like the photo's stem.
        matched_by: ``"name"``, ``"order"`` or ``"dlt"`` (calibrated from control points).
        unit: length unit of the cameras (and the mesh), or None.
        dlt: the DLT calibration result when the cameras came from control points, else None.
    """

    paths: tuple[Path, ...]
    images: tuple[np.ndarray, ...]
    cameras: tuple[Camera, ...]
    matched_by: str
    unit: str | None
    dlt: Any = None

    def __len__(self) -> int:
        return len(self.images)


def read_photos(paths: Sequence[str | Path]) -> tuple[tuple[Path, ...], tuple[np.ndarray, ...]]:
    """Read the photos as (h, w, 3) uint8 RGB (grey and RGBA converted).

    Raises:
        ValidationError: no photo, or two photos with the same file stem.
        FormatError: a missing or unreadable photo (naming it).
    """
    files = tuple(Path(p) for p in paths)
    if not files:
        raise ValidationError("give at least one photo (--images IMG...)")
    stems = [p.stem for p in files]
    dupes = sorted({s for s in stems if stems.count(s) > 1})
    if dupes:
        raise ValidationError(f"photos must have distinct file names; repeated: {dupes}")
    return files, tuple(read_texture(p) for p in files)


def match_cameras(
    cameras: Sequence[Camera], paths: Sequence[Path], images: Sequence[np.ndarray], source: Any
) -> tuple[tuple[Camera, ...], str]:
    """One camera per photo: by name (camera name = photo file stem or file name), else by
    order.

    Returns:
        (cameras in photo order, ``"name"`` or ``"order"``).

    Raises:
        ValidationError: neither fits (naming both lists), or a camera whose image size differs
            from its photo's.
    """
    by_name = {c.name: c for c in cameras}
    found = [by_name.get(p.stem, by_name.get(p.name)) for p in paths]
    stems = [p.stem for p in paths]
    chosen: tuple[Camera, ...]
    if all(c is not None for c in found):
        chosen = tuple(c for c in found if c is not None)
        how = "name"
    elif len(cameras) == len(paths):
        chosen = tuple(cameras)
        how = "order"
    else:
        names = [c.name for c in cameras]
        missing = [s for s in stems if s not in by_name]
        raise ValidationError(
            f"{source}: its {len(cameras)} cameras {names[:8]} do not fit the {len(paths)} "
            f"photos: no camera is named like {missing[:8]} (a camera's name must be its "
            "photo's file stem), and the counts differ, so they cannot be matched by order"
        )
    for cam, path, img in zip(chosen, paths, images, strict=True):
        if (cam.width, cam.height) != (img.shape[1], img.shape[0]):
            raise ValidationError(
                f"camera {cam.name!r} is for {cam.width}x{cam.height} px images but "
                f"{path.name} is {img.shape[1]}x{img.shape[0]} px"
                + (" (matched by order)" if how == "order" else "")
            )
    named = tuple(
        c if c.name == p.stem else c.replace(name=p.stem)
        for c, p in zip(chosen, paths, strict=True)
    )
    return named, how


def photos_with_cameras(images: Sequence[str | Path], cameras_file: str | Path) -> Photos:
    """Photos and cameras read from a cameras file (see the module docstring)."""
    from meshwright.io import load

    paths, imgs = read_photos(images)
    loaded = load(cameras_file)
    if isinstance(loaded, Camera):
        loaded = [loaded]
    if not isinstance(loaded, list) or not all(isinstance(c, Camera) for c in loaded):
        raise FormatError("holds no cameras", path=cameras_file)
    if not loaded:
        raise FormatError("holds no camera", path=cameras_file)
    cams, how = match_cameras(loaded, paths, imgs, cameras_file)
    return Photos(paths, imgs, cams, how, getattr(loaded, "unit", None))


def photos_from_control_points(
    images: Sequence[str | Path],
    control: str | Path,
    observations: str | Path,
    *,
    refine: bool = True,
    shared_intrinsics: bool = False,
) -> Photos:
    """Photos with cameras calibrated from control points by the normalised DLT.

    Each photo needs at least 6 control points (the DLT's 11 unknowns); observations must lie
    inside their photo. The control points' unit becomes the cameras' unit.

    Raises:
        TooFewPointsError: a photo with fewer than 6 control points, or a photo without any.
        ValidationError: an observation outside its photo, observations of an unknown photo.
    """
    from meshwright.geometry.dlt_calibration import calibrate_dlt
    from meshwright.io.observations import read_control_points, read_observations

    paths, imgs = read_photos(images)
    ctrl = read_control_points(control)
    obs = read_observations(observations)
    stems = [p.stem for p in paths]
    sizes = {s: (img.shape[1], img.shape[0]) for s, img in zip(stems, imgs, strict=True)}
    unknown = sorted(set(obs.camera_names) - set(stems))
    if unknown:
        raise ValidationError(
            f"{observations}: observations of {unknown[:8]}, which are not among the photos "
            f"{stems[:8]} (the camera column must be the photo's file stem)"
        )
    known = set(ctrl.names)
    for k, stem in enumerate(stems):
        if stem not in obs.camera_names:
            raise TooFewPointsError(f"{paths[k].name}: no control point observed in it")
        ci = obs.camera_names.index(stem)
        rows = np.flatnonzero(obs.camera_index == ci)
        names = [obs.point_names[i] for i in obs.point_index[rows]]
        usable = sum(n in known for n in names)
        if usable < 6:
            raise TooFewPointsError(
                f"{paths[k].name}: {usable} control points observed; the DLT needs at least 6"
            )
        w, h = sizes[stem]
        uv = obs.uv[rows]
        outside = (
            (uv[:, 0] < -0.5) | (uv[:, 1] < -0.5) | (uv[:, 0] > w - 0.5) | (uv[:, 1] > h - 0.5)
        )
        if outside.any():
            bad = [names[i] for i in np.flatnonzero(outside)[:5]]
            raise ValidationError(
                f"{paths[k].name}: control points {bad} lie outside the {w}x{h} px photo"
            )
    result = calibrate_dlt(
        ctrl,
        obs,
        image_sizes=sizes,
        iterate=False,
        refine=refine,
        shared_intrinsics=shared_intrinsics,
    )
    cams = {c.name: c for c in result.camera_list()}
    ordered = tuple(cams[s] for s in stems)
    return Photos(paths, imgs, ordered, "dlt", ctrl.unit, result)


def check_mesh(mesh: Any, path: Any) -> Mesh:
    """The mesh to texture: a triangle mesh with at least one face of non-zero area.

    Raises:
        FormatError: not a mesh, or a mesh without faces.
    """
    if not isinstance(mesh, Mesh) or mesh.n_faces == 0:
        what = "a point cloud (no faces)" if not isinstance(mesh, Mesh) else "a mesh without faces"
        raise FormatError(f"holds {what}; texturing needs a triangle mesh", path=path)
    if not np.any(mesh.face_areas() > 0):
        raise FormatError("every face of the mesh has zero area", path=path)
    return mesh
