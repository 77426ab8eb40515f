"""Decode and encode glTF accessors (glTF 2.0 §3.6, §3.11 for normalized integers).

The one accessor decoder of the project: every stage reads accessor data through
`read_accessor`, which handles every component type, `normalized` integers, `byteStride`,
matrix column padding, sparse accessors, accessors without a bufferView (zeros), and
compressed data: meshopt bufferViews (meshopt.py) and Draco primitives (draco.py) are read
decoded.
`read_inverse_binds` is the one reader of a skin's matrices.
The one accessor writer is `AccessorWriter` (new animation samplers and new mesh geometry).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

from . import draco
from .document import Asset, AssetError
from .layout import COMPONENT_DTYPES, TYPE_COMPONENTS, column_layout, element_size
from .meshopt import view_data
from .problems import pointer

__all__ = ["COMPONENT_DTYPES", "TYPE_COMPONENTS", "element_size"]

# the type of an accessor of n components (the first name above with that many: 4 is VEC4)
ACCESSOR_TYPES: dict[int, str] = {n: name for name, n in reversed(TYPE_COMPONENTS.items())}
FLOAT = 5126
CACHE_KEY = "accessors"  # Asset.decoded[CACHE_KEY]: {(index, raw): array} in decoded_once
UNSIGNED_BYTE, UNSIGNED_SHORT, UNSIGNED_INT = 5121, 5123, 5125
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963  # bufferView targets
# Divisors of the spec's normalized-integer decoding: f = max(c / divisor, -1).
NORMALIZED_DIVISOR: dict[int, float] = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}


def _buffer_view_bytes(asset: Asset, view_index: int) -> tuple[bytes, int, int, int | None]:
    """(buffer bytes, view offset, view length, byteStride) of a bufferView; a compressed
    one's decoded bytes."""
    views = asset.gltf.get("bufferViews", [])
    if not 0 <= view_index < len(views):
        raise AssetError(asset.path, f"bufferView {view_index} does not exist", "/bufferViews")
    view = views[view_index]
    decoded = view_data(asset, view_index)
    if decoded is not None:
        return decoded, 0, len(decoded), view.get("byteStride")
    buffer_index = view.get("buffer", -1)
    if not 0 <= buffer_index < len(asset.buffers):
        raise AssetError(asset.path, "names a missing buffer", pointer("bufferViews", view_index))
    offset, length = view.get("byteOffset", 0), view.get("byteLength", 0)
    if offset + length > len(asset.buffers[buffer_index]):
        raise AssetError(asset.path, "runs past its buffer", pointer("bufferViews", view_index))
    return asset.buffers[buffer_index], offset, length, view.get("byteStride")


def _read_elements(
    asset: Asset,
    view_index: int,
    byte_offset: int,
    count: int,
    accessor: dict[str, Any],
    where: str,
) -> np.ndarray:
    """Raw components [count, n] in storage dtype from a bufferView (strided or packed), for
    the accessor (or sparse part) at JSON pointer `where`."""
    dtype = COMPONENT_DTYPES[accessor["componentType"]]
    columns, rows, column_bytes = column_layout(accessor["type"], dtype.itemsize)
    size = columns * column_bytes
    data, view_offset, view_length, stride = _buffer_view_bytes(asset, view_index)
    stride = stride or size
    if count and byte_offset + stride * (count - 1) + size > view_length:
        raise AssetError(asset.path, f"its data runs past bufferView {view_index}", where)
    raw = np.ndarray(
        shape=(count, size),
        dtype=np.uint8,
        buffer=data,
        offset=view_offset + byte_offset,
        strides=(stride, 1),
    )
    if columns > 1 and column_bytes != rows * dtype.itemsize:
        raw = raw.reshape(count, columns, column_bytes)[:, :, : rows * dtype.itemsize]
    return np.ascontiguousarray(raw).view(dtype).reshape(count, columns * rows)


@contextmanager
def decoded_once(asset: Asset) -> Iterator[None]:
    """Within this block every accessor of `asset` is decoded once: `read_accessor` keeps
    what it decoded and returns it again, read-only. The cache ends with the block, so
    edits made to the document afterwards are read afresh."""
    if CACHE_KEY in asset.decoded:  # an enclosing block already caches
        yield
        return
    asset.decoded[CACHE_KEY] = {}
    try:
        yield
    finally:
        del asset.decoded[CACHE_KEY]


def read_accessor(asset: Asset, index: int, *, raw: bool = False) -> np.ndarray:
    """Decode accessor `index` to an array of shape [count, components].

    By default the result is float64 with normalized integers mapped to [-1, 1] / [0, 1]
    as the spec says; with `raw=True` the storage values are returned unchanged (for
    indices and JOINTS_n). Matrices are column-major, 16 (or 9, 4) components per row.
    Inside `decoded_once(asset)` the array is shared and read-only.
    """
    cache = asset.decoded.get(CACHE_KEY)
    if cache is None:
        return _decode(asset, index, raw)
    key = (index, raw)
    if key not in cache:
        cache[key] = _decode(asset, index, raw)
        cache[key].setflags(write=False)
    return cache[key]


