"""meshwright: raw 3D measurements to clean, measured, textured surface models.

The package is layered (see DESIGN.md): ``core`` (data model), ``io`` (formats),
``synth`` (ground-truth scenes), ``report`` (metrics, renders, HTML) and ``cli``.
"""

import os
from importlib.metadata import PackageNotFoundError, version

# numba's parallel loops: OpenMP first. Probing the default TBB layer warns on machines whose
# TBB is too old (Debian 12's), and would print that warning on every run.
os.environ.setdefault("NUMBA_THREADING_LAYER_PRIORITY", "omp workqueue tbb")

try:
    __version__ = version("meshwright")
except PackageNotFoundError:  # pragma: no cover - running from a source tree without install
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
