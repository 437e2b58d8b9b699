"""What every command shares: common options, input checks, output paths, metrics files and
the exit-code convention. Commands are registered with :func:`command`; they load geometry
with :func:`load_cloud` / :func:`load_mesh` / :func:`load_points`, write results with
:func:`save_output` and :func:`write_output_metrics`, and report a result that failed its own
checks with :func:`check_failed`.

Exit codes (documented in ``--help`` and the README):

- 0: success, and the result passed its own checks;
- 2: bad input or options (one ``error:`` line, nothing written);
- 3: the command ran and wrote its outputs, but the result failed its checks (registration
  failed, fit diverged, mesh not converged, a filter removed nearly everything); the reasons
  are the last line (``failed: ...``). ``--allow-failed`` turns them into warnings and exit 0.

Metrics: a command writing the file ``OUT`` writes ``OUT``'s stem + ``.metrics.json`` beside it
(``crop.ply`` -> ``crop.metrics.json``), so several commands writing into one folder do not
overwrite each other; commands writing a folder write ``metrics.json`` inside it.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal, TypeVar

import numpy as np
import typer

from meshwright.core import progress
from meshwright.core.atomic import check_writable_file, check_writable_folder
from meshwright.core.errors import CheckFailedError, FormatError, TooFewPointsError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud

EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_CHECK_FAILED = 3
UNITS = ("mm", "cm", "m", "in")
FILTER_REMOVAL_LIMIT = 0.9  # share of points a filter may remove before the result "fails"

EXIT_CODES_HELP = (
    "Exit status: 0 = success, the result passed its own checks; 2 = bad input or options "
    "(one 'error:' line, nothing written); 3 = the command ran and wrote its outputs, but the "
    "result failed its checks (reasons on the last line, 'failed: ...'; --allow-failed makes "
    "it a warning and exit 0)."
)

F = TypeVar("F", bound=Callable[..., Any])


@dataclasses.dataclass
class CommandState:
    """Options and findings of the command being run (one command per process)."""

    allow_failed: bool = False
    strict: bool = False
    unit: str | None = None
    failures: list[str] = dataclasses.field(default_factory=list)
    inputs: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)


STATE = CommandState()
_ROOT: dict[str, Any] = {}


def set_root_options(**options: Any) -> None:
    """Options given before the subcommand (``meshwright --quiet cloud crop ...``)."""
    _ROOT.clear()
    _ROOT.update({k: v for k, v in options.items() if v not in (None, False)})


# -- the common options ---------------------------------------------------------------------
def _common_parameters(with_unit: bool) -> list[inspect.Parameter]:
    kw = inspect.Parameter.KEYWORD_ONLY
    params = [
        inspect.Parameter(
            "mw_quiet",
            kw,
            default=False,
            annotation=Annotated[
                bool, typer.Option("--quiet", "-q", help="No status output (stderr stays empty).")
            ],
        ),
        inspect.Parameter(
            "mw_verbose",
            kw,
            default=False,
            annotation=Annotated[
                bool,
                typer.Option("--verbose", "-v", help="More detail: stages, timings, choices."),
            ],
        ),
        inspect.Parameter(
            "mw_log",
            kw,
            default=None,
            annotation=Annotated[
                Path | None,
                typer.Option(
                    "--log", help="Append every status line, with time stamps, to this file."
                ),
            ],
        ),
        inspect.Parameter(
            "mw_allow_failed",
            kw,
            default=False,
            annotation=Annotated[
                bool,
                typer.Option(
                    "--allow-failed",
                    help="A result that fails its checks is a warning and exit 0, not exit 3.",
                ),
            ],
        ),
        inspect.Parameter(
            "mw_strict",
            kw,
            default=False,
            annotation=Annotated[
                bool,
                typer.Option(
                    "--strict",
                    help="Refuse input with non-finite (NaN/inf) points or skipped lines, and "
                    "images of odd sizes, instead of dropping them with a note.",
                ),
            ],
        ),
        inspect.Parameter(
            "mw_memory",
            kw,
            default=None,
            annotation=Annotated[
                str | None,
                typer.Option(
                    "--memory",
                    help="Memory budget, e.g. 8G, 512M or 50% (default: half of this machine's "
                    "memory); options that would need more are refused before any work.",
                ),
            ],
        ),
    ]
    if with_unit:
        params.append(
            inspect.Parameter(
                "mw_unit",
                kw,
                default=None,
                annotation=Annotated[
                    str | None,
                    typer.Option(
                        "--unit",
                        help="Length unit of inputs that state none: mm, cm, m or in. Files that "
                        "state their unit (LAS, cameras files, meshwright PLY) keep it.",
                    ),
                ],
            )
        )
    return params


def _apply_common(opts: dict[str, Any]) -> None:
    from meshwright.core.resources import set_memory_budget

    quiet = bool(opts.get("mw_quiet") or _ROOT.get("quiet"))
    progress.set_quiet(quiet)
    progress.set_verbose(bool(opts.get("mw_verbose") or _ROOT.get("verbose")))
    progress.set_log(opts.get("mw_log") or _ROOT.get("log"))
    progress.reset_warnings()
    set_memory_budget(opts.get("mw_memory") or _ROOT.get("memory"))
    unit = opts.get("mw_unit") or _ROOT.get("unit")
    if unit is not None and unit not in UNITS:
        raise ValidationError(f"`--unit` must be one of {', '.join(UNITS)}, got {unit!r}")
    STATE.allow_failed = bool(opts.get("mw_allow_failed") or _ROOT.get("allow_failed"))
    STATE.strict = bool(opts.get("mw_strict") or _ROOT.get("strict"))
    STATE.unit = unit
    STATE.failures = []
    STATE.inputs = {}


def command(
    app: typer.Typer,
    name: str,
    *,
    unit: bool = True,
    out: Literal["file", "folder"] | None = "file",
    outputs: Sequence[str] = (),
    folders: Sequence[str] = (),
    **command_options: Any,
) -> Callable[[F], F]:
    """Register ``fn`` as ``app``'s command ``name`` with the common options.

    The common options (``--quiet``, ``--verbose``, ``--log``, ``--allow-failed``, ``--strict``,
    ``--memory`` and, with ``unit``, ``--unit``) are added to the command's signature, applied
    before it runs, and removed before ``fn`` is called. Output paths are checked before any
    work: the parameter ``out`` (as a file or folder, per ``out``), the file parameters named in
    ``outputs`` and the folder parameters named in ``folders``. After ``fn`` returns, failed
    checks recorded with :func:`check_failed` end the command with exit 3 (or warnings with
    ``--allow-failed``).
    """

    def decorate(fn: F) -> F:
        signature = inspect.signature(fn, eval_str=True)
        extra = _common_parameters(unit)
        names = {p.name for p in extra}
        file_params = (["out"] if out == "file" else []) + list(outputs)
        folder_params = (["out"] if out == "folder" else []) + list(folders)

        @functools.wraps(fn)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            opts = {k: kwargs.pop(k) for k in list(kwargs) if k in names}
            _apply_common(opts)
            bound = signature.bind_partial(*args, **kwargs).arguments
            for param in file_params:
                for value in _paths(bound.get(param)):
                    check_writable_file(value)
            for param in folder_params:
                for value in _paths(bound.get(param)):
                    check_writable_folder(value)
            result = fn(*args, **kwargs)
            finish_checks()
            return result

        params = list(signature.parameters.values())
        wrapper.__signature__ = signature.replace(parameters=[*params, *extra])  # type: ignore[attr-defined]
        epilog = command_options.pop("epilog", None) or EXIT_CODES_HELP
        app.command(name, epilog=epilog, **command_options)(wrapper)
        return fn

    return decorate


def _paths(value: Any) -> list[Path]:
    if value is None:
        return []
    if isinstance(value, list | tuple):
        return [Path(v) for v in value if v is not None]
    return [Path(value)]


# -- exit code 3 ----------------------------------------------------------------------------
def check_failed(reason: str) -> None:
    """Record that the result failed one of its checks (the command still writes its outputs).

    At the end of the command the reasons become ``failed: ...`` and exit 3, or warnings with
    ``--allow-failed``.
    """
    STATE.failures.append(str(reason))


def checks_status() -> dict[str, Any]:
    """``{"status": "ok"|"failed", "failures": [...]}`` for metrics files."""
    return {"status": "failed" if STATE.failures else "ok", "failures": list(STATE.failures)}


def finish_checks() -> None:
    """End a command: raise CheckFailedError for recorded failures unless ``--allow-failed``."""
    failures, STATE.failures = list(STATE.failures), []
    if not failures:
        return
    if STATE.allow_failed:
        for reason in failures:
            progress.warn(f"result failed its check (allowed): {reason}")
        return
    raise CheckFailedError(failures)


def check_removed_share(removed: int, total: int, what: str, *, asked: bool = False) -> None:
    """Fail the result when a filter removed more than 90 % of the points, unless asked for."""
    if total and not asked and removed > FILTER_REMOVAL_LIMIT * total:
        check_failed(
            f"{what} removed {removed:,} of {total:,} points ({100.0 * removed / total:.1f} %, "
            f"more than {100 * FILTER_REMOVAL_LIMIT:.0f} %); check its parameters"
        )


# -- inputs ---------------------------------------------------------------------------------
def _record_input(path: Path, obj: Any) -> None:
    meta = getattr(obj, "meta", {}) or {}
    record: dict[str, Any] = {}
    if isinstance(obj, PointCloud):
        record["points"] = len(obj)
    elif isinstance(obj, Mesh):
        record.update(vertices=obj.n_vertices, faces=obj.n_faces)
    for key in ("dropped_nonfinite", "skipped_lines"):
        if meta.get(key):
            record[key] = int(meta[key])
    record["unit"] = getattr(obj, "unit", None)
    notes = list(meta.get("warnings", []) or [])
    if notes:
        record["notes"] = notes
    STATE.inputs[str(path)] = record


def _apply_input_rules(path: Path, obj: Any) -> Any:
    meta = getattr(obj, "meta", {}) or {}
    dropped = int(meta.get("dropped_nonfinite", 0) or 0)
    skipped = int(meta.get("skipped_lines", 0) or 0)
    if STATE.strict and (dropped or skipped):
        what = []
        if dropped:
            what.append(f"{dropped:,} points with non-finite (NaN/inf) coordinates")
        if skipped:
            what.append(f"{skipped:,} unreadable lines")
        raise FormatError(f"holds {' and '.join(what)} (refused by --strict)", path=path)
    for text in meta.get("warnings", []) or []:
        progress.note(f"{path.name}: {text}")
    file_unit = getattr(obj, "unit", None)
    if STATE.unit is not None and hasattr(obj, "replace"):
        if file_unit is None:
            obj = obj.replace(unit=STATE.unit)
        elif file_unit != STATE.unit:
            progress.warn(
                f"{path.name} states its unit as {file_unit}; --unit {STATE.unit} is ignored for it"
            )
    _record_input(path, obj)
    return obj


def load_any(path: Path) -> Any:
    """Whatever ``path`` holds, with the notes, ``--strict`` and ``--unit`` rules applied."""
    from meshwright.io import load

    return _apply_input_rules(Path(path), load(path))


def load_cloud(path: Path, *, min_points: int = 1) -> PointCloud:
    """The point cloud in ``path`` (a mesh is refused: use :func:`load_points` for vertices).

    Dropped non-finite points and skipped lines are reported (``note:``) and recorded in the
    metrics; ``--strict`` refuses them; ``--unit`` labels a cloud that states no unit.

    Raises:
        FormatError: not a point cloud. TooFewPointsError: fewer than ``min_points`` points.
    """
    obj = load_any(path)
    if isinstance(obj, Mesh):
        obj = obj.to_pointcloud()
    if not isinstance(obj, PointCloud):
        raise FormatError(f"holds a {type(obj).__name__}, not a point cloud", path=path)
    _require_points(path, obj, min_points)
    return obj


def load_points(path: Path, *, face_normals: bool = False, min_points: int = 1) -> PointCloud:
    """The points in ``path``: a cloud, or a mesh's vertices (with normals from its faces if
    ``face_normals``). Same input rules as :func:`load_cloud`."""
    obj = load_any(path)
    if isinstance(obj, Mesh):
        cloud = obj.to_pointcloud()
        if face_normals:
            normals = obj.computed_vertex_normals() if obj.n_faces else obj.vertex_normals
            cloud = cloud.replace(normals=normals)
            if normals is not None:
                usable = np.linalg.norm(np.asarray(normals), axis=1) > 1e-12
                if not usable.all():
                    progress.note(
                        f"{Path(path).name}: {int((~usable).sum()):,} vertices without a "
                        "face of non-zero area (so without a normal) left out"
                    )
                    cloud = cloud.select(usable)
        obj = cloud
    if not isinstance(obj, PointCloud):
        raise FormatError(f"holds a {type(obj).__name__}, not a point cloud or mesh", path=path)
    _require_points(path, obj, min_points)
    return obj


def load_mesh(path: Path, *, min_faces: int = 1) -> Mesh:
    """The triangle mesh in ``path`` (FormatError for anything else, or one without faces)."""
    obj = load_any(path)
    if isinstance(obj, PointCloud):
        raise FormatError(
            f"holds a point cloud ({len(obj):,} points, no faces), not a triangle mesh; mesh it "
            "first (meshwright mesh poisson|delaunay|bpa ...)",
            path=path,
        )
    if not isinstance(obj, Mesh):
        raise FormatError(f"holds a {type(obj).__name__}, not a triangle mesh", path=path)
    if obj.n_faces < min_faces:
        raise FormatError(
            f"the mesh has {obj.n_faces} faces; this command needs a triangle mesh", path=path
        )
    return obj


def _require_points(path: Path, cloud: PointCloud, min_points: int) -> None:
    if len(cloud) >= min_points:
        return
    meta = cloud.meta or {}
    dropped = int(meta.get("dropped_nonfinite", 0) or 0)
    why = f" ({dropped:,} had non-finite coordinates and were dropped)" if dropped else ""
    raise TooFewPointsError(f"{path}: holds {len(cloud)} usable points{why}; need {min_points}")


# -- units and scales -----------------------------------------------------------------------
def unit_of(obj: Any) -> str:
    """The length unit of ``obj`` for messages and metrics: its unit, or '' when unstated."""
    return getattr(obj, "unit", None) or ""


def length_text(value: float, unit: str | None) -> str:
    """``0.0031`` + ``"m"`` -> ``'0.0031 m'``; without a unit just the number."""
    text = f"{value:.4g}"
    return f"{text} {unit}" if unit else text


def data_scale(points: np.ndarray, *, sample: int = 2000) -> tuple[float, float]:
    """``(extent, spacing)`` of ``points`` (n, 3): bounding-box diagonal and the median
    nearest-neighbour distance of up to ``sample`` points (0 where undefined)."""
    from meshwright.cloud.spacing import extent, point_spacing

    return extent(points), point_spacing(points, sample=sample)


def check_length(
    value: float | None,
    option: str,
    points: np.ndarray,
    unit: str | None,
    *,
    error_above_extent: bool = False,
    error_below_spacing: bool = False,
) -> None:
    """Warn (or refuse) a length option far outside the data's scale.

    Larger than the data's extent, or smaller than a thousandth of its point spacing: a
    warning naming the extent and spacing; an error where ``error_above_extent`` /
    ``error_below_spacing`` says the result could not be meaningful.
    """
    if value is None or len(points) < 2:
        return
    extent, spacing = data_scale(points)
    scale = (
        f"the data spans {length_text(extent, unit)} with point spacing "
        f"{length_text(spacing, unit)}"
    )
    shown = f"{option} {length_text(value, unit)}"
    if extent > 0 and value > extent:
        if error_above_extent:
            raise ValidationError(f"{shown} is larger than the data: {scale}")
        progress.warn(f"{shown} is larger than the data: {scale}")
    elif spacing > 0 and value < spacing / 1000.0:
        if error_below_spacing:
            raise ValidationError(f"{shown} is far below the point spacing: {scale}")
        progress.warn(f"{shown} is less than a thousandth of the point spacing: {scale}")


def check_grid_spacing(
    spacing: float | None,
    option: str,
    points: np.ndarray,
    unit: str | None,
    *,
    bytes_per_node: int = 256,
) -> None:
    """Refuse a grid spacing that cannot give a meaningful grid over ``points``: not a finite
    length > 0, far below the point spacing, or with more nodes than the memory budget holds
    (nodes estimated from the bounding box's two largest sides)."""
    from meshwright.core.resources import check_memory

    if spacing is None:
        return
    if not (spacing > 0 and np.isfinite(spacing)):
        raise ValidationError(f"`{option}` must be a finite length > 0, got {spacing!r}")
    check_length(spacing, option, points, unit, error_below_spacing=True)
    if len(points) < 2:
        return
    sides = np.sort(np.ptp(points, axis=0))[::-1]
    nodes = (sides[0] / spacing + 1) * (sides[1] / spacing + 1)
    finest = float(np.sqrt(sides[0] * sides[1] / 1e7))
    check_memory(
        nodes * bytes_per_node,
        option=f"{option} {length_text(spacing, unit)}",
        what=f"a grid of about {nodes:,.0f} nodes",
        advice=f"use a spacing of at least {length_text(finest, unit)} (10 million nodes)",
    )


# -- outputs --------------------------------------------------------------------------------
def metrics_path_for(out: Path) -> Path:
    """``crop.ply`` -> ``crop.metrics.json`` (beside it)."""
    out = Path(out)
    return out.with_name(f"{out.stem}.metrics.json")


def save_output(obj: PointCloud | Mesh, out: Path, *, what: str = "result", **options: Any) -> None:
    """Save ``obj`` to ``out`` atomically; an empty result is refused with a clear error."""
    from meshwright.io import save

    if isinstance(obj, PointCloud) and len(obj) == 0:
        raise ValidationError(f"the {what} holds no points; nothing written to {out}")
    if isinstance(obj, Mesh) and obj.n_vertices == 0:
        raise ValidationError(f"the {what} holds no vertices; nothing written to {out}")
    save(obj, out, **options)


def command_record(name: str, **fields: Any) -> dict[str, Any]:
    """The fields every metrics file starts with: command, status, inputs, warnings, unit."""
    record: dict[str, Any] = {"command": name, **checks_status()}
    if STATE.inputs:
        record["inputs"] = dict(STATE.inputs)
    warnings = progress.collected_warnings()
    if warnings:
        record["warnings"] = warnings
    record.update(fields)
    return record


def write_output_metrics(
    out: Path, section: str, metrics: dict[str, Any], *, command_name: str | None = None
) -> Path:
    """Write ``{section: metrics}`` plus the command record to ``OUT``'s metrics file.

    Returns:
        the metrics path (``crop.ply`` -> ``crop.metrics.json``; a folder -> ``metrics.json``
        inside it).
    """
    from meshwright.report.metrics import write_metrics

    target = Path(out) / "metrics.json" if Path(out).is_dir() else metrics_path_for(out)
    record = command_record(command_name or section)
    return write_metrics({**record, section: metrics}, target)


def echo(text: str) -> None:
    """A result line on stdout (summaries a script may read); status goes to stderr."""
    typer.echo(text)


def parse_floats(text: str, option: str, count: int | None = None) -> list[float]:
    """``"1,2.5,3"`` -> ``[1.0, 2.5, 3.0]``; ValidationError naming ``option`` otherwise
    (also for NaN / inf)."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise ValidationError(f"`{option}` must be comma-separated numbers, got {text!r}") from None
    if count is not None and len(values) != count:
        raise ValidationError(
            f"`{option}` needs {count} comma-separated numbers, got {len(values)}"
        )
    if not all(np.isfinite(values)):
        raise ValidationError(f"`{option}` must hold finite numbers, got {text!r}")
    return values


def collect_option_values(args: Sequence[str], option: str) -> list[Path]:
    """The values given after ``--OPTION`` (also ``--OPTION=A``) among a command's extra
    arguments: click options take one value each, so options that take any number of files
    (``--images a.jpg b.jpg``, a shell glob) are read from the remaining arguments.

    Raises:
        ValidationError: a token that does not follow ``--OPTION``, or another unknown option.
    """
    name = option.lstrip("-")
    values: list[Path] = []
    inside = False
    for token in args:
        if token.startswith("--"):
            key, eq, value = token[2:].partition("=")
            if key != name:
                raise ValidationError(f"unknown option {token!r} (see --help)")
            inside = True
            if eq:
                values.append(Path(value))
            continue
        if not inside:
            raise ValidationError(f"unexpected argument {token!r}: give them as --{name} FILE...")
        values.append(Path(token))
    return values


def require_choice(value: str, option: str, choices: Iterable[str]) -> str:
    """``value`` if it is one of ``choices``; a ValidationError naming them otherwise."""
    allowed = list(choices)
    if value not in allowed:
        raise ValidationError(
            f"`{option}` must be {', '.join(allowed[:-1])} or {allowed[-1]}, got {value!r}"
            if len(allowed) > 1
            else f"`{option}` must be {allowed[0]}, got {value!r}"
        )
    return value
