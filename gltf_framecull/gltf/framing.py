"""The bytes of a .glb or .gltf file to its JSON document and binary chunk, as the spec
frames them (glTF 2.0 §4.4): the JSON chunk first, at most one BIN chunk right after it,
chunk lengths multiples of 4, the header's length the file's. The JSON is refused when it
nests deeper than MAX_DEPTH (checked by a linear scan before parsing, so no recursion
limit is met) or holds a number that is not finite (NaN, Infinity, 1e309).
"""

from __future__ import annotations

import json
import math
import re
import struct
from pathlib import Path
from typing import Any

import numpy as np

from .problems import AssetError, pointer

GLB_MAGIC = b"glTF"
CHUNK_JSON = 0x4E4F534A
CHUNK_BIN = 0x004E4942
MAX_DEPTH = 200  # JSON nesting levels; glTF itself needs fewer than 15
_ESCAPE = re.compile(rb"\\.", re.DOTALL)
FLOAT_DIGITS = 309  # an integer of this many digits may be beyond float64 (1.8e308)
_MARKS = np.zeros(256, dtype=np.int8)  # 1 for ", 2 for [ and {, 3 for ] and }
_MARKS[0x22], _MARKS[[0x5B, 0x7B]], _MARKS[[0x5D, 0x7D]] = 1, 2, 3


def nesting_depth(text: bytes) -> int:
    """The deepest nesting of arrays and objects in JSON `text` (strings skipped): escapes
    removed, then only the quotes and brackets looked at, in order."""
    if b"\\" in text:
        text = _ESCAPE.sub(b"", text)
    marks = _MARKS[np.frombuffer(text, dtype=np.uint8)]
    marks = marks[marks != 0]
    quote = marks == 1
    outside = np.cumsum(quote, dtype=np.int32) % 2 == 0  # even quotes up to here: not a string
    steps = np.where(outside & ~quote, np.where(marks == 2, 1, -1), 0)
    return int(np.cumsum(steps, dtype=np.int32).max(initial=0))


_DIGIT_MARKS = bytes(0x31 if 0x30 <= code <= 0x39 else 0x30 for code in range(256))


def has_digit_run(text: bytes, length: int) -> bool:
    """Whether `text` holds `length` consecutive ASCII digits: every byte mapped to "1"
    (a digit) or "0", then one substring search (linear, no array the size of the text)."""
    return length <= 0 or b"1" * length in text.translate(_DIGIT_MARKS)


class _NotFinite(float):
    """A number literal that is not finite, kept to be named by its pointer."""


def _number(text: str) -> float:
    value = float(text)
    return value if math.isfinite(value) else _NotFinite(value)


def _constant(text: str) -> float:
    return _NotFinite(float(text))


def _integer(text: str) -> int | float:
    """An integer literal; one beyond float64's range (1e400 written out) is not finite:
    every number of a glTF document is a float64 somewhere (a translation, a count)."""
    value = int(text)
    try:
        float(value)
    except OverflowError:
        return _NotFinite(math.inf)
    return value


def _find_not_finite(doc: Any) -> str | None:
    """The JSON pointer of the first non-finite number in `doc` (iterative walk)."""
    stack: list[tuple[Any, tuple[str | int, ...]]] = [(doc, ())]
    while stack:
        value, parts = stack.pop()
        if isinstance(value, _NotFinite):
            return pointer(*parts) or "/"
        if isinstance(value, dict):
            stack.extend((v, (*parts, k)) for k, v in value.items())
        elif isinstance(value, list):
            stack.extend((v, (*parts, i)) for i, v in enumerate(value))
    return None


_SURROGATE_ESCAPE = re.compile(rb"\\u[dD][89a-fA-F]")  # \ud800..\udfff in the raw text
_SURROGATE = re.compile("[\ud800-\udfff]")


