"""The output-folder convention every meshwright pipeline follows.

A pipeline run writes everything into one folder::

    <out_dir>/
        config.json     the config it ran with + pipeline, meshwright version, time, command
        metrics.json    the numbers it measured (see meshwright.report.metrics)
        report.html     title, inputs, metrics table, figures, warnings, config
        ...             its artifacts (meshes, clouds, images, renders) by the names it chose

Use it like this (every pipeline does)::

    from meshwright.report.run import open_run
    from meshwright.report.metrics import quantity

    with open_run(out_dir, pipeline="stereo", config=cfg, command=sys.argv) as run:
        run.add_input("left image", str(left_path))
        save(mesh, run.path("mesh.ply"))                       # artifacts by name
        run.add_metric("calibration.rms", 0.41, unit="px")     # dotted key -> nested
        run.add_metrics({"sgbm": {"bad2": quantity(9.4, "%")}})
        run.render("mesh, iso view", mesh, "mesh_iso.png")     # PNG + figure in the report
        run.add_warning("3 malformed lines skipped")
    # leaving the block calls run.finish(): metrics.json + report.html

- ``config.json`` is written as soon as the run opens (atomically), so even a run that
  crashes can be repeated: ``read_run_config(out_dir)["config"]`` is the config to pass again.
- If the ``with`` block raises, the report is still written, with the error as a warning
  ("run failed: ..."), and the exception propagates.
- ``finish()`` may also be called by hand (without ``with``); it adds the wall time as the
  metric ``run.wall_time`` (seconds) and returns the report's path.
"""

from __future__ import annotations

import datetime as _dt
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path, PurePosixPath
from types import TracebackType
from typing import Any

from meshwright import __version__
from meshwright.core.atomic import ensure_folder, write_text_atomic
from meshwright.core.errors import ConfigError, FormatError, ValidationError
from meshwright.report.html import write_report
from meshwright.report.metrics import (
    dumps_metrics,
    quantity,
    read_json_object,
    set_metric,
    to_jsonable,
    write_metrics,
)

CONFIG_FILE = "config.json"
METRICS_FILE = "metrics.json"
REPORT_FILE = "report.html"


def config_to_dict(config: Mapping[str, Any] | Any) -> dict[str, Any]:
    """A config (mapping, pydantic model or dataclass) as a JSON-ready dict.

    Raises:
        ConfigError: the config is not a mapping / model, or holds values JSON cannot store.
    """
    try:
        data = to_jsonable(config, where="config")
    except ValidationError as exc:
        raise ConfigError(str(exc)) from None
    if not isinstance(data, dict):
        raise ConfigError(
            f"`config` must be a mapping, pydantic model or dataclass, got {type(config).__name__}"
        )
    return data


