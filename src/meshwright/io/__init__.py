"""io: one ``load(path)`` / ``save(obj, path)`` for every format, plus explicit readers.

Format modules: ``ply``, ``obj`` (+MTL + texture), ``gltf`` (GLB), ``pcd``, ``xyz`` (XYZ/CSV/TXT),
``las`` (LAS/LAZ), ``seedlists`` (seed 000 point/edge/trajectory lists), ``depth`` (depth
images and RGB-D frames), ``trajectory`` (Redwood .log, TUM, 4x4 per line), ``middlebury``
(``_par.txt`` cameras) and ``cameras`` (meshwright's cameras JSON).
"""

from meshwright.io.registry import FORMATS, format_for, load, save

__all__ = ["FORMATS", "format_for", "load", "save"]
