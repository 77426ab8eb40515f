"""Read and write glTF 2.0 assets (.glb and .gltf) without losing anything.

The document is kept as the parsed JSON dictionary, so every property the tool does not
touch (unknown extensions, extras, names, formatting-independent values) is written back as
it was read. Buffers are decoded into bytes once; accessors are decoded by `accessors.py`.
"""

from __future__ import annotations

import base64
import json
import os
import re
import struct
import urllib.parse
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import draco, meshopt
from .framing import CHUNK_BIN, CHUNK_JSON, GLB_MAGIC, glb_chunks, parse_json
from .problems import AssetError, pointer
from .semantics import check_contents, check_semantics
from .source import (
    BUFFER_TYPES,
    confined_file,
    decode_data_uri,
    read_buffer_file,
    regular_input,
    regular_size,
    relative_file,
)
from .strict import check_document

DATA_URI_PREFIX = "data:application/octet-stream;base64,"
__all__ = ["GLB_MAGIC", "Asset", "AssetError", "parse_asset", "read_asset", "write_asset"]


@dataclass(eq=False)
class Asset:
    """A glTF document with its buffers.

    `gltf` is the JSON document as a dict; `buffers[i]` holds the bytes of `gltf["buffers"][i]`.
    `source_dir` resolves relative URIs (images, external buffers) of the input.
    """

    path: Path
    gltf: dict[str, Any]
    buffers: list[bytes]
    source_dir: Path
    pretty_json: bool = False
    embedded_buffers: bool = False
    warnings: list[str] = field(default_factory=list)
    decoded: dict[str, Any] = field(default_factory=dict)  # caches of decoded data


def _is_external_uri(uri: str) -> bool:
    return not uri.startswith("data:")


def resolve_uri(path: Path, base_dir: Path, uri: str) -> Path:
    """Where a relative URI of `path`'s asset lands below `base_dir` (for writing; reading
    goes through `source.confined_file`); refuses network and absolute URIs."""
    return base_dir / relative_file(path, uri, "")


def _buffer_bytes(path: Path, doc: dict[str, Any], index: int, binary: bytes | None) -> bytes:
    """The bytes of buffer `index` (checked by strict.check_document): the GLB chunk, a
    data URI or a file confined to the asset's folder; none (b"") for a meshopt fallback
    buffer without data, which only compressed bufferViews use (meshopt.fallback_only)."""
    buffer = doc["buffers"][index]
    where, uri, length = pointer("buffers", index), buffer.get("uri"), buffer["byteLength"]
    if uri is None:
        if (index != 0 or binary is None) and meshopt.fallback_only(doc, index):
            return b""
        if index != 0 or binary is None:
            raise AssetError(path, "buffer has no uri and no GLB binary chunk", where)
        content = binary
    elif uri.startswith("data:"):
        content = decode_data_uri(path, uri, BUFFER_TYPES, where + "/uri")
    else:
        return read_buffer_file(path, path.parent, uri, length, where + "/uri")
    if length > len(content):
        raise AssetError(path, f"byteLength is {length} but the data holds {len(content)}", where)
    return content[:length]


def read_asset(path: str | os.PathLike[str]) -> Asset:
    """Read a .glb or .gltf file and all its buffers. Raises `AssetError` on bad input."""
    path = Path(path)
    return parse_asset(path, regular_input(path))


def parse_asset(path: Path, data: bytes) -> Asset:
    """Parse the bytes of a .glb or .gltf file named `path` (used to resolve URIs): the
    framing, the whole document's structure (strict.py), the buffers, then the compressed
    data (meshopt.py, draco.py) and what needs the bytes (semantics.py)."""
    if data[:4] == GLB_MAGIC:
        text, binary = glb_chunks(path, data)
        pretty = False
    else:
        text, binary = data, None
        pretty = re.search(rb'^\s*[{\[]\s*\n\s+"', data[:256]) is not None
    doc = parse_json(path, text)
    check_document(path, doc, text)
    check_semantics(path, doc)
    buffers = [_buffer_bytes(path, doc, i, binary) for i in range(len(doc.get("buffers", [])))]
    embedded = bool(buffers) and all(
        not isinstance(b.get("uri"), str) or b["uri"].startswith("data:") for b in doc["buffers"]
    )
    asset = Asset(path, doc, buffers, path.parent, pretty_json=pretty, embedded_buffers=embedded)
    meshopt.decode_all(asset)
    draco.decode_all(asset)
    check_contents(asset)
    return asset


