"""Reading a whole file with errors a user can act on (shared by the binary format readers)."""

from __future__ import annotations

from pathlib import Path

from meshwright.core.errors import FormatError


def read_bytes(path: Path) -> bytes:
    """The bytes of ``path``; a missing file, a folder or an OS error raises FormatError."""
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise FormatError("no such file", path=path) from None
    except IsADirectoryError:
        raise FormatError("is a folder, not a file", path=path) from None
    except OSError as exc:
        raise FormatError(f"cannot read file: {exc.strerror or exc}", path=path) from None
