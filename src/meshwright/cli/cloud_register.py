"""``meshwright cloud transform|icp``: move a cloud by a known matrix, refine a pair by ICP.

- ``transform IN (--matrix M.txt | --poses poses.json [--name KEY]) --out OUT``: applies a 4x4
  rigid motion or similarity (checked by :func:`meshwright.cloud.transforms.motion_from_matrix`)
  read with :mod:`meshwright.io.poses` (matrix text, or an entry of ``register``'s
  ``poses.json``, current or old layout).
- ``icp SOURCE TARGET --out OUT``: :func:`meshwright.cloud.icp.icp` with its failure checks;
  writes the aligned source, ``OUT-stem.matrix.txt`` (source -> target) and the metrics; a
  failed check ends with exit 3 after the outputs are written.

The commands parse options and files; the algorithms live in :mod:`meshwright.cloud`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

from meshwright.cli import common
from meshwright.core import progress
from meshwright.core.errors import ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.core.transform import RigidTransform, SimilarityTransform

_OUT_HELP = "Output point cloud (PLY, PCD, XYZ, ...); OUT-stem.metrics.json is written beside it."
ICP_DISTANCE_SPACINGS = 5.0  # default capture radius: this many point spacings


def matrix_path_for(out: Path) -> Path:
    """``aligned.ply`` -> ``aligned.matrix.txt`` (beside it)."""
    return Path(out).with_name(f"{Path(out).stem}.matrix.txt")


def read_motion(
    path: Path, *, name: str | None = None, default_name: str | None = None
) -> tuple[RigidTransform | SimilarityTransform, dict[str, Any]]:
    """The transform in a matrix text file or in one entry of a ``poses.json``.

    For a ``.json`` file the entry is ``name``, else the one named ``default_name`` (the input
    cloud's file name), else the only one. Returns (transform, description for the metrics).

    Raises:
        FormatError: unreadable file. ValidationError: no such entry, several to choose from,
            or a matrix that is not a rigid motion or similarity.
    """
    from meshwright.cloud.transforms import motion_from_matrix
    from meshwright.io.poses import read_matrix_text, read_poses

    source: dict[str, Any] = {"file": str(path)}
    if Path(path).suffix.lower() == ".json":
        doc = read_poses(path)
        keys = list(doc.poses)
        if name is not None:
            if name not in doc.poses:
                raise ValidationError(
                    f"{path} holds no pose named {name!r}; it holds {_listing(keys)}"
                )
            key = name
        elif default_name is not None and default_name in doc.poses:
            key = default_name
        elif len(keys) == 1:
            key = keys[0]
        else:
            raise ValidationError(
                f"{path} holds {len(keys)} poses ({_listing(keys)}); pick one with --name"
            )
        matrix = doc.poses[key]
        source.update(
            {"pose": key, "direction": doc.direction, "reference": doc.reference, "unit": doc.unit}
        )
        what = f"{path} pose {key!r}"
    else:
        if name is not None:
            raise ValidationError(f"--name picks an entry of a poses.json; {path} is a matrix file")
        matrix = read_matrix_text(path)
        what = str(path)
    return motion_from_matrix(matrix, what=f"the matrix in {what}"), source


def relative_motion(
    path: Path, source: str, target: str
) -> tuple[RigidTransform | SimilarityTransform, dict[str, Any]]:
    """source -> target from a ``poses.json`` holding both (scan -> reference each):
    ``inv(T[target]) @ T[source]``; (transform, description for the metrics)."""
    from meshwright.cloud.transforms import motion_from_matrix
    from meshwright.io.poses import read_poses

    doc = read_poses(path)
    missing = [name for name in (source, target) if name not in doc.poses]
    if missing:
        raise ValidationError(
            f"{path} holds no pose for {' and '.join(missing)} (it holds "
            f"{_listing(list(doc.poses))}); name the entry to use with --init-name"
        )
    what = f"the matrix in {path}"
    Ts = motion_from_matrix(doc.poses[source], what=f"{what} pose {source!r}")
    Tt = motion_from_matrix(doc.poses[target], what=f"{what} pose {target!r}")
    relative = motion_from_matrix(
        Tt.inverse().as_matrix() @ Ts.as_matrix(), what=f"inv(T[{target}]) @ T[{source}]"
    )
    description = {
        "file": str(path),
        "pose": f"inv(T[{target}]) @ T[{source}]",
        "direction": doc.direction,
        "reference": doc.reference,
        "unit": doc.unit,
    }
    return relative, description


def _listing(keys: list[str]) -> str:
    shown = ", ".join(keys[:8])
    return shown + (f", ... ({len(keys)} in all)" if len(keys) > 8 else "")


def _motion_metrics(T: RigidTransform | SimilarityTransform, unit: str) -> dict[str, Any]:
    from meshwright.report.metrics import quantity

    scale = T.s if isinstance(T, SimilarityTransform) else 1.0
    angle = float(np.degrees(RigidTransform(T.R, T.t).rotation_angle()))
    return {
        "matrix": T.as_matrix().tolist(),
        "kind": "similarity" if isinstance(T, SimilarityTransform) else "rigid",
        "scale": scale,
        "rotation": quantity(angle, "deg"),
        "translation": quantity(float(np.linalg.norm(T.t)), unit),
    }


def _same_unit(a: PointCloud, b: PointCloud, what: str) -> str | None:
    ua, ub = a.unit, b.unit
    if ua is not None and ub is not None and ua != ub:
        raise ValidationError(f"{what} are in different units ({ua} and {ub}); convert one first")
    return ua if ua is not None else ub


def transform_command(
    cloud_in: Annotated[Path, typer.Argument(metavar="IN", help="Input point cloud.")],
    out: Annotated[Path, typer.Option("--out", help=_OUT_HELP)],
    matrix: Annotated[
        Path | None,
        typer.Option(
            "--matrix",
            help="Text file with a 4x4 matrix (16 numbers, or 12: the top three rows; '#' "
            "comments): a rigid motion or similarity, p_out = T @ p_in.",
        ),
    ] = None,
    poses: Annotated[
        Path | None,
        typer.Option(
            "--poses",
            help="poses.json of `meshwright register` (scan -> reference, p_ref = T @ p_scan): "
            "moves IN into the reference frame.",
        ),
    ] = None,
    name: Annotated[
        str | None,
        typer.Option(
            "--name",
            help="Entry of --poses to apply (default: the one named like IN, or the only one).",
        ),
    ] = None,
    invert: Annotated[
        bool,
        typer.Option("--invert", help="Apply the inverse (e.g. reference -> scan)."),
    ] = False,
) -> None:
    """Move a point cloud by a rigid motion or similarity (normals and covariances follow)."""
    if (matrix is None) == (poses is None):
        raise ValidationError("give exactly one of `--matrix` and `--poses`")
    if name is not None and poses is None:
        raise ValidationError("`--name` picks an entry of `--poses`")
    path = matrix if matrix is not None else poses
    assert path is not None
    T, source = read_motion(path, name=name, default_name=cloud_in.name)
    cloud = common.load_cloud(cloud_in)
    unit = common.unit_of(cloud)
    pose_unit = source.get("unit")
    if pose_unit and cloud.unit and pose_unit != cloud.unit:
        raise ValidationError(
            f"{path} states its translations in {pose_unit}, but {cloud_in.name} is in "
            f"{cloud.unit}; convert the cloud first"
        )
    if invert:
        T = T.inverse()
    moved = cloud.transformed(T)
    metrics = {
        "points": len(moved),
        "source": source,
        "inverted": invert,
        **_motion_metrics(T, unit),
    }
    common.save_output(moved, out, what="transformed cloud")
    common.write_output_metrics(out, "transform", metrics, command_name="cloud transform")
    kind = metrics["kind"]
    scale = f", scale {metrics['scale']:.6g}" if kind == "similarity" else ""
    common.echo(
        f"moved {len(moved):,} points by a {kind} transform (rotation "
        f"{metrics['rotation']['value']:.4g} deg, translation "
        f"{common.length_text(metrics['translation']['value'], unit)}{scale}) -> {out}"
    )


def icp_command(
    source_in: Annotated[Path, typer.Argument(metavar="SOURCE", help="Cloud to move.")],
    target_in: Annotated[Path, typer.Argument(metavar="TARGET", help="Fixed cloud.")],
    out: Annotated[
        Path,
        typer.Option(
            "--out",
            help="Aligned source cloud; OUT-stem.matrix.txt (source -> target, p_target = T @ "
            "p_source) and OUT-stem.metrics.json are written beside it.",
        ),
    ],
    init: Annotated[
        Path | None,
        typer.Option(
            "--init",
            help="Starting guess, source -> target: a 4x4 matrix text file, or a poses.json "
            "of `meshwright register` holding both SOURCE and TARGET (the guess is then "
            "inv(T[TARGET]) @ T[SOURCE]), or one of its entries with --init-name. "
            "Default: identity.",
        ),
    ] = None,
    init_name: Annotated[
        str | None,
        typer.Option(
            "--init-name", help="Entry of an --init poses.json to use as source -> target."
        ),
    ] = None,
    max_distance: Annotated[
        float | None,
        typer.Option(
            "--max-distance",
            help="Correspondence capture radius of the first stage, clouds' unit (default: 5 "
            "point spacings of the sparser cloud). Must exceed the initial misalignment.",
        ),
    ] = None,
    method: Annotated[
        str,
        typer.Option(
            "--method",
            help="point-to-plane (target normals; estimated when missing) or point-to-point.",
        ),
    ] = "point-to-plane",
    kernel: Annotated[
        str,
        typer.Option(
            "--kernel",
            help="Robust loss of point-to-plane: tukey, huber or none (point-to-point: none).",
        ),
    ] = "tukey",
    iterations: Annotated[
        int, typer.Option("--iterations", min=1, help="Most ICP iterations per stage (count).")
    ] = 50,
    stages: Annotated[
        int,
        typer.Option(
            "--stages",
            min=1,
            help="Coarse-to-fine stages: the capture radius halves from --max-distance at each, "
            "down to 1.5 point spacings (a wide radius captures a far guess, a narrow one does "
            "not bias a partial overlap). 1 = plain ICP at --max-distance, as PCL and Open3D.",
        ),
    ] = 3,
) -> None:
    """Refine the alignment of SOURCE onto TARGET by ICP, with failure checks.

    Checks beyond fitness and RMSE: overlap both ways, the median point-to-plane residual
    against the capture radius, and normal agreement. A failed check writes every output and
    exits 3.
    """
    from meshwright.cloud.icp import MIN_POINTS, icp_coarse_to_fine
    from meshwright.cloud.spacing import point_spacing
    from meshwright.core.atomic import check_writable_file
    from meshwright.io.poses import write_matrix_text
    from meshwright.report.metrics import quantity

    common.require_choice(method, "--method", ("point-to-plane", "point-to-point"))
    common.require_choice(kernel, "--kernel", ("tukey", "huber", "none"))
    if max_distance is not None and not (max_distance > 0 and np.isfinite(max_distance)):
        raise ValidationError(f"`--max-distance` must be a finite length > 0, got {max_distance!r}")
    if init_name is not None and init is None:
        raise ValidationError("`--init-name` picks an entry of an `--init` poses.json")
    matrix_out = matrix_path_for(out)
    check_writable_file(matrix_out)
    start: RigidTransform | None = None
    init_source: dict[str, Any] | None = None
    if init is not None:
        if init.suffix.lower() == ".json" and init_name is None:
            guess, init_source = relative_motion(init, source_in.name, target_in.name)
        else:
            guess, init_source = read_motion(init, name=init_name)
        if isinstance(guess, SimilarityTransform):
            raise ValidationError(
                f"--init {init} holds a similarity (scale {guess.s:.6g}); ICP refines a rigid "
                "motion: scale the source first with `meshwright cloud transform`"
            )
        start = guess
    source = common.load_cloud(source_in, min_points=MIN_POINTS)
    target = common.load_cloud(target_in, min_points=MIN_POINTS)
    unit_value = _same_unit(source, target, "SOURCE and TARGET")
    unit = unit_value or ""
    spacing = max(point_spacing(source.points), point_spacing(target.points))
    if max_distance is None:
        max_distance = ICP_DISTANCE_SPACINGS * spacing
        progress.note(
            f"--max-distance {common.length_text(max_distance, unit)} "
            f"({ICP_DISTANCE_SPACINGS:g} point spacings)"
        )
    else:
        common.check_length(max_distance, "--max-distance", target.points, unit)
    algo = "point_to_plane" if method == "point-to-plane" else "point_to_point"
    with progress.status(f"ICP ({method}, capture {common.length_text(max_distance, unit)})"):
        result, radii = icp_coarse_to_fine(
            source.replace(attributes={}),
            target.replace(attributes={}),
            max_distance=max_distance,
            stages=stages,
            min_distance=min(max_distance, 1.5 * spacing),
            init=start,
            method=algo,
            kernel=kernel,
            max_iterations=iterations,
        )
    progress.debug("capture radii: " + ", ".join(common.length_text(r, unit) for r in radii))
    T = result.transform
    chk = result.check
    assert chk is not None
    if not result.ok:
        common.check_failed("ICP alignment failed its checks: " + "; ".join(result.reasons))
    aligned = source.transformed(T)
    correction = T @ (start or RigidTransform.identity()).inverse()
    metrics = {
        "source": str(source_in),
        "target": str(target_in),
        "method": method,
        "kernel": kernel if method == "point-to-plane" else "none",
        "max_distance": quantity(max_distance, unit),
        "max_iterations": iterations,
        "capture_radii": [quantity(r, unit) for r in radii],
        "init": None
        if start is None or init_source is None
        else {**init_source, "matrix": start.as_matrix().tolist()},
        "direction": "source -> target (p_target = T @ p_source)",
        **_motion_metrics(T, unit),
        "correction_from_init": _motion_metrics(correction, unit),
        "fitness": result.fitness,
        "inlier_rmse": quantity(result.inlier_rmse, unit),
        "correspondences": result.correspondences,
        "overlap_source": chk.overlap_source,
        "overlap_target": chk.overlap_target,
        "residual_median": quantity(chk.residual_median, unit),
        "residual_ratio": chk.residual_ratio,
        "normal_agreement": chk.normal_agreement,
        "normal_required": chk.normal_required,
        "normal_consistency": chk.normal_consistency,
        "ok": result.ok,
        "reasons": list(result.reasons),
        "matrix_file": str(matrix_out),
    }
    common.save_output(aligned, out, what="aligned source")
    write_matrix_text(
        matrix_out,
        T.as_matrix(),
        comment=f"ICP {source_in.name} -> {target_in.name}: p_target = T @ p_source"
        + (f" (unit {unit})" if unit else ""),
    )
    common.write_output_metrics(out, "icp", metrics, command_name="cloud icp")
    common.echo(
        f"ICP {source_in.name} -> {target_in.name}: fitness {result.fitness:.3f}, RMSE "
        f"{common.length_text(result.inlier_rmse, unit)}, overlap {chk.overlap_source:.0%} / "
        f"{chk.overlap_target:.0%}, rotation {metrics['rotation']['value']:.4g} deg; "
        f"{'checks passed' if result.ok else 'CHECK FAILED'} -> {out}, {matrix_out}"
    )


def register(app: typer.Typer) -> None:
    """Add the ``transform`` and ``icp`` commands to ``app`` (the ``cloud`` sub-app)."""
    common.command(app, "transform")(transform_command)
    common.command(app, "icp")(icp_command)