def _find_lone_surrogate(doc: Any) -> str | None:
    """The JSON pointer of the first string (or key) holding a lone surrogate: `\\ud800`
    escaped without its pair decodes to no Unicode character, and UTF-8 cannot hold it."""
    stack: list[tuple[Any, tuple[str | int, ...]]] = [(doc, ())]
    while stack:
        value, parts = stack.pop()
        if isinstance(value, str) and _SURROGATE.search(value):
            return pointer(*parts) or "/"
        if isinstance(value, dict):
            for key, item in value.items():
                if _SURROGATE.search(key):
                    return pointer(*parts, key)
                stack.append((item, (*parts, key)))
        elif isinstance(value, list):
            stack.extend((v, (*parts, i)) for i, v in enumerate(value))
    return None


def parse_json(path: Path, text: bytes) -> dict[str, Any]:
    """The JSON object of a document; refuses deep nesting and non-finite numbers."""
    depth = nesting_depth(text)
    if depth > MAX_DEPTH:
        raise AssetError(path, f"JSON nests {depth} levels deep, more than {MAX_DEPTH}")
    found: list[bool] = []

    def number(literal: str) -> float:
        value = _number(literal)
        if isinstance(value, _NotFinite):
            found.append(True)
        return value

    def constant(literal: str) -> float:
        found.append(True)
        return _constant(literal)

    def integer(literal: str) -> int | float:
        value = _integer(literal)
        if isinstance(value, _NotFinite):
            found.append(True)
        return value

    # Integers are looked at only when one may overflow a float64 (a hook for every
    # integer would cost a call each).
    long_digits = has_digit_run(text, FLOAT_DIGITS)
    try:
        doc = json.loads(
            text.decode("utf-8"), parse_float=number, parse_constant=constant,
            parse_int=integer if long_digits else None,
        )  # fmt: skip
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise AssetError(path, f"invalid JSON ({exc})") from exc
    if not isinstance(doc, dict):
        raise AssetError(path, "the glTF JSON is not an object")
    where = _find_not_finite(doc) if found else None
    if where is not None:
        raise AssetError(path, "number is not finite (NaN, Infinity or out of range)", where)
    where = _find_lone_surrogate(doc) if _SURROGATE_ESCAPE.search(text) else None
    if where is not None:
        raise AssetError(path, "a \\u escape is half a surrogate pair (not Unicode text)", where)
    return doc


def _chunks(path: Path, data: bytes) -> list[tuple[int, bytes]]:
    """(type, body) of every chunk after the 12-byte header, each length checked."""
    chunks, offset = [], 12
    while offset < len(data):
        if offset + 8 > len(data):
            raise AssetError(path, "GLB chunk header runs past the end of the file")
        length, kind = struct.unpack_from("<II", data, offset)
        if length % 4:
            problem = f"GLB chunk at byte {offset} has length {length}, not a multiple of 4"
            raise AssetError(path, problem)
        if offset + 8 + length > len(data):
            raise AssetError(path, "GLB chunk runs past the end of the file")
        chunks.append((kind, data[offset + 8 : offset + 8 + length]))
        offset += 8 + length
    return chunks


def glb_chunks(path: Path, data: bytes) -> tuple[bytes, bytes | None]:
    """The JSON chunk's text and the BIN chunk (None without one) of GLB bytes, the framing
    checked."""
    if len(data) < 20:
        raise AssetError(path, "file is too short to be a GLB")
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    if magic != GLB_MAGIC:
        raise AssetError(path, "not a GLB file (bad magic)")
    if version != 2:
        raise AssetError(path, f"GLB version {version} is not supported (only 2)")
    if length != len(data):
        raise AssetError(path, f"GLB header says {length} bytes but the file has {len(data)}")
    chunks = _chunks(path, data)
    if not chunks or chunks[0][0] != CHUNK_JSON:
        raise AssetError(path, "GLB does not start with a JSON chunk")
    kinds = [kind for kind, _ in chunks]
    if kinds.count(CHUNK_JSON) > 1 or kinds.count(CHUNK_BIN) > 1:
        raise AssetError(path, "GLB has more than one JSON or BIN chunk")
    if CHUNK_BIN in kinds and kinds.index(CHUNK_BIN) != 1:
        raise AssetError(path, "GLB BIN chunk does not follow the JSON chunk")
    binary = chunks[1][1] if len(chunks) > 1 and chunks[1][0] == CHUNK_BIN else None
    return chunks[0][1], binary
