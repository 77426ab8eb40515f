"""Accessor decoding against values worked out from the spec, and the GLB container
against pygltflib."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from pygltflib import GLTF2

from gltf_framecull.gltf.accessors import (
    ACCESSOR_TYPES,
    ELEMENT_ARRAY_BUFFER,
    FLOAT,
    TYPE_COMPONENTS,
    AccessorWriter,
    read_accessor,
)
from gltf_framecull.gltf.document import Asset, AssetError, read_asset


def asset_with(accessors: list[dict], views: list[dict], data: bytes) -> Asset:
    doc = {
        "asset": {"version": "2.0"},
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": len(data)}],
    }
    return Asset(Path("test.glb"), doc, [data], Path("."))


def test_normalized_integers_follow_the_spec() -> None:
    shorts = struct.pack("<4h", 32767, -32768, 16384, 0)
    bytes_ = struct.pack("<4b", 127, -128, -64, 0)
    ubytes = struct.pack("<4B", 255, 0, 51, 128)
    data = shorts + bytes_ + ubytes
    views = [
        {"buffer": 0, "byteOffset": 0, "byteLength": 8},
        {"buffer": 0, "byteOffset": 8, "byteLength": 4},
        {"buffer": 0, "byteOffset": 12, "byteLength": 4},
    ]
    accessors = [
        {"bufferView": 0, "componentType": 5122, "normalized": True, "count": 1, "type": "VEC4"},
        {"bufferView": 1, "componentType": 5120, "normalized": True, "count": 1, "type": "VEC4"},
        {"bufferView": 2, "componentType": 5121, "normalized": True, "count": 1, "type": "VEC4"},
    ]
    asset = asset_with(accessors, views, data)
    np.testing.assert_allclose(read_accessor(asset, 0)[0], [1, -1, 16384 / 32767, 0])
    np.testing.assert_allclose(read_accessor(asset, 1)[0], [1, -1, -64 / 127, 0])
    np.testing.assert_allclose(read_accessor(asset, 2)[0], [1, 0, 0.2, 128 / 255])
    np.testing.assert_array_equal(read_accessor(asset, 0, raw=True)[0], [32767, -32768, 16384, 0])


def test_byte_stride_and_accessor_offset() -> None:
    # Interleaved: (x, y) float pair then a float scalar per element, stride 12.
    rows = [(1.0, 2.0, 10.0), (3.0, 4.0, 20.0), (5.0, 6.0, 30.0)]
    data = b"".join(struct.pack("<3f", *r) for r in rows)
    views = [{"buffer": 0, "byteLength": 36, "byteStride": 12}]
    accessors = [
        {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC2"},
        {"bufferView": 0, "byteOffset": 8, "componentType": 5126, "count": 3, "type": "SCALAR"},
    ]
    asset = asset_with(accessors, views, data)
    np.testing.assert_array_equal(read_accessor(asset, 0), [[1, 2], [3, 4], [5, 6]])
    np.testing.assert_array_equal(read_accessor(asset, 1)[:, 0], [10, 20, 30])


def test_sparse_with_and_without_buffer_view() -> None:
    base = struct.pack("<4f", 1, 2, 3, 4)
    indices = struct.pack("<2H", 1, 3)
    values = struct.pack("<2f", 20, 40)
    data = base + indices + values
    views = [
        {"buffer": 0, "byteLength": 16},
        {"buffer": 0, "byteOffset": 16, "byteLength": 4},
        {"buffer": 0, "byteOffset": 20, "byteLength": 8},
    ]
    sparse = {
        "count": 2,
        "indices": {"bufferView": 1, "componentType": 5123},
        "values": {"bufferView": 2},
    }
    accessors = [
        {"bufferView": 0, "componentType": 5126, "count": 4, "type": "SCALAR", "sparse": sparse},
        {"componentType": 5126, "count": 4, "type": "SCALAR", "sparse": sparse},
        {"componentType": 5126, "count": 2, "type": "VEC3"},
    ]
    asset = asset_with(accessors, views, data)
    np.testing.assert_array_equal(read_accessor(asset, 0)[:, 0], [1, 20, 3, 40])
    np.testing.assert_array_equal(read_accessor(asset, 1)[:, 0], [0, 20, 0, 40])
    np.testing.assert_array_equal(read_accessor(asset, 2), np.zeros((2, 3)))


def test_matrix_columns_are_padded_for_small_components() -> None:
    # MAT2 of bytes: each 2-byte column is padded to 4 bytes.
    data = bytes([1, 2, 0, 0, 3, 4, 0, 0])
    asset = asset_with(
        [{"bufferView": 0, "componentType": 5121, "count": 1, "type": "MAT2"}],
        [{"buffer": 0, "byteLength": 8}],
        data,
    )
    np.testing.assert_array_equal(read_accessor(asset, 0, raw=True)[0], [1, 2, 3, 4])


def test_out_of_range_data_is_a_clear_error() -> None:
    asset = asset_with(
        [{"bufferView": 0, "componentType": 5126, "count": 5, "type": "VEC3"}],
        [{"buffer": 0, "byteLength": 12}],
        bytes(12),
    )
    with pytest.raises(AssetError, match="runs past"):
        read_accessor(asset, 0)


@pytest.mark.parametrize("name", ["chain.glb", "multi.glb", "quantized.glb"])
def test_glb_container_agrees_with_pygltflib(synthetic: Path, name: str) -> None:
    ours = read_asset(synthetic / name)
    theirs = GLTF2().load(str(synthetic / name))
    assert ours.buffers[0] == theirs.binary_blob()[: len(ours.buffers[0])]
    assert len(ours.gltf["accessors"]) == len(theirs.accessors)
    assert [n.get("name") for n in ours.gltf["nodes"]] == [n.name for n in theirs.nodes]


def test_one_type_table() -> None:
    assert all(TYPE_COMPONENTS[name] == n for n, name in ACCESSOR_TYPES.items())
    assert ACCESSOR_TYPES[4] == "VEC4" and ACCESSOR_TYPES[16] == "MAT4"


def test_writer_shares_one_view_by_default() -> None:
    """Animation data: every accessor in one bufferView, each at a 4-byte aligned offset."""
    doc: dict = {"bufferViews": [{"buffer": 0, "byteLength": 8}]}
    writer = AccessorWriter(doc, 1)
    first = writer.add(np.array([[0.5], [1.0]]), 5121, True)  # two normalized bytes
    times = writer.add_times(np.array([0.0, 0.5, 1.0]))
    assert writer.add_times(np.array([0.0, 0.5, 1.0])) == times  # shared when repeated
    data = writer.finish()
    assert doc["accessors"][first] == {
        "bufferView": 1,
        "byteOffset": 0,
        "componentType": 5121,
        "count": 2,
        "type": "SCALAR",
        "normalized": True,
    }
    assert doc["accessors"][times]["byteOffset"] == 4
    assert doc["accessors"][times]["min"] == [0.0] and doc["accessors"][times]["max"] == [1.0]
    assert doc["bufferViews"][1] == {"buffer": 1, "byteLength": len(data)} and len(data) == 16
    assert data[:2] == bytes([128, 255])


def test_writer_gives_every_accessor_its_view() -> None:
    """Mesh data: a bufferView each, vertex elements padded to 4 bytes (byteStride)."""
    doc: dict = {}
    writer = AccessorWriter(doc, 0, view_per_accessor=True)
    colour = writer.add_stored(np.array([[1, 2, 3], [4, 5, 6]]), 5121, True, bounds=True)
    indices = writer.add_stored(np.array([[0], [1], [1]]), 5123, target=ELEMENT_ARRAY_BUFFER)
    position = writer.add_stored(np.zeros((1, 3)), FLOAT, name="p")
    data = writer.finish()
    assert [a["bufferView"] for a in doc["accessors"]] == [0, 1, 2]
    assert doc["accessors"][colour]["min"] == [1, 2, 3] and "byteOffset" not in doc["accessors"][0]
    assert doc["bufferViews"][0] == {
        "buffer": 0,
        "byteOffset": 0,
        "byteLength": 8,
        "target": 34962,
        "byteStride": 4,
    }
    assert doc["bufferViews"][1] == {
        "buffer": 0,
        "byteOffset": 8,
        "byteLength": 6,
        "target": ELEMENT_ARRAY_BUFFER,
    }
    assert doc["bufferViews"][2]["byteOffset"] == 16 and doc["accessors"][position]["name"] == "p"
    assert len(data) == 28 and data[:8] == bytes([1, 2, 3, 0, 4, 5, 6, 0])
    assert indices == 1
