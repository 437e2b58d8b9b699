"""report: what a pipeline run leaves behind: metrics.json, renders (PNG) and report.html.

- :mod:`~meshwright.report.render`: headless shaded renders of meshes and point clouds
  (moderngl/EGL, numpy fallback), views in :mod:`~meshwright.report.views`.
- :mod:`~meshwright.report.images`: colormaps, depth/disparity pictures, ``save_image``.
- :mod:`~meshwright.report.metrics`: the metrics convention and ``metrics.json``.
- :mod:`~meshwright.report.html`: the self-contained ``report.html``.
- :mod:`~meshwright.report.run`: the output-folder convention (``open_run``) every pipeline uses.

Rendering modules import moderngl only when a picture is drawn.
"""

from meshwright.report.html import write_report
from meshwright.report.images import (
    apply_colormap,
    render_depth_colormap,
    render_disparity,
    save_image,
)
from meshwright.report.metrics import quantity, read_metrics, write_metrics
from meshwright.report.render import backend_for, render, render_to_png
from meshwright.report.run import RunOutput, open_run, read_run_config
from meshwright.report.views import View, parse_view

__all__ = [
    "RunOutput",
    "View",
    "apply_colormap",
    "backend_for",
    "open_run",
    "parse_view",
    "quantity",
    "read_metrics",
    "read_run_config",
    "render",
    "render_depth_colormap",
    "render_disparity",
    "render_to_png",
    "save_image",
    "write_metrics",
    "write_report",
]