def read_inverse_binds(asset: Asset, skin: dict[str, Any]) -> np.ndarray:
    """The inverse bind matrices of `skin`, one per joint: [J, 4, 4] float64, row-major
    (identity when the skin has none). The accessor may hold more matrices than the skin
    has joints (glTF 2.0 §5.28: at least as many); the extra ones are not the skin's."""
    count = len(skin["joints"])
    if "inverseBindMatrices" not in skin:
        return np.tile(np.eye(4), (count, 1, 1))
    columns = read_accessor(asset, skin["inverseBindMatrices"])[:count].reshape(count, 4, 4)
    return np.transpose(columns, (0, 2, 1))  # column-major → rows


def _decode(asset: Asset, index: int, raw: bool) -> np.ndarray:
    accessors = asset.gltf.get("accessors", [])
    if not 0 <= index < len(accessors):
        raise AssetError(asset.path, f"accessor {index} does not exist", "/accessors")
    accessor = accessors[index]
    try:
        dtype = COMPONENT_DTYPES[accessor["componentType"]]
        components = TYPE_COMPONENTS[accessor["type"]]
        count = int(accessor["count"])
    except KeyError as exc:
        raise AssetError(asset.path, f"bad or missing {exc}", pointer("accessors", index)) from exc
    stored = draco.decoded_values(asset, index)  # its bufferView, if any, is a fallback
    if stored is not None:
        values = stored.copy()
    elif "bufferView" in accessor:
        at = pointer("accessors", index)
        view, offset = accessor["bufferView"], accessor.get("byteOffset", 0)
        values = _read_elements(asset, view, offset, count, accessor, at)
    else:
        values = np.zeros((count, components), dtype)
    sparse = accessor.get("sparse") if stored is None else None
    if sparse:
        values = values.copy()
        n = int(sparse["count"])
        index_info, value_info = sparse["indices"], sparse["values"]
        index_accessor = {"componentType": index_info["componentType"], "type": "SCALAR"}
        where = pointer("accessors", index, "sparse", "indices")
        view, offset = index_info["bufferView"], index_info.get("byteOffset", 0)
        positions = _read_elements(asset, view, offset, n, index_accessor, where)
        positions = positions[:, 0].astype(np.int64)
        if n and positions.max() >= count:
            problem = f"index {positions.max()} is past the accessor's {count} elements"
            raise AssetError(asset.path, problem, where)
        if np.any(np.diff(positions) <= 0):
            raise AssetError(asset.path, "the indices are not strictly increasing", where)
        view, offset = value_info["bufferView"], value_info.get("byteOffset", 0)
        at = pointer("accessors", index, "sparse", "values")
        values[positions] = _read_elements(asset, view, offset, n, accessor, at)
    if raw:
        return values
    result = values.astype(np.float64)
    if is_normalized(accessor):
        result = np.maximum(result / NORMALIZED_DIVISOR[accessor["componentType"]], -1.0)
    return result


def is_normalized(accessor: dict[str, Any]) -> bool:
    """The accessor's values are normalized integers: `normalized` true on a BYTE, SHORT or
    their unsigned types. The spec forbids it on FLOAT and UNSIGNED_INT; there, as in
    runtimes, it changes nothing (and is not written back)."""
    return bool(accessor.get("normalized")) and accessor.get("componentType") in NORMALIZED_DIVISOR


def encode_values(values: np.ndarray, component_type: int, normalized: bool) -> np.ndarray:
    """Float values [count, n] in a component type's storage dtype: normalized integers by
    the spec's inverse mapping c = round(f × divisor), other integers rounded; both clipped
    to the type's range."""
    dtype = COMPONENT_DTYPES[component_type]
    if component_type == FLOAT:
        return values.astype(dtype)
    scale = NORMALIZED_DIVISOR.get(component_type, 1.0) if normalized else 1.0
    info = np.iinfo(dtype)
    return np.clip(np.round(values * scale), info.min, info.max).astype(dtype)


def encode_components(values: np.ndarray, component_type: int, normalized: bool) -> bytes:
    """Encode float values [count, n] as little-endian bytes of `component_type`
    (`encode_values`)."""
    return np.ascontiguousarray(encode_values(values, component_type, normalized)).tobytes()