class RunOutput:
    """One pipeline run's output folder (see the module docstring); made by :func:`open_run`.

    Attributes:
        out_dir: the folder.
        pipeline: pipeline name ("stereo", "rgbd", ...).
        config: the config as a JSON-ready dict (as stored in config.json).
        metrics: nested metrics collected so far.
        images: ``(caption, path)`` figures for the report, in order.
        inputs: input summary for the report.
        warnings, notes: lines for the report.
        title: report title (default "meshwright <pipeline> run").
    """

    def __init__(
        self,
        out_dir: Path,
        *,
        pipeline: str,
        config: dict[str, Any],
        command: Sequence[str] | None,
        title: str | None = None,
    ) -> None:
        self.out_dir = Path(out_dir).absolute()  # relative image paths stay right
        self.pipeline = pipeline
        self.config = config
        self.command = None if command is None else [str(c) for c in command]
        self.title = title or f"meshwright {pipeline} run"
        self.created = _dt.datetime.now().astimezone()
        self.metrics: dict[str, Any] = {}
        self.images: list[tuple[str, Path]] = []
        self.inputs: dict[str, Any] = {}
        self.summary: dict[str, Any] = {}
        self.sections: list[tuple[str, str | Mapping[str, Any]]] = []
        self.warnings: list[str] = []
        self.notes: list[str] = []
        self.finished = False
        self._start = time.perf_counter()

    # -- files ----------------------------------------------------------------------------
    def path(self, name: str) -> Path:
        """``out_dir / name`` for an artifact; sub-folders in ``name`` are created.

        Raises:
            ValidationError: ``name`` is absolute or leaves the folder (``..``).
        """
        rel = PurePosixPath(str(name).replace("\\", "/"))
        if not str(name) or rel.is_absolute() or ".." in rel.parts:
            raise ValidationError(
                f"artifact name must be a relative path inside the run folder, got {name!r}"
            )
        target = self.out_dir.joinpath(*rel.parts)
        ensure_folder(target.parent)
        return target

    # -- report content -------------------------------------------------------------------
    def add_image(self, caption: str, path: str | os.PathLike[str]) -> Path:
        """Show an image file (relative names are inside the run folder) in the report."""
        p = Path(path)
        p = p if p.is_absolute() else self.out_dir / p
        self.images.append((str(caption), p))
        return p

    def render(self, caption: str, obj: Any, name: str, **options: Any) -> Path | None:
        """Render a Mesh / PointCloud to ``name`` (a .png in the folder) and add it as a figure.

        ``options`` go to :func:`meshwright.report.render.render_to_png` (view, ``up``, which
        may be ``"auto"``, colormap, ...). A picture that would be blank (nothing in view) is
        not written: the report and the console get a warning instead, and None is returned.
        """
        from meshwright.core import progress
        from meshwright.report.render import BlankPictureError, render_to_png

        try:
            path = render_to_png(obj, self.path(name), **options)
        except BlankPictureError as exc:
            message = f"{caption}: {exc}; the picture {name} was left out"
            progress.warn(message)
            self.add_warning(message)
            return None
        return self.add_image(caption, path)

    def add_metric(self, key: str, value: Any, *, unit: str | None = None) -> None:
        """Record one metric under a dotted key (``"icp.rms"``), as a quantity if ``unit``."""
        set_metric(self.metrics, key, value if unit is None else quantity(value, unit))

    def add_metrics(self, metrics: Mapping[str, Any], *, prefix: str | None = None) -> None:
        """Merge nested ``metrics`` (optionally under a dotted ``prefix``)."""
        for key, value in metrics.items():
            self.add_metric(f"{prefix}.{key}" if prefix else str(key), value)

    def add_input(self, name: str, value: Any) -> None:
        """Add a line to the report's input summary (file name, point count, unit, ...)."""
        self.inputs[str(name)] = value

    def add_summary(self, name: str, value: Any, *, unit: str | None = None) -> None:
        """Add a headline result to the report's summary table (a quantity if ``unit``)."""
        self.summary[str(name)] = value if unit is None else quantity(value, unit)

    def add_section(self, heading: str, content: str | Mapping[str, Any]) -> None:
        """Add a headed block of text or a table to the report."""
        self.sections.append((str(heading), content))

    def add_warning(self, text: str) -> None:
        """Add a warning line (shown highlighted near the top of the report)."""
        self.warnings.append(str(text))

    def add_note(self, text: str) -> None:
        """Add an informational note."""
        self.notes.append(str(text))

    # -- finishing ------------------------------------------------------------------------
    def finish(self, *, embed_images: bool = False) -> Path:
        """Write metrics.json and report.html (atomically); returns the report's path.

        Calling it again rewrites both with whatever was added since.
        """
        set_metric(
            self.metrics,
            "run.wall_time",
            quantity(round(time.perf_counter() - self._start, 3), "s"),
        )
        dumps_metrics(self.metrics)  # fail on unstorable values before writing anything
        write_metrics(self.metrics, self.out_dir / METRICS_FILE)
        report = write_report(
            self.out_dir,
            title=self.title,
            metrics=self.metrics,
            images=self.images,
            config=self.config,
            inputs=self.inputs,
            summary=self.summary,
            sections=self.sections,
            notes=self.notes,
            warnings=self.warnings,
            pipeline=self.pipeline,
            command=self.command,
            created=self.created,
            embed_images=embed_images,
            filename=REPORT_FILE,
        )
        self.finished = True
        return report

    def __enter__(self) -> RunOutput:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc is not None:
            self.add_warning(f"run failed: {type(exc).__name__}: {exc}")
        self.finish()

    def __repr__(self) -> str:
        return f"RunOutput({str(self.out_dir)!r}, pipeline={self.pipeline!r})"


def open_run(
    out_dir: str | os.PathLike[str],
    *,
    pipeline: str,
    config: Mapping[str, Any] | Any,
    command: Sequence[str] | None = None,
    title: str | None = None,
    exist_ok: bool = True,
) -> RunOutput:
    """Create (or reuse) a run folder and write its ``config.json``.

    Args:
        out_dir: the folder; created with its parents.
        pipeline: pipeline name, e.g. ``"stereo"``.
        config: the config the run uses: a mapping, a pydantic model (``model_dump(mode=
            "json")``) or a dataclass.
        command: the command line (e.g. ``sys.argv``), recorded if given.
        title: report title.
        exist_ok: allow a folder that already holds files (they may be overwritten); if
            False, a non-empty folder raises ConfigError.

    Returns:
        the :class:`RunOutput`; use it as a context manager or call ``finish()``.

    Raises:
        ConfigError: bad config, or a non-empty folder with ``exist_ok=False``.
    """
    if not isinstance(pipeline, str) or not pipeline.strip():
        raise ConfigError(f"`pipeline` must be a non-empty name, got {pipeline!r}")
    folder = Path(out_dir)
    if folder.exists() and not folder.is_dir():
        raise ConfigError(f"output folder {folder} exists and is a file")
    if not exist_ok and folder.is_dir() and any(folder.iterdir()):
        raise ConfigError(
            f"output folder {folder} is not empty; choose another or allow overwriting"
        )
    ensure_folder(folder)
    run = RunOutput(
        folder, pipeline=pipeline, config=config_to_dict(config), command=command, title=title
    )
    record = {
        "pipeline": pipeline,
        "meshwright_version": __version__,
        "created": run.created.isoformat(timespec="seconds"),
        "command": run.command,
        "config": run.config,
    }
    write_text_atomic(folder / CONFIG_FILE, dumps_metrics(record))
    return run


def read_run_config(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a run's ``config.json`` (give the file or its folder).

    Returns:
        the record: ``pipeline``, ``meshwright_version``, ``created``, ``command`` and
        ``config`` (the dict to run with again).

    Raises:
        FormatError: missing or malformed file.
    """
    source = Path(path)
    if source.is_dir():
        source = source / CONFIG_FILE
    record = read_json_object(source, what="run config")
    missing = [k for k in ("pipeline", "config") if k not in record]
    if missing or not isinstance(record.get("config"), dict):
        raise FormatError(
            f"not a meshwright run config: missing {', '.join(missing) or 'a config object'}",
            path=source,
        )
    return record
