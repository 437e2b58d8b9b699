"""meshwright: raw 3D measurements to clean, measured, textured surface models.

The package is layered (see DESIGN.md): ``core`` (data model), ``io`` (formats),
``synth`` (ground-truth scenes), ``report`` (metrics, renders, HTML) and ``cli``.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("meshwright")
except PackageNotFoundError:  # pragma: no cover - running from a source tree without install
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
