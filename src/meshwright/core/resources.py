"""Resource guards: estimate the memory a computation needs from its options and refuse,
before any work starts, what would exceed the budget.

The budget defaults to half of the machine's physical memory; ``meshwright --memory 8G`` (or
:func:`set_memory_budget`) changes it. Commands estimate their peak memory from the sizes
and options they were given (points, samples, disparity range, target edge length) and call
:func:`check_memory`; it raises :class:`~meshwright.core.errors.ResourceError` naming the
option, the estimate, the budget and a sane range, e.g.::

    --samples 100000,100000 would need about 74.5 GiB (budget 11.7 GiB, set with --memory);
    use at most about 11,000 per direction

Estimates are deliberately simple (bytes per element times element count); they exist to stop
requests that are orders of magnitude too large, not to predict the peak to the megabyte.
"""

from __future__ import annotations

import os
import re

from meshwright.core.errors import ResourceError, ValidationError

GiB = 1024**3
MiB = 1024**2
DEFAULT_FRACTION = 0.5
_state: dict[str, int | None] = {"budget": None}


def machine_memory() -> int:
    """Physical memory of this machine in bytes (8 GiB if it cannot be read)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):  # pragma: no cover - non-POSIX
        return 8 * GiB


def memory_budget() -> int:
    """The current memory budget in bytes (default: half of the physical memory)."""
    budget = _state["budget"]
    return int(machine_memory() * DEFAULT_FRACTION) if budget is None else budget


def set_memory_budget(budget: int | str | None) -> None:
    """Set the budget: bytes, a size text (``"8G"``, ``"512M"``, ``"50%"``) or None (default)."""
    _state["budget"] = None if budget is None else parse_size(budget)


def parse_size(text: int | str) -> int:
    """``"8G"`` / ``"512 MiB"`` / ``"2e9"`` / ``"50%"`` (of the machine's memory) -> bytes.

    Example:
        >>> parse_size("1.5G") == int(1.5 * 1024**3)
        True
    """
    if isinstance(text, int) and not isinstance(text, bool):
        value = text
    else:
        m = re.fullmatch(r"\s*([0-9.eE+]+)\s*(%|[kKmMgGtT]?)(i?[bB])?\s*", str(text))
        if m is None:
            raise ValidationError(
                f"`--memory` must be a size such as 8G, 512M or 50%, got {text!r}"
            )
        try:
            number = float(m.group(1))
        except ValueError:
            raise ValidationError(f"`--memory` must be a size such as 8G, got {text!r}") from None
        unit = m.group(2).upper()
        if unit == "%":
            value = int(machine_memory() * number / 100.0)
        else:
            value = int(number * 1024 ** " KMGT".index(unit or " "))
    if value <= 0:
        raise ValidationError(f"`--memory` must be a positive size, got {text!r}")
    return value


def format_bytes(n: float) -> str:
    """``80_000_000_000`` -> ``'74.5 GiB'``."""
    for unit, size in (("GiB", GiB), ("MiB", MiB), ("KiB", 1024)):
        if abs(n) >= size:
            return f"{n / size:.1f} {unit}"
    return f"{int(n)} B"


def check_memory(estimate: float, *, option: str, what: str, advice: str | None = None) -> None:
    """Refuse a computation whose estimated peak memory exceeds the budget.

    Args:
        estimate: estimated peak memory of the computation, bytes.
        option: the option (with its value) that drives the size, e.g. ``"--samples 100000"``.
        what: what would be built, e.g. ``"the sampled NURBS mesh"``.
        advice: the sane range to name, e.g. ``"use at most about 11,000 per direction"``.

    Raises:
        ResourceError: the estimate is above :func:`memory_budget`.
    """
    budget = memory_budget()
    if estimate > budget:
        tail = f"; {advice}" if advice else ""
        raise ResourceError(
            f"{option}: {what} would need about {format_bytes(estimate)} of memory (budget "
            f"{format_bytes(budget)}, set with --memory){tail}"
        )


def max_elements(bytes_per_element: float, *, fraction: float = 1.0) -> int:
    """How many elements of ``bytes_per_element`` fit in ``fraction`` of the budget."""
    return int(memory_budget() * fraction // max(bytes_per_element, 1.0))
