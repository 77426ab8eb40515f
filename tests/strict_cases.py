"""Inputs made for the strict reader's tests: the synthetic fixtures, edited."""

from __future__ import annotations

import json
import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from gltf_framecull.gltf.document import glb_bytes
from gltf_framecull.gltf.framing import glb_chunks, parse_json
from gltf_framecull.shell import cli

Doc = dict[str, Any]


def glb_parts(path: Path) -> tuple[Doc, bytes]:
    """The JSON document and BIN chunk of a GLB file."""
    text, binary = glb_chunks(path, path.read_bytes())
    return parse_json(path, text), binary or b""


def write_glb(path: Path, doc: Doc, binary: bytes) -> Path:
    path.write_bytes(glb_bytes(doc, binary))
    return path


def edited(source: Path, out: Path, edit: Callable[[Doc], Any]) -> Path:
    """`source` (a GLB) with `edit(doc)` applied to its JSON, written to `out`."""
    doc, binary = glb_parts(source)
    edit(doc)
    return write_glb(out, doc, binary)


def accessor_offset(doc: Doc, index: int) -> int:
    """Where accessor `index`'s data starts in the BIN chunk."""
    accessor = doc["accessors"][index]
    view = doc["bufferViews"][accessor["bufferView"]]
    return view.get("byteOffset", 0) + accessor.get("byteOffset", 0)


def edited_floats(source: Path, out: Path, accessor: int, values: dict[int, float]) -> Path:
    """`source` with float components of `accessor` overwritten: {component: value}."""
    doc, binary = glb_parts(source)
    data = bytearray(binary)
    start = accessor_offset(doc, accessor)
    for component, value in values.items():
        struct.pack_into("<f", data, start + 4 * component, value)
    return write_glb(out, doc, bytes(data))


def json_text_glb(out: Path, text: str, binary: bytes) -> Path:
    """A GLB whose JSON chunk is `text` as given (literals JSON itself cannot write)."""
    chunk = text.encode() + b" " * (-len(text.encode()) % 4)
    bin_chunk = binary + b"\0" * (-len(binary) % 4)
    body = struct.pack("<II", len(chunk), 0x4E4F534A) + chunk
    body += struct.pack("<II", len(bin_chunk), 0x004E4942) + bin_chunk
    out.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body)
    return out


def set_path(doc: Doc, path: str, value: Any) -> None:
    """doc at the JSON pointer `path` (parents must exist) set to `value`."""
    *parents, last = [int(p) if p.isdigit() else p for p in path.strip("/").split("/")]
    holder = doc
    for part in parents:
        holder = holder[part]
    holder[last] = value


def dumps(doc: Doc) -> str:
    return json.dumps(doc)


PREFIX = "gltf-framecull: error: "


def run(capsys: pytest.CaptureFixture, *argv: str | Path) -> tuple[int, list[str]]:
    """The CLI in this process: (exit code, stderr lines)."""
    try:
        code = cli.main([str(a) for a in argv])
    except SystemExit as stop:  # argparse's usage errors
        code = stop.code
    return code, capsys.readouterr().err.strip().splitlines()


def assert_refused(capsys, source: Path, out: Path, expected: str, *flags: str) -> None:
    """Exit 2, one line naming the file and containing `expected`, nothing written."""
    code, lines = run(capsys, source, out, *flags)
    assert code == 2, lines
    assert len(lines) == 1 and lines[0].startswith(f"{PREFIX}{source}: "), lines
    assert expected in lines[0], lines
    assert not out.exists()
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]
