"""Where a document's bytes come from, confined to the asset's folder.

A relative URI is percent-decoded and resolved by its real path: anything outside the
folder of the asset (`../x.bin`, `..%2Fx.bin`, a symlink leading out), a file that is not
a regular file (a FIFO is never opened) or a file larger than its buffer declares is
refused before it is opened. `data:` URIs are decoded in base64 or percent-encoding, with
the MIME types glTF 2.0 allows (§3.6.1.1 for buffers, §3.8.4.3 for images).
"""

from __future__ import annotations

import base64
import binascii
import os
import stat
import urllib.parse
from pathlib import Path

from .problems import AssetError

BUFFER_TYPES = ("application/octet-stream", "application/gltf-buffer")
IMAGE_TYPES = ("image/png", "image/jpeg", "image/webp", "image/ktx2", "image/avif")


def relative_file(path: Path, uri: str, where: str) -> str:
    """The percent-decoded relative path of a file URI; refuses schemes and absolute paths."""
    try:
        parsed = urllib.parse.urlsplit(uri)
    except ValueError as exc:  # e.g. "//[x": an unclosed IPv6 host
        raise AssetError(path, f"URI {uri!r} is not a valid URI ({exc})", where) from exc
    if parsed.scheme or parsed.netloc:
        raise AssetError(path, f"URI {uri!r} is not a relative file reference", where)
    relative = urllib.parse.unquote(parsed.path)
    if not relative or "\0" in relative or os.path.isabs(relative) or relative.startswith("\\"):
        raise AssetError(path, f"URI {uri!r} is not a relative file path", where)
    return relative


def confined_file(path: Path, base_dir: Path, uri: str, where: str) -> Path:
    """The real path of the regular file `uri` names inside `base_dir` (refused otherwise)."""
    relative = relative_file(path, uri, where)
    root = base_dir.resolve()
    try:
        real = (base_dir / relative).resolve()
    except (OSError, RuntimeError) as exc:  # a symlink loop
        raise AssetError(path, f"URI {uri!r} cannot be resolved ({exc})", where) from exc
    if not real.is_relative_to(root):
        raise AssetError(path, f"URI {uri!r} leads outside the asset's folder", where)
    return real


def regular_size(path: Path, file: Path, uri: str, where: str) -> int:
    """The size of `file`, refused when missing or not a regular file (never opened)."""
    try:
        info = os.stat(file)
    except OSError as exc:
        raise AssetError(path, f"cannot read {uri!r} ({exc.strerror or exc})", where) from exc
    if not stat.S_ISREG(info.st_mode):
        raise AssetError(path, f"{uri!r} is not a regular file", where)
    return info.st_size


def read_buffer_file(path: Path, base_dir: Path, uri: str, length: int, where: str) -> bytes:
    """The bytes of an external buffer file of `length` declared bytes."""
    file = confined_file(path, base_dir, uri, where)
    size = regular_size(path, file, uri, where)
    if size < length:
        raise AssetError(path, f"{uri!r} holds {size} bytes, byteLength says {length}", where)
    if size > length:
        raise AssetError(path, f"{uri!r} holds {size} bytes, more than byteLength {length}", where)
    try:
        with open(file, "rb") as handle:
            return handle.read(length)
    except OSError as exc:
        raise AssetError(path, f"cannot read {uri!r} ({exc.strerror or exc})", where) from exc


def decode_data_uri(path: Path, uri: str, allowed: tuple[str, ...], where: str) -> bytes:
    """The bytes of a `data:` URI (base64 or percent-encoded) of one of the `allowed` types."""
    header, sep, payload = uri[5:].partition(",")
    if not sep:
        raise AssetError(path, "data URI has no ',' before its data", where)
    parts = header.split(";")
    mime = parts[0].strip().lower()
    if mime not in allowed:
        raise AssetError(path, f"data URI type {mime or 'none'!r} is not one of {allowed}", where)
    if parts[-1].strip().lower() != "base64":
        return urllib.parse.unquote_to_bytes(payload)
    try:
        return base64.b64decode(urllib.parse.unquote(payload), validate=True)
    except (binascii.Error, ValueError) as exc:
        raise AssetError(path, f"data URI is not valid base64 ({exc})", where) from exc


def regular_input(path: Path) -> bytes:
    """The bytes of the input file itself (refused when it is not a regular file)."""
    try:
        info = os.stat(path)
        if not stat.S_ISREG(info.st_mode):
            raise AssetError(path, "is not a regular file")
        return path.read_bytes()
    except OSError as exc:
        raise AssetError(path, f"cannot read file ({exc.strerror or exc})") from exc