class AccessorWriter:
    """Appends new accessors to a document, their data in one new buffer.

    `buffer_index` is the index the new data's buffer will have in the document's list.
    Two layouts: by default every accessor lies in one shared bufferView (registered by
    `finish`) at its own 4-byte aligned byteOffset (animation data); with
    `view_per_accessor`, every accessor gets its own bufferView, 4-byte aligned in the
    buffer, with its `target`, and vertex elements (ARRAY_BUFFER) padded to a multiple of
    4 bytes (byteStride) as glTF requires (mesh data).
    """

    def __init__(
        self, doc: dict[str, Any], buffer_index: int, *, view_per_accessor: bool = False
    ) -> None:
        self.doc = doc
        self.buffer_index = buffer_index
        self.view_per_accessor = view_per_accessor
        self.data = bytearray()
        self.view_index = len(doc.setdefault("bufferViews", []))
        self._time_cache: dict[bytes, int] = {}
        self._value_cache: dict[tuple[int, bool, int, bytes], int] = {}

    def _append(self, payload: bytes) -> int:
        self.data += b"\0" * (-len(self.data) % 4)
        offset = len(self.data)
        self.data += payload
        return offset

    def _own_view(self, values: np.ndarray, target: int) -> int:
        """A new bufferView holding values [count, n] (storage dtype) for `target`."""
        count, components = values.shape
        size = values.itemsize * components
        stride = -(-size // 4) * 4 if target == ARRAY_BUFFER else size
        rows = np.zeros((count, stride), np.uint8)
        rows[:, :size] = values.view(np.uint8).reshape(count, size)
        self.data += b"\0" * (-len(self.data) % 4)
        view: dict[str, Any] = {
            "buffer": self.buffer_index,
            "byteOffset": len(self.data),
            "byteLength": rows.nbytes,
            "target": target,
        }
        if stride != size:
            view["byteStride"] = stride
        self.data += rows.tobytes()
        views = self.doc.setdefault("bufferViews", [])
        views.append(view)
        return len(views) - 1

    def add(
        self, values: np.ndarray, component_type: int, normalized: bool, shared: bool = False
    ) -> int:
        """A new accessor holding float `values` [K, C] (encoded here); returns its index.
        `shared`: the accessor of an earlier shared `add` that stored the same elements."""
        encoded = encode_values(values, component_type, normalized)
        if not shared:
            return self.add_stored(encoded, component_type, normalized)
        stored = np.ascontiguousarray(encoded, dtype=COMPONENT_DTYPES[component_type])
        key = (component_type, normalized, stored.shape[1], stored.tobytes())
        if key not in self._value_cache:
            self._value_cache[key] = self.add_stored(stored, component_type, normalized)
        return self._value_cache[key]

    def add_stored(
        self,
        values: np.ndarray,
        component_type: int,
        normalized: bool = False,
        *,
        target: int = ARRAY_BUFFER,
        bounds: bool = False,
        name: str | None = None,
    ) -> int:
        """A new accessor holding `values` [K, C] as stored (cast to the storage dtype, not
        encoded), with min and max when `bounds`; returns its index. `target`: the
        bufferView's, with `view_per_accessor`."""
        values = np.ascontiguousarray(values, dtype=COMPONENT_DTYPES[component_type])
        count, components = values.shape
        accessor: dict[str, Any] = {}
        if self.view_per_accessor:
            accessor["bufferView"] = self._own_view(values, target)
        else:
            accessor["bufferView"] = self.view_index
            accessor["byteOffset"] = self._append(values.tobytes())
        accessor["componentType"] = component_type
        accessor["count"] = count
        accessor["type"] = ACCESSOR_TYPES[components]
        if normalized and component_type in NORMALIZED_DIVISOR:
            accessor["normalized"] = True
        if bounds and count:
            number = float if component_type == FLOAT else int
            accessor["min"] = [number(v) for v in values.min(axis=0)]
            accessor["max"] = [number(v) for v in values.max(axis=0)]
        if name:
            accessor["name"] = name
        accessors = self.doc.setdefault("accessors", [])
        accessors.append(accessor)
        return len(accessors) - 1

    def add_times(self, times: np.ndarray) -> int:
        """A float input accessor of key times [K] with min/max, shared when repeated."""
        stored = times.astype(np.float32)
        key = stored.tobytes()
        if key not in self._time_cache:
            self._time_cache[key] = self.add_stored(stored[:, None], FLOAT, bounds=True)
        return self._time_cache[key]

    def finish(self) -> bytes:
        """Register the shared bufferView holding everything added (unless every accessor
        has its own); returns the new buffer's bytes."""
        if self.data and not self.view_per_accessor:
            self.doc["bufferViews"].append(
                {"buffer": self.buffer_index, "byteLength": len(self.data)}
            )
        return bytes(self.data)


def stored_parts(accessor: dict[str, Any]) -> list[tuple[int, int]]:
    """(bufferView, decoded bytes) of each stored part of an accessor: its packed elements,
    its sparse indices and its sparse values (an accessor without a bufferView stores no
    elements: they are zeros)."""
    parts = []
    if "bufferView" in accessor:
        parts.append((accessor["bufferView"], element_size(accessor) * accessor["count"]))
    sparse = accessor.get("sparse")
    if sparse:
        index_size = COMPONENT_DTYPES[sparse["indices"]["componentType"]].itemsize
        parts.append((sparse["indices"]["bufferView"], sparse["count"] * index_size))
        parts.append((sparse["values"]["bufferView"], sparse["count"] * element_size(accessor)))
    return parts
