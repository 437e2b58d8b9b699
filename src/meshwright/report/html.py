"""``report.html``: one self-contained page per run: metrics, renders, config and warnings.

The page has inline CSS and no scripts or network resources. Images are linked by a relative
path from the report's folder (small file; keep the folder together) or, with
``embed_images=True``, embedded as base64 ``data:`` URIs (one portable file). Every text that
comes from data (titles, keys, values, notes, captions, config) goes through
:func:`html.escape`.

Metrics follow :mod:`meshwright.report.metrics`: nested dicts become dotted keys, quantities
show their unit in a column of its own, numbers get 4 significant digits (:func:`format_number`).

Hand-written: a page template is a few dozen lines of f-strings; a template engine (jinja2)
would add a dependency for no gain.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import json
import mimetypes
import os
import shlex
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from meshwright import __version__
from meshwright.core.atomic import ensure_folder, write_text_atomic
from meshwright.core.errors import ValidationError
from meshwright.report.metrics import flatten_metrics, format_number, is_quantity, to_jsonable

_LIST_SHOWN = 8

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 2rem auto;
       max-width: 1100px; padding: 0 1rem; color: #222; line-height: 1.45; }
h1 { margin-bottom: .2rem; } h2 { margin-top: 2rem; border-bottom: 1px solid #ddd; }
.meta { color: #666; font-size: .9rem; }
table { border-collapse: collapse; margin: .5rem 0; font-size: .92rem; }
th, td { border-bottom: 1px solid #e5e5e5; padding: .25rem .8rem; text-align: left;
         vertical-align: top; }
th { background: #f5f5f5; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
td.key { font-family: ui-monospace, Menlo, Consolas, monospace; }
td.unit, td.note { color: #555; }
.warnings { background: #fff4e0; border-left: 4px solid #f0a020; padding: .5rem 1rem; }
.notes { background: #eef5ff; border-left: 4px solid #4a80d0; padding: .5rem 1rem; }
.figures { display: flex; flex-wrap: wrap; gap: 1rem; }
figure { margin: 0; max-width: 520px; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: .88rem; color: #444; }
pre { background: #f7f7f7; border: 1px solid #e0e0e0; padding: .8rem; overflow-x: auto;
      font-size: .85rem; }
"""


def format_metric(value: Any) -> tuple[str, bool]:
    """Table text for one metric value, and whether it is numeric (right-aligned)."""
    if value is None:
        return "n/a", True
    if isinstance(value, bool):
        return ("yes" if value else "no"), False
    if isinstance(value, int | float):
        return format_number(value), True
    if isinstance(value, list | tuple):
        shown = [format_metric(v)[0] for v in value[:_LIST_SHOWN]]
        more = f", … ({len(value)} values)" if len(value) > _LIST_SHOWN else ""
        return "[" + ", ".join(shown) + more + "]", False
    if isinstance(value, Mapping):
        return json.dumps(to_jsonable(value), sort_keys=True), False
    return str(value), False


def _esc(text: Any) -> str:
    return html.escape(str(text), quote=True)


def metrics_table(metrics: Mapping[str, Any]) -> str:
    """HTML table of flattened metrics: key, value, unit (and note where any is given)."""
    rows = list(flatten_metrics(to_jsonable(metrics)))
    if not rows:
        return "<p>No metrics were recorded.</p>"
    with_notes = any(note for *_, note in rows)
    head = "<tr><th>metric</th><th>value</th><th>unit</th>" + (
        "<th>note</th></tr>" if with_notes else "</tr>"
    )
    body = []
    for key, value, unit, note in rows:
        text, numeric = format_metric(value)
        cells = (
            f'<td class="key">{_esc(key)}</td>'
            f'<td class="{"num" if numeric else "text"}">{_esc(text)}</td>'
            f'<td class="unit">{_esc(unit or "")}</td>'
        )
        if with_notes:
            cells += f'<td class="note">{_esc(note or "")}</td>'
        body.append(f"<tr>{cells}</tr>")
    return "<table>\n" + head + "\n" + "\n".join(body) + "\n</table>"


def mapping_table(data: Mapping[str, Any]) -> str:
    """Two-column HTML table for a flat summary (input files, sizes, ...); nested -> dotted."""
    rows = []
    for key, value, unit, _ in flatten_metrics(to_jsonable(data)):
        text, numeric = format_metric(value)
        suffix = f" {unit}" if unit else ""
        rows.append(
            f'<tr><td class="key">{_esc(key)}</td>'
            f'<td class="{"num" if numeric else "text"}">{_esc(text + suffix)}</td></tr>'
        )
    return "<table>\n" + "\n".join(rows) + "\n</table>" if rows else ""


def _image_src(path: Path, out_dir: Path, embed: bool) -> str:
    if embed:
        mime = mimetypes.guess_type(path.name)[0] or "application/octet-stream"
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        return f"data:{mime};base64,{data}"
    rel = os.path.relpath(path.resolve(), out_dir.resolve())
    return Path(rel).as_posix()


