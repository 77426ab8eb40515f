"""Read and write glTF 2.0 assets (.glb and .gltf) without losing anything.

The document is kept as the parsed JSON dictionary, so every property the tool does not
touch (unknown extensions, extras, names, formatting-independent values) is written back as
it was read. Buffers are decoded into bytes once; accessors are decoded by `accessors.py`.
"""

from __future__ import annotations

import base64
import binascii
import json
import os
import re
import shutil
import struct
import tempfile
import urllib.parse
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

GLB_MAGIC = b"glTF"
CHUNK_JSON = 0x4E4F534A
CHUNK_BIN = 0x004E4942
DATA_URI_PREFIX = "data:application/octet-stream;base64,"


class AssetError(Exception):
    """Bad input: the message names the file and the problem in one line."""

    def __init__(self, path: str | os.PathLike[str], problem: str) -> None:
        super().__init__(f"{path}: {problem}")
        self.path = str(path)
        self.problem = problem


@dataclass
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
    """Resolve a relative URI of `path`'s asset to a file; refuse network and absolute URIs."""
    parsed = urllib.parse.urlsplit(uri)
    if parsed.scheme or parsed.netloc:
        raise AssetError(path, f"URI {uri!r} is not a relative file reference")
    relative = urllib.parse.unquote(parsed.path)
    if os.path.isabs(relative):
        raise AssetError(path, f"URI {uri!r} is an absolute path")
    return base_dir / relative


def _decode_data_uri(path: Path, uri: str) -> bytes:
    header, sep, payload = uri.partition(",")
    if not sep or ";base64" not in header:
        raise AssetError(path, "data URI buffer is not base64-encoded")
    try:
        return base64.b64decode(payload, validate=True)
    except (binascii.Error, ValueError) as exc:
        raise AssetError(path, f"data URI buffer is not valid base64 ({exc})") from exc


def _parse_glb(path: Path, data: bytes) -> tuple[dict[str, Any], bytes | None]:
    if len(data) < 20:
        raise AssetError(path, "file is too short to be a GLB")
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    if magic != GLB_MAGIC:
        raise AssetError(path, "not a GLB file (bad magic)")
    if version != 2:
        raise AssetError(path, f"GLB version {version} is not supported (only 2)")
    if length > len(data):
        raise AssetError(path, f"GLB header says {length} bytes but the file has {len(data)}")
    offset, doc, binary = 12, None, None
    while offset + 8 <= length:
        chunk_length, chunk_type = struct.unpack_from("<II", data, offset)
        body = data[offset + 8 : offset + 8 + chunk_length]
        if len(body) != chunk_length:
            raise AssetError(path, "GLB chunk runs past the end of the file")
        if chunk_type == CHUNK_JSON and doc is None:
            doc = _parse_json(path, body)
        elif chunk_type == CHUNK_BIN and binary is None and doc is not None:
            binary = body
        offset += 8 + chunk_length
    if doc is None:
        raise AssetError(path, "GLB has no JSON chunk")
    return doc, binary


