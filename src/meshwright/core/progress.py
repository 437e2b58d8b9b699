"""Progress bars for long loops (rich), silenced globally by ``--quiet`` or ``set_quiet``."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterable, Iterator
from typing import TypeVar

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
_state = {"quiet": False}


def set_quiet(quiet: bool) -> None:
    """Silence (``True``) or enable (``False``) every progress bar and status message."""
    _state["quiet"] = bool(quiet)


def is_quiet() -> bool:
    """Return whether progress output is silenced."""
    return _state["quiet"]


def console() -> Console:
    """The console that meshwright prints status to (stderr, so stdout stays parseable)."""
    return Console(stderr=True, quiet=is_quiet())


def track(iterable: Iterable[T], description: str, *, total: int | None = None) -> Iterator[T]:
    """Iterate over ``iterable`` with a progress bar labelled ``description``.

    The bar is shown only when not quiet and stderr is a terminal; otherwise this is a plain
    iteration, so tests and CI logs stay clean.
    """
    if total is None and hasattr(iterable, "__len__"):
        total = len(iterable)  # type: ignore[arg-type]
    if is_quiet() or not sys.stderr.isatty():
        yield from iterable
        return
    columns = (
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
    )
    with Progress(*columns, console=console(), transient=True) as progress:
        task = progress.add_task(description, total=total)
        for item in iterable:
            yield item
            progress.advance(task)


@contextlib.contextmanager
def status(message: str) -> Iterator[None]:
    """Show a spinner with ``message`` while the block runs (no-op when quiet)."""
    if is_quiet() or not sys.stderr.isatty():
        yield
        return
    with console().status(message):
        yield


def info(message: str) -> None:
    """Print a one-line status message to stderr unless quiet."""
    if not is_quiet():
        console().print(message, highlight=False)
