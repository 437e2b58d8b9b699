"""io: one ``load(path)`` / ``save(obj, path)`` for every format, plus explicit readers.

Format modules: ``ply``, ``obj`` (+MTL + texture), ``gltf`` (GLB), ``off``, ``pcd``,
``xyz`` (XYZ/CSV/TXT), ``las`` (LAS/LAZ), ``seedlists`` (seed 000 point/edge/trajectory
lists), ``depth`` (depth images and RGB-D frames), ``trajectory`` (Redwood .log, TUM, 4x4
per line), ``middlebury`` (``_par.txt`` cameras), ``cameras`` (meshwright's cameras JSON),
``camera_files`` (Open3D camera JSON, OpenCV calibration YAML / XML via ``opencv_storage``)
and ``raster`` (disparity PFM, depth and other images as measurements, for ``info``).

Readers put what a user should know (a dropped record, a file cut inside its last line, a
guessed value) in ``meta["warnings"]``; writers say it through ``core.progress.note``.
"""

from meshwright.io.registry import FORMATS, format_for, load, save

__all__ = ["FORMATS", "format_for", "load", "save"]