def _section_body(content: Any) -> str:
    if isinstance(content, Mapping):
        if any(is_quantity(v) or isinstance(v, Mapping) for v in content.values()):
            return metrics_table(content)
        return mapping_table(content)
    if isinstance(content, str):
        return "\n".join(f"<p>{_esc(p)}</p>" for p in content.split("\n\n") if p.strip())
    raise ValidationError(f"a report section holds text or a mapping, got {type(content).__name__}")


def _list_block(items: Sequence[str], css: str, heading: str) -> str:
    if not items:
        return ""
    lis = "\n".join(f"<li>{_esc(item)}</li>" for item in items)
    return f'<h2>{_esc(heading)}</h2>\n<div class="{css}"><ul>\n{lis}\n</ul></div>'


def write_report(
    out_dir: str | os.PathLike[str],
    *,
    title: str,
    metrics: Mapping[str, Any],
    images: Sequence[tuple[str, str | os.PathLike[str]]] = (),
    config: Mapping[str, Any] | Any | None = None,
    inputs: Mapping[str, Any] | None = None,
    summary: Mapping[str, Any] | None = None,
    sections: Sequence[tuple[str, str | Mapping[str, Any]]] = (),
    notes: Sequence[str] = (),
    warnings: Sequence[str] = (),
    pipeline: str | None = None,
    command: Sequence[str] | None = None,
    created: _dt.datetime | None = None,
    embed_images: bool = False,
    filename: str = "report.html",
) -> Path:
    """Write ``<out_dir>/report.html`` atomically and return its path.

    Args:
        out_dir: the run folder (created if missing); relative image links start here.
        title: page title.
        metrics: nested metrics (see :mod:`meshwright.report.metrics`), shown as one table.
        images: ``(caption, path)`` pairs, in order; a missing file becomes a warning.
        config: the configuration the run used (mapping, pydantic model or dataclass), shown
            as pretty-printed JSON.
        inputs: summary of the inputs (file names, point counts, units), a two-column table.
        summary: the headline results (a few metrics a reader looks for first), shown as a
            table at the top; the full ``metrics`` table follows the figures.
        sections: extra ``(heading, content)`` blocks after the metrics; content is text
            (paragraphs split at blank lines) or a mapping (a table).
        notes: informational lines ("3 malformed lines skipped").
        warnings: lines that need the reader's attention, shown highlighted near the top.
        pipeline: pipeline name shown under the title.
        command: the command line that started the run, shown under the title.
        created: time stamp shown (default: now, local time with offset).
        embed_images: embed images as base64 instead of linking them.
        filename: the report's file name inside ``out_dir``.

    Returns:
        path of the report file.
    """
    folder = Path(out_dir)
    ensure_folder(folder)
    stamp = (created or _dt.datetime.now().astimezone()).isoformat(timespec="seconds")
    all_warnings = list(map(str, warnings))
    figures = []
    for item in images:
        try:
            caption, path = item
        except (TypeError, ValueError):
            raise ValidationError(
                f"`images` items must be (caption, path) pairs, got {item!r}"
            ) from None
        img_path = Path(path) if Path(path).is_absolute() else folder / path
        if not img_path.is_file():
            all_warnings.append(f"image {caption!r} is missing: {img_path}")
            continue
        src = _image_src(img_path, folder, embed_images)
        figures.append(
            f'<figure><img src="{_esc(src)}" alt="{_esc(caption)}" loading="lazy">'
            f"<figcaption>{_esc(caption)}</figcaption></figure>"
        )
    meta = [f"created {_esc(stamp)}", f"meshwright {_esc(__version__)}"]
    if pipeline:
        meta.insert(0, f"pipeline <b>{_esc(pipeline)}</b>")
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{_esc(title)}</title>",
        f"<style>{_CSS}</style></head><body>",
        f"<h1>{_esc(title)}</h1>",
        f'<p class="meta">{" · ".join(meta)}</p>',
        f'<p class="meta">command: <code>{_esc(shlex.join(map(str, command)))}</code></p>'
        if command
        else "",
        _list_block(all_warnings, "warnings", "Warnings"),
    ]
    if summary:
        parts += ["<h2>Summary</h2>", metrics_table(summary)]
    if inputs:
        parts += ["<h2>Inputs</h2>", mapping_table(inputs)]
    if figures:
        parts += ["<h2>Figures</h2>", '<div class="figures">', *figures, "</div>"]
    parts += ["<h2>Metrics</h2>", metrics_table(metrics)]
    for heading, content in sections:
        parts += [f"<h2>{_esc(heading)}</h2>", _section_body(content)]
    parts.append(_list_block(list(map(str, notes)), "notes", "Notes"))
    if config is not None:
        text = json.dumps(to_jsonable(config, where="config"), indent=2, sort_keys=False)
        parts += ["<h2>Configuration</h2>", f"<pre>{_esc(text)}</pre>"]
    parts.append("</body></html>\n")
    target = folder / filename
    write_text_atomic(target, "\n".join(p for p in parts if p))
    return target
