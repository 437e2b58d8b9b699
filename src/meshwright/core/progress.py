"""Status output: progress bars, stage spinners, notes, warnings and a log file.

One place decides what a user sees while a command runs:

- every status line goes to **stderr** (stdout is kept for results and ``--json``);
- ``--quiet`` (:func:`set_quiet`) silences all of it: bars, spinners, info, notes, warnings
  (errors and failed checks are printed by the CLI itself, always);
- ``--verbose`` (:func:`set_verbose`) adds :func:`debug` lines and stage start/end lines;
- ``--log FILE`` (:func:`set_log`) appends every status line, debug included, with a time
  stamp, whatever ``--quiet`` says;
- bars and spinners are drawn only when stderr is a terminal; otherwise the stage names go to
  the log (and to stderr with ``--verbose``).

Warnings are also collected (:func:`collected_warnings`) so a command can store them in its
metrics and report.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import os
import sys
import tempfile
import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO, TypeVar

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

T = TypeVar("T")
_state: dict[str, object] = {"quiet": False, "verbose": False}
_log: dict[str, IO[str] | None] = {"file": None}
_warnings: list[str] = []


def set_quiet(quiet: bool) -> None:
    """Silence (``True``) or enable (``False``) every progress bar and status message."""
    _state["quiet"] = bool(quiet)


def is_quiet() -> bool:
    """Return whether progress output is silenced."""
    return bool(_state["quiet"])


def set_verbose(verbose: bool) -> None:
    """Show (``True``) or hide debug lines and stage start/end lines."""
    _state["verbose"] = bool(verbose)


def is_verbose() -> bool:
    """Return whether debug output is shown."""
    return bool(_state["verbose"]) and not is_quiet()


def set_log(path: str | Path | None) -> None:
    """Append every status line (with time stamps) to ``path``; None closes the log.

    Raises:
        OutputError: the log file cannot be opened for appending.
    """
    old = _log["file"]
    if old is not None:
        with contextlib.suppress(OSError):
            old.close()
    _log["file"] = None
    if path is None:
        return
    from meshwright.core.atomic import ensure_folder, output_error

    target = Path(path)
    ensure_folder(target.parent)
    try:
        _log["file"] = open(target, "a", encoding="utf-8")  # noqa: SIM115 - kept open
    except OSError as exc:
        raise output_error(target, exc, "open log file") from None


def log(message: str) -> None:
    """Write ``message`` to the log file only (if one is open)."""
    fh = _log["file"]
    if fh is None:
        return
    stamp = _dt.datetime.now().astimezone().isoformat(timespec="milliseconds")
    with contextlib.suppress(OSError):
        fh.write(f"{stamp} {message}\n")
        fh.flush()


def console() -> Console:
    """The console that meshwright prints status to (stderr, so stdout stays parseable)."""
    return Console(stderr=True, quiet=is_quiet(), highlight=False, soft_wrap=True)


def _emit(message: str) -> None:
    log(message)
    if not is_quiet():
        console().print(message, markup=False, highlight=False)


def info(message: str) -> None:
    """Print a one-line status message to stderr unless quiet."""
    _emit(message)


def note(message: str) -> None:
    """Print ``note: message`` (something the user may want to know) unless quiet."""
    _emit(f"note: {message}")


def warn(message: str) -> None:
    """Print ``warning: message`` unless quiet, and collect it (:func:`collected_warnings`)."""
    _warnings.append(str(message))
    _emit(f"warning: {message}")


def debug(message: str) -> None:
    """Print a detail line only with ``--verbose`` (always into the log)."""
    log(f"debug: {message}")
    if is_verbose():
        console().print(f"debug: {message}", markup=False, highlight=False)


def collected_warnings() -> list[str]:
    """The warnings printed with :func:`warn` since the last :func:`reset_warnings`."""
    return list(_warnings)


def reset_warnings() -> None:
    """Forget the collected warnings (the CLI does this at the start of each command)."""
    _warnings.clear()


def _draw() -> bool:
    return not is_quiet() and sys.stderr.isatty()


def track(iterable: Iterable[T], description: str, *, total: int | None = None) -> Iterator[T]:
    """Iterate over ``iterable`` with a progress bar labelled ``description``.

    The bar is shown only when not quiet and stderr is a terminal; otherwise this is a plain
    iteration (the stage is logged), so tests and CI logs stay clean.
    """
    if total is None and hasattr(iterable, "__len__"):
        total = len(iterable)  # type: ignore[arg-type]
    if not _draw():
        start = time.perf_counter()
        debug(f"{description} ({total if total is not None else '?'} steps)")
        yield from iterable
        debug(f"{description}: done in {time.perf_counter() - start:.2f} s")
        return
    columns = (
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
    )
    log(f"{description} ({total if total is not None else '?'} steps)")
    with Progress(*columns, console=console(), transient=True) as progress:
        task = progress.add_task(description, total=total)
        for item in iterable:
            yield item
            progress.advance(task)


@contextlib.contextmanager
def status(message: str) -> Iterator[None]:
    """Show a spinner with ``message`` while the block runs (no-op when quiet).

    Without a terminal the stage is written to the log, and with ``--verbose`` to stderr,
    with its duration.
    """
    start = time.perf_counter()
    if not _draw():
        debug(f"{message} ...")
        yield
        debug(f"{message}: done in {time.perf_counter() - start:.2f} s")
        return
    log(f"{message} ...")
    with console().status(message):
        yield
    log(f"{message}: done in {time.perf_counter() - start:.2f} s")


@contextlib.contextmanager
def native_output(label: str) -> Iterator[None]:
    """Keep what C/C++ libraries print straight to stderr (file descriptor 2, e.g. Poisson
    reconstruction's "bad average roots" warnings) out of the user's terminal: the lines are
    captured and re-emitted as :func:`debug` lines (log and ``--verbose``), prefixed ``label``.

    On an interactive terminal without ``--quiet`` nothing is captured (a spinner may be
    drawing on the same descriptor), so the library's lines show as they come.
    """
    if not is_quiet() and sys.stderr.isatty():
        yield
        return
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no real descriptor (embedded interpreter, ...)
        yield
        return
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield
        finally:
            with contextlib.suppress(OSError, ValueError):
                sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            text = sink.read().decode("utf-8", errors="replace")
    for line in text.splitlines():
        if line.strip():
            debug(f"{label}: {line.strip()}")