def _parse_json(path: Path, text: bytes) -> dict[str, Any]:
    try:
        doc = json.loads(text.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise AssetError(path, f"invalid JSON ({exc})") from exc
    if not isinstance(doc, dict):
        raise AssetError(path, "the glTF JSON is not an object")
    return doc


def read_asset(path: str | os.PathLike[str]) -> Asset:
    """Read a .glb or .gltf file and all its buffers. Raises `AssetError` on bad input."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise AssetError(path, f"cannot read file ({exc.strerror or exc})") from exc
    return parse_asset(path, data)


def parse_asset(path: Path, data: bytes) -> Asset:
    """Parse the bytes of a .glb or .gltf file named `path` (used to resolve URIs)."""
    if data[:4] == GLB_MAGIC:
        doc, binary = _parse_glb(path, data)
        pretty = False
    else:
        doc, binary = _parse_json(path, data), None
        pretty = re.search(rb'^\s*[{\[]\s*\n\s+"', data[:256]) is not None
    version = str(doc.get("asset", {}).get("version", ""))
    if not version.startswith("2."):
        raise AssetError(path, f"asset.version is {version or 'missing'}; only glTF 2.x is read")
    base_dir = path.parent
    buffers: list[bytes] = []
    embedded = bool(doc.get("buffers"))
    for index, buffer in enumerate(doc.get("buffers", [])):
        uri = buffer.get("uri")
        if uri is None:
            if index != 0 or binary is None:
                raise AssetError(path, f"buffer {index} has no uri and no GLB binary chunk")
            content = binary
        elif uri.startswith("data:"):
            content = _decode_data_uri(path, uri)
        else:
            embedded = False
            file = resolve_uri(path, base_dir, uri)
            try:
                content = file.read_bytes()
            except OSError as exc:
                raise AssetError(path, f"cannot read buffer {uri!r} ({exc.strerror})") from exc
        length = buffer.get("byteLength")
        if not isinstance(length, int) or length > len(content):
            raise AssetError(
                path, f"buffer {index} declares {length} bytes but holds {len(content)}"
            )
        buffers.append(content[:length])
    return Asset(path, doc, buffers, base_dir, pretty_json=pretty, embedded_buffers=embedded)


def _pad(data: bytes, fill: bytes) -> bytes:
    return data + fill * (-len(data) % 4)


def _json_bytes(doc: dict[str, Any], pretty: bool) -> bytes:
    if pretty:
        return json.dumps(doc, indent=2, ensure_ascii=False).encode("utf-8")
    return json.dumps(doc, separators=(",", ":"), ensure_ascii=False).encode("utf-8")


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


def _atomic_write(files: dict[Path, bytes]) -> None:
    """Write every file to a temporary name in its folder, then rename all of them."""
    staged: list[tuple[Path, Path]] = []
    try:
        for target, content in files.items():
            with tempfile.NamedTemporaryFile(
                dir=target.parent, prefix=f".{target.name}.", suffix=".tmp", delete=False
            ) as handle:
                staged.append((Path(handle.name), target))
                handle.write(content)
            os.chmod(handle.name, _new_file_mode(target))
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

    The asset must have at most one buffer (the rewrite stage merges buffers). For `.gltf`
    the buffer is embedded as a data URI when the input's buffers were embedded, otherwise
    written next to the file as `<stem>.bin`, or at the relative `buffer_uri` when given.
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
    doc = json.loads(json.dumps(asset.gltf))
    binary = asset.buffers[0] if asset.buffers else None
    if len(asset.buffers) > 1:
        raise ValueError("write_asset expects the buffers to be merged into one")
    files: dict[Path, bytes] = {}
    if path.suffix.lower() == ".glb":
        if binary is not None:
            doc["buffers"][0].pop("uri", None)
            doc["buffers"][0]["byteLength"] = len(binary)
        files[path] = glb_bytes(doc, binary)
    else:
        if binary is not None:
            buffer = doc["buffers"][0]
            buffer["byteLength"] = len(binary)
            if asset.embedded_buffers:
                buffer["uri"] = DATA_URI_PREFIX + base64.b64encode(binary).decode("ascii")
            else:
                uri = buffer_uri or urllib.parse.quote(path.stem + ".bin")
                buffer["uri"] = uri
                files[resolve_uri(path, path.parent, uri)] = binary
        files[path] = _json_bytes(doc, asset.pretty_json) + (b"\n" if asset.pretty_json else b"")
    return files


def _copy_images(asset: Asset, out_dir: Path) -> None:
    """Copy images referenced by relative URI when the output goes to another folder."""
    if out_dir.resolve() == asset.source_dir.resolve():
        return
    for image in asset.gltf.get("images", []):
        uri = image.get("uri")
        if not uri or not _is_external_uri(uri):
            continue
        source = resolve_uri(asset.path, asset.source_dir, uri)
        target = resolve_uri(asset.path, out_dir, uri)
        if source.is_file() and not target.exists():
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(source, target)
