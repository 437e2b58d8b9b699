"""Tolerant reading of line-oriented numeric text files (XYZ, seed 000 lists, trajectories).

One concept: turn a text file into numbered, tokenised lines, parse numeric rows in one
vectorised call, and keep a count of the lines that had to be skipped so the reader can report
them (``meta["skipped_lines"]``, ``meta["skipped_line_numbers"]``, ``meta["warnings"]``)
instead of failing on the first truncated line or silently dropping data.

Hand-written: numpy's ``loadtxt``/``genfromtxt`` either stop at the first bad line or drop it
without saying which; the readers here must skip, count and name skipped lines.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from meshwright.core.errors import FormatError

#: How many skipped line numbers a report lists (the count is always complete).
MAX_LISTED_LINES = 10

#: Text files larger than this are refused (a text point list of 2 GiB is a mistake).
MAX_TEXT_BYTES = 2**31


class Line(NamedTuple):
    """One non-blank line: its 1-based number in the file and its text (stripped)."""

    number: int
    text: str


@dataclass
class SkipReport:
    """Collects the lines a tolerant reader skipped, with the reason for each.

    Mutable on purpose: a reader fills it while parsing, then calls :meth:`as_meta`.
    """

    total_lines: int = 0
    skipped: list[tuple[int, str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def add(self, number: int, reason: str) -> None:
        """Record that line ``number`` (1-based) was skipped because of ``reason``."""
        self.skipped.append((number, reason))

    def note(self, sentence: str) -> None:
        """Add a human sentence to the report (something the user should know)."""
        self.notes.append(sentence)

    def as_meta(self) -> dict[str, Any]:
        """``skipped_lines`` (int), ``skipped_line_numbers`` (first few) and ``warnings``."""
        self.skipped.sort()
        numbers = [n for n, _ in self.skipped[:MAX_LISTED_LINES]]
        warnings_ = list(self.notes)
        if self.skipped:
            n = len(self.skipped)
            examples: dict[str, int] = {}
            for number, reason in self.skipped:
                if reason not in examples and len(examples) < 3:
                    examples[reason] = number
            why = "; ".join(f"line {number}: {reason}" for reason, number in examples.items())
            more = f" (first few: {', '.join(map(str, numbers))})" if n > 1 else ""
            warnings_.insert(
                0,
                f"skipped {n} malformed line{'s' if n > 1 else ''} of {self.total_lines}"
                f"{more}; {why}",
            )
        return {
            "skipped_lines": len(self.skipped),
            "skipped_line_numbers": numbers,
            "warnings": warnings_,
        }


def read_text(path: str | os.PathLike[str], *, what: str) -> str:
    """Read a text file as str; binary data or an unreadable file raise FormatError.

    Bytes that are not UTF-8 are replaced (the lines holding them then fail to parse and
    are counted as skipped), so no ``UnicodeDecodeError`` can escape.
    """
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > MAX_TEXT_BYTES:
            raise FormatError(f"{size} bytes is too large for a {what} text file", path=path)
        data = p.read_bytes()
    except OSError as exc:
        raise FormatError(f"cannot read the file: {exc.strerror or exc}", path=path) from None
    if b"\x00" in data[:65536]:
        raise FormatError(
            f"holds binary data (NUL bytes), not the text of a {what} file", path=path
        )
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    return data.decode("utf-8", errors="replace")


def split_lines(text: str, *, comments: Sequence[str] = ()) -> tuple[list[Line], int]:
    """Split ``text`` at ``\\n`` into numbered, stripped, non-blank lines.

    Lines starting with one of ``comments`` are dropped. Returns the lines and the number of
    physical lines in the file (for "skipped k of n" reports).
    """
    raw = text.split("\n")
    if raw and raw[-1] == "":
        raw.pop()
    prefixes = tuple(comments)
    stripped = [line.strip() for line in raw]
    if prefixes:
        out = [Line(i, s) for i, s in enumerate(stripped, 1) if s and not s.startswith(prefixes)]
    else:
        out = [Line(i, s) for i, s in enumerate(stripped, 1) if s]
    return out, len(raw)


def tokenize(text: str, delimiter: str | None, decimal_comma: bool = False) -> list[str]:
    """Split one line into fields: ``None`` = any whitespace, else the given character.

    Empty trailing fields (``1,2,3,``) are dropped; with ``decimal_comma`` a ``,`` inside a
    field becomes ``.``.
    """
    if decimal_comma:
        text = text.replace(",", ".")
    if delimiter is None:
        return text.split()
    parts = [t.strip() for t in text.split(delimiter)]
    while parts and parts[-1] == "":
        parts.pop()
    return parts


def parse_rows(token_rows: Sequence[Sequence[str]], ncols: int) -> tuple[np.ndarray, np.ndarray]:
    """Parse rows of ``ncols`` numeric tokens.

    Args:
        token_rows: k rows of string tokens; rows whose length is not ``ncols`` fail.
        ncols: expected number of fields.

    Returns:
        values (k, ncols) float64 (NaN in failed rows) and ok (k,) bool: the row parsed.
        Non-finite values parse (``ok`` stays True); callers decide whether they are allowed.
    """
    k = len(token_rows)
    values = np.full((k, ncols), np.nan)
    ok = np.array([len(r) == ncols for r in token_rows], dtype=bool)
    if not ok.any():
        return values, ok
    good = [r for r, g in zip(token_rows, ok, strict=True) if g]
    flat = [t for r in good for t in r]
    try:
        values[ok] = np.array(flat, dtype=np.float64).reshape(len(good), ncols)
        return values, ok
    except (ValueError, OverflowError):
        pass
    for i in np.flatnonzero(ok).tolist():
        try:
            values[i] = [float(t) for t in token_rows[i]]
        except (ValueError, OverflowError):
            ok[i] = False
    return values, ok


def parse_uniform(texts: Sequence[str], delimiter: str | None, ncols: int) -> np.ndarray | None:
    """Fast path: parse lines that all hold ``ncols`` numbers with numpy's C parser.

    Returns (k, ncols) float64, or None if any line differs (the caller then parses line by
    line with :func:`parse_rows` to find and count the bad ones).
    """
    if not texts:
        return None
    try:
        values = np.loadtxt(
            texts, dtype=np.float64, delimiter=delimiter, comments=None, ndmin=2, quotechar=None
        )
    except (ValueError, OverflowError):
        return None
    return values if values.shape == (len(texts), ncols) else None


def modal_count(counts: Sequence[int]) -> int:
    """The most frequent value in ``counts`` (the larger one on a tie); 0 if empty."""
    if not counts:
        return 0
    values, freq = np.unique(np.asarray(counts), return_counts=True)
    best = freq.max()
    return int(values[freq == best].max())


def as_int(value: float) -> int | None:
    """``value`` as an int if it is a finite integral number within int64, else None."""
    if not np.isfinite(value) or value != np.floor(value) or abs(value) > 2**62:
        return None
    return int(value)


def parse_int(token: str) -> int | None:
    """A token such as ``"208"`` or ``"208.0"`` as int, or None if it is not an integer."""
    try:
        return as_int(float(token))
    except (ValueError, OverflowError):
        return None


def format_float(value: float) -> str:
    """Shortest text that reads back to exactly ``value`` (Python's ``repr``)."""
    return repr(float(value))


def unterminated_tail(text: str) -> str | None:
    """The last line of ``text`` (stripped) when the text does not end with a line break.

    A text file cut while it was written or copied ends inside its last line; a file that
    ends with ``\\n`` (or ``\\r``), or whose last line is blank, gives None.
    """
    if not text or text[-1] in "\r\n":
        return None
    tail = text[max(text.rfind("\n"), text.rfind("\r")) + 1 :].strip()
    return tail or None


def cut_note(tail: str, where: str = "") -> str:
    """The note for a last line without a line break that still read as a valid row."""
    shown = tail if len(tail) <= 60 else tail[:57] + "..."
    return (
        f"the file does not end with a line break, so its last line{where} may be cut short: "
        f"{shown!r}; compare it with the source"
    )


def dropped_cut_note(tail: str, why: str) -> str:
    """The note for a last line without a line break that was dropped as incomplete."""
    shown = tail if len(tail) <= 60 else tail[:57] + "..."
    return f"the file ends inside its last line ({shown!r}, no line break; {why}): dropped it"


def bare_message(exc: Exception) -> str:
    """An error's message without the ``path: `` prefix that FormatError puts before it."""
    text = str(exc)
    prefix = f"{getattr(exc, 'path', None)}: "
    return text[len(prefix) :] if text.startswith(prefix) else text
