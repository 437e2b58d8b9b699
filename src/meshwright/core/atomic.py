"""Atomic file writing: every writer writes to a temporary file beside the target, then renames.

An interrupted or failed write leaves either the old file or nothing, never half a file.

Every operating-system failure on the way (a read-only file system, a folder without write
permission, a file where a folder should be, a folder where the file should go, a full disk)
becomes one :class:`~meshwright.core.errors.OutputError` naming the path and the reason: this is
the one place where write failures are mapped, for every writer and every command.

Temporary files are named ``.<target name>.<pid>.<random>.tmp<suffix>``. A process killed hard
(``kill -9``) cannot remove its temporary file; the next write of the same target removes the
temporary files of that target whose writing process no longer runs.
"""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from meshwright.core.errors import OutputError

_REASONS = {
    errno.EROFS: "read-only file system",
    errno.EACCES: "permission denied",
    errno.EPERM: "operation not permitted",
    errno.ENOSPC: "no space left on device",
    errno.EDQUOT: "disk quota exceeded",
    errno.ENAMETOOLONG: "file name too long",
    errno.EISDIR: "is a folder; give a file name",
    errno.ENOTDIR: "a part of the path is a file, not a folder",
    errno.EEXIST: "a file is in the way of a folder",
    errno.ELOOP: "too many symbolic links",
}


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def output_error(path: str | os.PathLike[str], exc: OSError, action: str = "write") -> OutputError:
    """An :class:`OutputError` for ``exc`` raised while writing ``path``: one line with the
    path and the reason, e.g. ``cannot write out/m.ply: read-only file system``."""
    reason = _REASONS.get(exc.errno or 0) or exc.strerror or str(exc)
    return OutputError(f"cannot {action} {path}: {reason}")


def _blocking_file(folder: Path) -> Path | None:
    """The first existing non-folder on the way to ``folder`` (a file in the way), if any."""
    for parent in (folder, *folder.parents):
        if parent.exists() or parent.is_symlink():
            return None if parent.is_dir() else parent
    return None


def ensure_folder(folder: str | os.PathLike[str]) -> Path:
    """Create ``folder`` and its parents; OutputError naming it if that is impossible."""
    target = Path(folder)
    blocker = _blocking_file(target)
    if blocker is not None:
        raise OutputError(f"cannot create folder {target}: {blocker} is a file")
    try:
        target.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise output_error(target, exc, "create folder") from None
    return target


def check_writable_file(path: str | os.PathLike[str]) -> Path:
    """Check, before any work, that ``path`` can be written as a file; creates nothing.

    The target must not be a folder, the nearest existing ancestor must be a folder, and that
    folder must be writable.

    Raises:
        OutputError: naming the path and why it cannot be written.
    """
    target = Path(path)
    if target.is_dir():
        raise OutputError(f"cannot write {target}: is a folder; give a file name")
    return _check_folder_writable(target.parent, for_file=target)


def check_writable_folder(path: str | os.PathLike[str]) -> Path:
    """Check, before any work, that ``path`` can be used as an output folder; creates nothing.

    Raises:
        OutputError: ``path`` is a file, a file lies on the way, or the folder (or its nearest
            existing ancestor) is not writable.
    """
    target = Path(path)
    if target.exists() and not target.is_dir():
        raise OutputError(f"cannot use {target} as output folder: it is a file")
    return _check_folder_writable(target, for_file=None)


def _check_folder_writable(folder: Path, *, for_file: Path | None) -> Path:
    what = for_file if for_file is not None else folder
    blocker = _blocking_file(folder)
    if blocker is not None:
        raise OutputError(f"cannot write {what}: {blocker} is a file, not a folder")
    existing = next(p for p in (folder, *folder.parents) if p.exists())
    if not os.access(existing, os.W_OK | os.X_OK):
        reason = "read-only file system" if _read_only_fs(existing) else "permission denied"
        raise OutputError(f"cannot write {what}: {reason} ({existing})")
    return Path(what)


def _read_only_fs(path: Path) -> bool:
    try:
        return bool(os.statvfs(path).f_flag & os.ST_RDONLY)
    except OSError:
        return False


def _temp_prefix(target: Path) -> str:
    return f".{target.name}."


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def remove_stale_temps(target: str | os.PathLike[str]) -> list[Path]:
    """Remove temporary files of ``target`` left by writers that no longer run.

    Returns:
        the paths removed (temporary files of other targets are never touched).
    """
    target = Path(target)
    removed: list[Path] = []
    prefix = _temp_prefix(target)
    tail = f".tmp{target.suffix}"
    try:
        candidates = list(target.parent.glob(f"{glob_escape(prefix)}*{glob_escape(tail)}"))
    except OSError:
        return removed
    for cand in candidates:
        middle = cand.name[len(prefix) : -len(tail)]
        pid_text = middle.split(".", 1)[0]
        if not pid_text.isdigit() or _pid_alive(int(pid_text)):
            continue
        with contextlib.suppress(OSError):
            cand.unlink()
            removed.append(cand)
    return removed


def glob_escape(text: str) -> str:
    """``text`` with glob wildcards escaped (``[`` ``]`` ``*`` ``?``)."""
    return "".join(f"[{c}]" if c in "[]*?" else c for c in text)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; on success rename it onto ``path``.

    For libraries that write by file name (OpenCV, laspy, ...). The temporary name keeps the
    target's suffix so extension-sniffing writers choose the right format.

    Raises:
        OutputError: the folder cannot be created, the target is a folder, or the file system
            refuses the write (read-only, permission, space); nothing is left behind.
    """
    target = Path(path)
    if target.is_dir():
        raise OutputError(f"cannot write {target}: is a folder; give a file name")
    ensure_folder(target.parent)
    remove_stale_temps(target)
    try:
        fd, tmp = tempfile.mkstemp(
            prefix=f"{_temp_prefix(target)}{os.getpid()}.",
            suffix=f".tmp{target.suffix}",
            dir=target.parent,
        )
    except OSError as exc:
        raise output_error(target, exc) from None
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.chmod(tmp_path, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual mode
        os.replace(tmp_path, target)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp_path.unlink()
        raise output_error(target, exc) from None
    except BaseException:
        with contextlib.suppress(OSError):
            tmp_path.unlink()
        raise


@contextlib.contextmanager
def atomic_write(
    path: str | os.PathLike[str], mode: str = "wb", **open_kwargs: Any
) -> Iterator[IO[Any]]:
    """Open a temporary file for writing; fsync and rename it onto ``path`` on success.

    Example:
        >>> import tempfile, pathlib
        >>> d = pathlib.Path(tempfile.mkdtemp())
        >>> with atomic_write(d / "a.txt", "w") as f:
        ...     _ = f.write("hello")
        >>> (d / "a.txt").read_text()
        'hello'
    """
    if "w" not in mode and "x" not in mode:
        raise ValueError("atomic_write only writes: mode must contain 'w'")
    with atomic_path(path) as tmp, open(tmp, mode.replace("x", "w"), **open_kwargs) as fh:
        yield fh
        fh.flush()
        os.fsync(fh.fileno())


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_write(path, "wb") as fh:
        fh.write(data)


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    with atomic_write(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(text)
