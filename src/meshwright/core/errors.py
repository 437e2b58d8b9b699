"""The one exception family of meshwright.

Every error that a user can cause (bad file, bad array, bad parameter, degenerate geometry)
is a :class:`MeshwrightError`. The CLI prints its message, without a traceback, and exits 2.
Messages name the parameter or file and say what was expected.
"""

from __future__ import annotations


class MeshwrightError(Exception):
    """Base class of every error meshwright raises on purpose."""


class ValidationError(MeshwrightError, ValueError):
    """An array or parameter has the wrong shape, dtype, range or contains NaN/inf."""


class FormatError(MeshwrightError):
    """A file is corrupt, truncated, or not in the format its name claims."""

    def __init__(self, message: str, *, path: object | None = None) -> None:
        self.path = path
        super().__init__(f"{path}: {message}" if path is not None else message)


class UnsupportedFormatError(FormatError):
    """No reader or writer exists for this file extension or object type."""


class DegenerateGeometryError(MeshwrightError):
    """Geometry on which the requested computation is undefined (collinear points, ...)."""


class TooFewPointsError(DegenerateGeometryError):
    """Fewer points/observations than the computation needs."""


class ConfigError(MeshwrightError):
    """A pipeline configuration is invalid."""


class DependencyError(MeshwrightError):
    """An optional system library or backend is missing (e.g. no EGL for rendering)."""


class OutputError(MeshwrightError):
    """An output cannot be written: read-only file system, no permission, no space, a folder
    where a file should go or a file where a folder should go. The message names the path."""


class ResourceError(ValidationError):
    """The options ask for more memory or work than the budget allows (see
    :mod:`meshwright.core.resources`); the message names the option and a sane range."""


class CheckFailedError(MeshwrightError):
    """A computation ran and wrote its outputs, but the result failed its own checks
    (registration that places nothing, a fit that diverged, a mesh that did not converge).

    The CLI prints ``failed: <reasons>`` as its last line and exits 3 (``--allow-failed``
    turns it into a warning and exit 0).
    """

    def __init__(self, reasons: str | list[str] | tuple[str, ...]) -> None:
        self.reasons = [reasons] if isinstance(reasons, str) else [str(r) for r in reasons]
        super().__init__("; ".join(self.reasons) or "the result failed its checks")