def _pad(data: bytes, fill: bytes) -> bytes:
    return data + fill * (-len(data) % 4)


def _json_bytes(doc: dict[str, Any], pretty: bool) -> bytes:
    """The document as UTF-8 JSON (ValueError for NaN or infinity, which JSON lacks)."""
    if pretty:
        return json.dumps(doc, indent=2, ensure_ascii=False, allow_nan=False).encode("utf-8")
    compact = json.dumps(doc, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    return compact.encode("utf-8")


def glb_bytes(doc: dict[str, Any], binary: bytes | None) -> bytes:
    """Serialize a document and its binary chunk as GLB (chunks padded to 4 bytes)."""
    json_chunk = _pad(_json_bytes(doc, pretty=False), b" ")
    parts = [struct.pack("<II", len(json_chunk), CHUNK_JSON), json_chunk]
    if binary is not None:
        bin_chunk = _pad(binary, b"\0")
        parts += [struct.pack("<II", len(bin_chunk), CHUNK_BIN), bin_chunk]
    body = b"".join(parts)
    return struct.pack("<4sII", GLB_MAGIC, 2, 12 + len(body)) + body


def _new_file_mode(target: Path) -> int:
    """The mode the file would get from a plain open(): the existing file's, or 0666 less
    the umask (temporary files are created 0600)."""
    if target.exists():
        return target.stat().st_mode & 0o777
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def _staged_file(target: Path) -> tuple[Path, int]:
    """A new file beside `target` under a hidden temporary name, opened for writing
    (created exclusively: never an existing file or link)."""
    for _ in range(100):
        temp = target.with_name(f".{target.name}.{os.getpid()}.{os.urandom(4).hex()}.tmp")
        try:
            return temp, os.open(temp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary name beside {target}")


def _atomic_write(files: dict[Path, bytes]) -> None:
    """Write every file to a temporary name in its folder, then rename all of them."""
    staged: list[tuple[Path, Path]] = []
    for target in files:
        if target.is_dir():
            raise AssetError(target, "is a folder, not a file to write")
    try:
        for target, content in files.items():
            temp, handle = _staged_file(target)
            staged.append((temp, target))
            with open(handle, "wb") as stream:
                stream.write(content)
            os.chmod(temp, _new_file_mode(target))
        for temp, target in staged:
            os.replace(temp, target)
    finally:
        for temp, _ in staged:
            if temp.exists():
                temp.unlink()


atomic_write = _atomic_write


def write_asset(
    asset: Asset,
    path: str | os.PathLike[str],
    *,
    buffer_uri: str | None = None,
    files: dict[Path, bytes] | None = None,
) -> int:
    """Write `asset` to `path`: GLB for `.glb`, JSON + buffers for `.gltf`. Returns the
    bytes written (the file and its buffer file; copied images not counted).

    The asset must have one buffer with data (the rewrite stage merges buffers) besides
    meshopt fallback buffers (prune.py), with data or without. For `.gltf` each buffer with
    data is embedded as a data URI when the input's buffers were embedded, otherwise
    written next to the file as `<stem>.bin`, or at the relative `buffer_uri` when given (a
    fallback buffer's data as `<stem>.fallback.bin` beside it); a `.glb` holds one binary
    chunk, so a fallback buffer's data go there, after buffer 0's.
    External images are copied next to the output when it goes to another folder. Nothing
    is written unless everything can be. `files`: `serialize(asset, path)` when the caller
    already has it (a document is serialized once).
    """
    path = Path(path)
    if files is None:
        files = serialize(asset, path, buffer_uri=buffer_uri)
    _copy_images(asset, path.parent)
    _atomic_write(files)
    return sum(len(content) for content in files.values())


def serialize(
    asset: Asset, path: str | os.PathLike[str], *, buffer_uri: str | None = None
) -> dict[Path, bytes]:
    """The files `write_asset(asset, path)` writes and their bytes (see there): the one
    encoder of a document."""
    path = Path(path)
    # a shallow copy: only the buffers (and, for a GLB with fallback data, the views) are
    # changed below; an empty top-level array is not valid glTF (what pruning left)
    doc = {key: value for key, value in asset.gltf.items() if value != []}
    if isinstance(doc.get("buffers"), list):
        doc["buffers"] = [dict(buffer) for buffer in doc["buffers"]]
    buffers = list(asset.buffers)
    for index, data in enumerate(buffers[1:], 1):
        if data and not meshopt.is_fallback(doc["buffers"][index]):
            raise ValueError("write_asset expects the buffers to be merged into one")
    files: dict[Path, bytes] = {}
    if path.suffix.lower() == ".glb":
        binary = _inline_fallbacks(doc, buffers) if buffers else None
        if binary is not None:
            doc["buffers"][0].pop("uri", None)
            doc["buffers"][0]["byteLength"] = len(binary)
        files[path] = glb_bytes(doc, binary)
        return files
    uri = buffer_uri or urllib.parse.quote(path.stem + ".bin")
    for index, data in enumerate(buffers):
        if index and not data:
            continue  # a fallback buffer without data
        buffer = doc["buffers"][index]
        buffer["byteLength"] = len(data)
        if asset.embedded_buffers:
            buffer["uri"] = DATA_URI_PREFIX + base64.b64encode(data).decode("ascii")
            continue
        buffer["uri"] = uri if index == 0 else _fallback_uri(uri, index)
        files[resolve_uri(path, path.parent, buffer["uri"])] = data
    files[path] = _json_bytes(doc, asset.pretty_json) + (b"\n" if asset.pretty_json else b"")
    return files


def _fallback_uri(uri: str, index: int) -> str:
    """The file of fallback buffer `index` next to the main buffer's `uri`:
    `<stem>.fallback.bin` (then `.fallback2.bin`, ...)."""
    stem = uri[: -len(".bin")] if uri.endswith(".bin") else uri
    return f"{stem}.fallback{index if index > 1 else ''}.bin"


def _inline_fallbacks(doc: dict[str, Any], buffers: list[bytes]) -> bytes:
    """Buffer 0's bytes with every fallback buffer that holds data appended (a GLB holds one
    binary chunk), its bufferViews pointed there and the buffer removed from `doc`."""
    binary = bytearray(buffers[0])
    if any(buffers[1:]):  # their views are repointed: copies, not the asset's own
        doc["bufferViews"] = [dict(view) for view in doc.get("bufferViews", [])]
    for index in range(len(buffers) - 1, 0, -1):
        if not buffers[index]:
            continue
        binary += bytes(-len(binary) % 4)
        start = len(binary)
        binary += buffers[index]
        del doc["buffers"][index]
        for view in doc.get("bufferViews", []):
            if view["buffer"] == index:
                view["buffer"], view["byteOffset"] = 0, start + view.get("byteOffset", 0)
            elif view["buffer"] > index:
                view["buffer"] -= 1
    return bytes(binary)


def _copy_images(asset: Asset, out_dir: Path) -> None:
    """Copy images referenced by relative URI when the output goes to another folder."""
    if out_dir.resolve() == asset.source_dir.resolve():
        return
    for index, image in enumerate(asset.gltf.get("images", [])):
        uri = image.get("uri")
        if not uri or not _is_external_uri(uri):
            continue
        where = pointer("images", index, "uri")
        source = confined_file(asset.path, asset.source_dir, uri, where)
        target = resolve_uri(asset.path, out_dir, uri)
        if not source.exists() or target.exists():
            continue
        regular_size(asset.path, source, uri, where)  # a FIFO is refused, never opened
        target.parent.mkdir(parents=True, exist_ok=True)
        import shutil  # only here: most runs copy no image

        shutil.copyfile(source, target)
