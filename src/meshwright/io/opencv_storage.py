"""OpenCV ``FileStorage`` files (YAML, XML, JSON) as plain Python values, and writing them.

Reading gives a dict of the top-level keys; ``!!opencv-matrix`` / ``type_id="opencv-matrix"``
nodes (and ROS-style ``{rows, cols, data}`` maps) become float64 numpy arrays of shape
(rows, cols); numbers become int or float, sequences lists, maps dicts, everything else str.

Hand-written, on purpose: ``cv2.FileStorage`` corrupts its heap (``free(): invalid next size``,
then a crash of the whole process) on damaged files, so it cannot be trusted with a file a user
hands us. The parsers here cover what OpenCV writes and what calibration tools write in its
style: YAML block maps and sequences by indentation, flow ``[...]`` / ``{...}`` collections over
several lines, ``%YAML:1.0`` / ``%YAML 1.2`` directives, quoted and plain scalars; XML through
the standard library's expat parser (documents with a DTD or entities are refused); JSON
through ``json``. Writing produces the classic ``%YAML:1.0`` layout (and its XML twin) that
every OpenCV version reads, numbers as the shortest text that reads back exactly.
"""

from __future__ import annotations

import json
import math
import os
import re
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from meshwright.core.atomic import write_text_atomic
from meshwright.core.errors import FormatError

__all__ = ["format_storage", "parse_storage", "read_storage", "storage_kind", "write_storage"]

#: Files larger than this are not calibration files.
MAX_BYTES = 64 * 2**20
_MAX_DEPTH = 32
_MATRIX_KEYS = {"rows", "cols", "data"}


class _Matrix(dict[str, Any]):
    """A map tagged ``!!opencv-matrix`` while it is being parsed."""


def storage_kind(text: str) -> str | None:
    """``"yaml"``, ``"xml"`` or ``"json"`` from the start of ``text``, or None."""
    head = text.lstrip("\ufeff \t\r\n")[:64]
    if head.startswith("%YAML"):
        return "yaml"
    if head.startswith("<?xml") or head.startswith("<opencv_storage"):
        return "xml"
    if head.startswith("{"):
        return "json"
    if re.match(r"[A-Za-z_][\w\-. ]*:(\s|$)", head):
        return "yaml"  # YAML without the directive (ROS camera_info files)
    return None


def read_storage(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read an OpenCV FileStorage file (YAML, XML or JSON) into a dict of its top-level keys.

    Raises:
        FormatError: unreadable, too large, not one of the three syntaxes, or malformed.
    """
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > MAX_BYTES:
            raise FormatError(f"{size} bytes is too large for a calibration file", path=path)
        data = p.read_bytes()
    except FileNotFoundError:
        raise FormatError("no such file", path=path) from None
    except IsADirectoryError:
        raise FormatError("is a folder, not a file", path=path) from None
    except OSError as exc:
        raise FormatError(f"cannot read the file: {exc.strerror or exc}", path=path) from None
    if b"\x00" in data:
        raise FormatError("holds binary data (NUL bytes), not a text calibration file", path=path)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise FormatError(f"is not UTF-8 text (byte {exc.start})", path=path) from None
    return parse_storage(text, path=path)


def parse_storage(text: str, *, path: object = None) -> dict[str, Any]:
    """Parse FileStorage text (see :func:`read_storage`)."""
    kind = storage_kind(text) or ""
    try:
        if kind == "yaml":
            doc = _Yaml(text).document()
        elif kind == "xml":
            doc = _parse_xml(text)
        elif kind == "json":
            doc = _convert(json.loads(text), 0)
        else:
            raise FormatError(
                "is not an OpenCV calibration file: expected YAML (%YAML:1.0), XML "
                "(<opencv_storage>) or JSON text",
                path=path,
            )
    except _ParseError as exc:
        raise FormatError(f"malformed OpenCV {kind} file: {exc}", path=path) from None
    except (ValueError, RecursionError) as exc:
        raise FormatError(f"malformed OpenCV {kind} file: {exc}", path=path) from None
    if not isinstance(doc, dict):
        raise FormatError(f"the OpenCV {kind} file does not hold a map of keys", path=path)
    return doc


class _ParseError(ValueError):
    pass


# ----------------------------------------------------------------------------- values


def _scalar(text: str) -> Any:
    s = text.strip()
    if len(s) >= 2 and s[0] == s[-1] and s[0] in "\"'":
        return s[1:-1]
    low = s.lower()
    if low in (".nan", "nan"):
        return math.nan
    if low in (".inf", "+.inf", "inf"):
        return math.inf
    if low in ("-.inf", "-inf"):
        return -math.inf
    if re.fullmatch(r"[-+]?\d+", s):
        return int(s)
    if re.fullmatch(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?", s):
        return float(s)
    return s


def _matrix(node: Mapping[str, Any], depth: int) -> np.ndarray:
    """A ``{rows, cols, data}`` map as a float64 (rows, cols) array."""
    rows, cols, data = node.get("rows"), node.get("cols"), node.get("data")
    if not (isinstance(rows, int) and isinstance(cols, int)) or rows < 0 or cols < 0:
        raise _ParseError(f"a matrix has rows {rows!r}, cols {cols!r}")
    if isinstance(data, int | float):
        data = [data]
    if not isinstance(data, list) or not all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in data
    ):
        raise _ParseError("a matrix's data is not a list of numbers")
    channels = len(data) // (rows * cols) if rows * cols else 1
    if len(data) != rows * cols * channels or channels < 1:
        raise _ParseError(f"a {rows}x{cols} matrix holds {len(data)} values")
    arr = np.asarray(data, dtype=np.float64).reshape(rows, cols * channels)
    return arr


def _convert(value: Any, depth: int) -> Any:
    """Recursively turn parsed maps that are matrices into arrays (JSON and YAML)."""
    if depth > _MAX_DEPTH:
        raise _ParseError("nested too deeply")
    if isinstance(value, dict):
        out = {str(k): _convert(v, depth + 1) for k, v in value.items()}
        is_cv = out.get("type_id") == "opencv-matrix" or isinstance(value, _Matrix)
        if is_cv or (set(out) >= _MATRIX_KEYS and set(out) <= _MATRIX_KEYS | {"dt", "type_id"}):
            return _matrix(out, depth)
        return out
    if isinstance(value, list):
        return [_convert(v, depth + 1) for v in value]
    return value


# ----------------------------------------------------------------------------- YAML


def _strip_comment(line: str) -> str:
    if "#" not in line:
        return line
    quote = None
    for i, c in enumerate(line):
        if quote:
            if c == quote:
                quote = None
        elif c in "\"'":
            quote = c
        elif c == "#" and (i == 0 or line[i - 1] in " \t"):
            return line[:i]
    return line


class _Yaml:
    """The block-structured YAML subset OpenCV and ROS write (see the module docstring)."""

    def __init__(self, text: str) -> None:
        self.lines: list[tuple[int, str]] = []
        for raw in text.replace("\r\n", "\n").replace("\r", "\n").split("\n"):
            line = _strip_comment(raw).rstrip()
            stripped = line.lstrip(" ")
            if not stripped or stripped.startswith("%") or stripped in ("---", "..."):
                continue
            if stripped.startswith("\t"):
                raise _ParseError("tab indentation")
            self.lines.append((len(line) - len(stripped), stripped))
        self.i = 0

    def document(self) -> Any:
        if not self.lines:
            return {}
        value = self.block(self.lines[0][0], 0)
        if self.i < len(self.lines):
            raise _ParseError(f"unexpected text {self.lines[self.i][1][:40]!r}")
        return _convert(value, 0)

    def block(self, indent: int, depth: int) -> Any:
        if depth > _MAX_DEPTH:
            raise _ParseError("nested too deeply")
        if self.lines[self.i][1].startswith("-") and (
            len(self.lines[self.i][1]) == 1 or self.lines[self.i][1][1] == " "
        ):
            return self.sequence(indent, depth)
        return self.mapping(indent, depth)

    def mapping(self, indent: int, depth: int, first: str | None = None) -> dict[str, Any]:
        out: dict[str, Any] = {}
        while self.i < len(self.lines) or first is not None:
            if first is not None:
                text, first = first, None
            else:
                level, text = self.lines[self.i]
                if level < indent:
                    break
                if level > indent:
                    raise _ParseError(f"bad indentation at {text[:40]!r}")
                self.i += 1
            m = re.match(r"(\"[^\"]*\"|'[^']*'|[^:\[\]{},]+?)\s*:(?:\s+(.*))?$", text)
            if m is None:
                raise _ParseError(f"expected 'key: value', got {text[:40]!r}")
            key = str(_scalar(m.group(1)))
            out[key] = self.value(m.group(2) or "", indent, depth)
        return out

    def sequence(self, indent: int, depth: int) -> list[Any]:
        out: list[Any] = []
        while self.i < len(self.lines):
            level, text = self.lines[self.i]
            if level < indent or not (text == "-" or text.startswith("- ")):
                if level > indent:
                    raise _ParseError(f"bad indentation at {text[:40]!r}")
                break
            if level > indent:
                raise _ParseError(f"bad indentation at {text[:40]!r}")
            self.i += 1
            rest = text[1:].strip()
            if not rest:
                out.append(self.child(indent, depth))
            elif re.match(r"(\"[^\"]*\"|'[^']*'|[^:\[\]{},\"']+?)\s*:(\s|$)", rest):
                # "- key: value" opens a map whose keys line up with "key"
                out.append(self.mapping(level + 2 + (len(text) - 2 - len(rest)), depth + 1, rest))
            else:
                out.append(self.value(rest, indent, depth))
        return out

    def child(self, indent: int, depth: int) -> Any:
        if self.i < len(self.lines) and self.lines[self.i][0] > indent:
            return self.block(self.lines[self.i][0], depth + 1)
        if self.i < len(self.lines) and self.lines[self.i][0] == indent:
            text = self.lines[self.i][1]
            if text == "-" or text.startswith("- "):  # a sequence as a map value, not indented
                return self.sequence(indent, depth + 1)
        return None

    def value(self, rest: str, indent: int, depth: int) -> Any:
        tagged = False
        if rest.startswith("!"):
            tag, _, rest = rest.partition(" ")
            tagged = tag.endswith("opencv-matrix")
            rest = rest.strip()
        if not rest:
            child = self.child(indent, depth)
            return _Matrix(child) if tagged and isinstance(child, dict) else child
        if rest[0] in "[{":
            text = rest
            while _unbalanced(text):
                if self.i >= len(self.lines):
                    raise _ParseError("a '[' or '{' is never closed")
                text += " " + self.lines[self.i][1]
                self.i += 1
            parsed = _Flow(text).value(depth)
            return _Matrix(parsed) if tagged and isinstance(parsed, dict) else parsed
        return _scalar(rest)


def _unbalanced(text: str) -> bool:
    depth, quote = 0, None
    for c in text:
        if quote:
            if c == quote:
                quote = None
        elif c in "\"'":
            quote = c
        elif c in "[{":
            depth += 1
        elif c in "]}":
            depth -= 1
    return depth > 0


class _Flow:
    """Flow collections: ``[a, b]`` and ``{k: v}``, nested, over joined lines."""

    _TOKEN = re.compile(
        r"\s*(\"[^\"]*\"|'[^']*'|[\[\]{},:]|[^\[\]{},:\s][^\[\]{},]*?(?=\s*[\[\]{},]|:\s|\s*$))"
    )

    def __init__(self, text: str) -> None:
        self.tokens: list[str] = []
        pos = 0
        while pos < len(text):
            m = self._TOKEN.match(text, pos)
            if m is None:
                if text[pos:].strip():
                    raise _ParseError(f"unexpected {text[pos : pos + 20]!r}")
                break
            self.tokens.append(m.group(1))
            pos = m.end()
        self.k = 0

    def next(self) -> str:
        if self.k >= len(self.tokens):
            raise _ParseError("a flow collection ends early")
        token = self.tokens[self.k]
        self.k += 1
        return token

    def value(self, depth: int) -> Any:
        if depth > _MAX_DEPTH:
            raise _ParseError("nested too deeply")
        token = self.next()
        if token == "[":
            out: list[Any] = []
            while True:
                if self.tokens[self.k : self.k + 1] == ["]"]:
                    self.k += 1
                    return out
                out.append(self.value(depth + 1))
                sep = self.next()
                if sep == "]":
                    return out
                if sep != ",":
                    raise _ParseError(f"expected ',' or ']', got {sep!r}")
        if token == "{":
            obj: dict[str, Any] = {}
            while True:
                if self.tokens[self.k : self.k + 1] == ["}"]:
                    self.k += 1
                    return obj
                key = str(_scalar(self.next()))
                if self.next() != ":":
                    raise _ParseError("expected ':' in a flow map")
                obj[key] = self.value(depth + 1)
                sep = self.next()
                if sep == "}":
                    return obj
                if sep != ",":
                    raise _ParseError(f"expected ',' or '}}', got {sep!r}")
        if token in "]},:":
            raise _ParseError(f"unexpected {token!r}")
        return _scalar(token)


# ----------------------------------------------------------------------------- XML


def _parse_xml(text: str) -> Any:
    if re.search(r"<!(DOCTYPE|ENTITY)", text):
        raise _ParseError("documents with a DTD or entities are not read")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise _ParseError(str(exc)) from None
    if root.tag != "opencv_storage":
        raise _ParseError(f"the root element is <{root.tag}>, expected <opencv_storage>")
    return _xml_node(root, 0)


def _xml_node(node: ET.Element, depth: int) -> Any:
    if depth > _MAX_DEPTH:
        raise _ParseError("nested too deeply")
    children = list(node)
    if node.get("type_id") == "opencv-matrix":
        parts = {c.tag: _xml_text(c.text or "") for c in children}
        if isinstance(parts.get("data"), int | float):
            parts["data"] = [parts["data"]]
        return _matrix(parts, depth)
    if not children:
        return _xml_text(node.text or "")
    if all(c.tag == "_" for c in children):
        return [_xml_node(c, depth + 1) for c in children]
    return {c.tag: _xml_node(c, depth + 1) for c in children}


def _xml_text(text: str) -> Any:
    tokens = re.findall(r"\"[^\"]*\"|'[^']*'|\S+", text)
    if not tokens:
        return ""
    values = [_scalar(t) for t in tokens]
    return values[0] if len(values) == 1 else values


# ----------------------------------------------------------------------------- writing


def _number(value: float | int) -> str:
    if isinstance(value, bool):
        return str(int(value))
    if isinstance(value, int | np.integer):
        return str(int(value))
    v = float(value)
    if math.isnan(v):
        return ".Nan"
    if math.isinf(v):
        return ".Inf" if v > 0 else "-.Inf"
    text = repr(v)
    return text if any(c in text for c in ".en") else text + "."


def _quoted(text: str) -> str:
    return '"' + text.replace('"', "'") + '"'


def _matrix_fields(value: np.ndarray, sep: str) -> list[tuple[str, str]]:
    """An ``opencv-matrix``'s fields as text: rows, cols, dt (always ``d``) and the data, its
    numbers joined by ``sep``."""
    arr = np.atleast_2d(np.asarray(value, dtype=np.float64))
    data = sep.join(_number(v) for v in arr.ravel().tolist())
    return [("rows", str(arr.shape[0])), ("cols", str(arr.shape[1])), ("dt", "d"), ("data", data)]


def format_storage(doc: Mapping[str, Any], kind: str = "yaml") -> str:
    """FileStorage text (``"yaml"`` or ``"xml"``) for a map of str, int, float, (n, m) float
    arrays (written as ``opencv-matrix``), lists of those and nested maps."""
    if kind == "xml":
        lines = ['<?xml version="1.0"?>', "<opencv_storage>"]
        for key, value in doc.items():
            lines += _xml_lines(key, value, "")
        lines.append("</opencv_storage>")
        return "\n".join(lines) + "\n"
    lines = ["%YAML:1.0", "---"]
    for key, value in doc.items():
        lines += _yaml_lines(key, value, "")
    return "\n".join(lines) + "\n"


def _yaml_lines(key: str, value: Any, pad: str) -> list[str]:
    head = f"{pad}{key}:" if key else f"{pad}-"
    if isinstance(value, np.ndarray):
        *fields, data = _matrix_fields(value, ", ")
        return [
            f"{head} !!opencv-matrix",
            *(f"{pad}   {name}: {text}" for name, text in fields),
            f"{pad}   data: [ {data[1]} ]",
        ]
    if isinstance(value, Mapping):
        out = [head]
        for k, v in value.items():
            out += _yaml_lines(k, v, pad + "   ")
        return out
    if isinstance(value, list | tuple):
        if all(isinstance(v, str | int | float) for v in value):
            items = ", ".join(_quoted(v) if isinstance(v, str) else _number(v) for v in value)
            return [f"{head} [ {items} ]"]
        out = [head]
        for v in value:
            out += _yaml_lines("", v, pad + "   ")
        return out
    text = _quoted(value) if isinstance(value, str) else _number(value)
    return [f"{head} {text}"]


def _xml_lines(key: str, value: Any, pad: str) -> list[str]:
    tag = key or "_"
    if isinstance(value, np.ndarray):
        *fields, data = _matrix_fields(value, " ")
        return [
            f'{pad}<{tag} type_id="opencv-matrix">',
            *(f"{pad}  <{name}>{text}</{name}>" for name, text in fields),
            f"{pad}  <data>{data[1]}</data></{tag}>",
        ]
    if isinstance(value, Mapping):
        out = [f"{pad}<{tag}>"]
        for k, v in value.items():
            out += _xml_lines(k, v, pad + "  ")
        return [*out, f"{pad}</{tag}>"]
    if isinstance(value, list | tuple):
        if all(isinstance(v, str | int | float) for v in value):
            items = " ".join(_quoted(_xml_escape(v)) if isinstance(v, str) else _number(v)
                             for v in value)  # fmt: skip
            return [f"{pad}<{tag}>{items}</{tag}>"]
        out = [f"{pad}<{tag}>"]
        for v in value:
            out += _xml_lines("", v, pad + "  ")
        return [*out, f"{pad}</{tag}>"]
    text = _quoted(_xml_escape(value)) if isinstance(value, str) else _number(value)
    return [f"{pad}<{tag}>{text}</{tag}>"]


def _xml_escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def write_storage(doc: Mapping[str, Any], path: str | os.PathLike[str], kind: str = "yaml") -> None:
    """Write :func:`format_storage` text atomically."""
    write_text_atomic(path, format_storage(doc, kind))
