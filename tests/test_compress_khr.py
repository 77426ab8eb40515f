"""`--compress meshopt-khr`: the compression of `--compress meshopt` (test_compress.py,
test_compress_filters.py) written with KHR_meshopt_compression, whose ATTRIBUTES streams
are in version 1 of meshoptimizer's vertex codec: each stream's header byte is 0xa1 (0xa0 |
version; EXT_meshopt_compression's are version 0, 0xa0). Losslessly: the same accessors as
the uncompressed output, decoded by meshoptimizer's own decoder; no new validator error.
With the filters: within the bound as the reference and three.js (its MeshoptDecoder)
pose the file, in fewer animation bytes than with EXT_meshopt_compression."""

from __future__ import annotations

from pathlib import Path

import pytest
from compressed_inputs import EXT, KHR, compressed_views, document
from conftest import assert_valid_output
from reference import vertex_error
from strict_cases import glb_parts
from test_compress import LOSSLESS, assert_same_accessors
from test_compress_filters import assert_three_within_bound

from gltf_framecull import cull

ATTRIBUTES_V0, ATTRIBUTES_V1 = 0xA0, 0xA1  # the vertex codec's header byte, by version


def khr_views(doc: dict) -> dict[int, dict]:
    """The KHR_meshopt_compression objects of a document's bufferViews, by view index."""
    views = enumerate(doc.get("bufferViews", []))
    return {i: v["extensions"][KHR] for i, v in views if KHR in v.get("extensions", {})}


def attribute_headers(path: Path, views: dict[int, dict]) -> set[int]:
    """The first byte of every ATTRIBUTES stream of GLB `path` (all in its BIN chunk)."""
    _, binary = glb_parts(path)
    found = set()
    for ext in views.values():
        assert ext["buffer"] == 0
        if ext["mode"] == "ATTRIBUTES":
            found.add(binary[ext.get("byteOffset", 0)])
    return found


@pytest.mark.parametrize("name", ["chain.glb", "textured.glb"])
def test_khr_output_holds_the_same_data(name: str, synthetic: Path, tmp_path: Path) -> None:
    source = synthetic / name
    plain, packed, ext = (tmp_path / f"{n}.glb" for n in ("plain", "khr", "ext"))
    expected = cull(source, plain, **LOSSLESS)
    report = cull(source, packed, compress="meshopt-khr", **LOSSLESS)
    doc = document(packed)
    views = khr_views(doc)
    assert views and not compressed_views(doc)
    assert KHR in doc["extensionsRequired"] and EXT not in doc["extensionsUsed"]
    assert [b.get("extensions") for b in doc["buffers"]][1:] == [{KHR: {"fallback": True}}]
    assert attribute_headers(packed, views) == {ATTRIBUTES_V1}
    assert report.settings["compress"] == "meshopt-khr"
    assert report.max_vertex_error == expected.max_vertex_error <= report.error_bound
    assert_same_accessors(plain, packed)
    assert_valid_output(source, packed)
    cull(source, ext, compress="meshopt", **LOSSLESS)
    assert attribute_headers(ext, compressed_views(document(ext))) == {ATTRIBUTES_V0}
    assert report.file_bytes_after < expected.file_bytes_after


def test_khr_filtered_keys_within_the_bound_in_fewer_bytes(dancer: Path, tmp_path: Path) -> None:
    """The demo dancer (25 joints, 481 frames) with the filters: within the bound by the
    reference's every-vertex measure and as three.js plays it, and fewer animation bytes
    than `--compress meshopt` writes."""
    out, ext = tmp_path / "khr.glb", tmp_path / "ext.glb"
    report = cull(dancer, out, compress="meshopt-khr")
    doc = document(out)
    filters = {v.get("filter") for v in khr_views(doc).values()}
    assert "QUATERNION" in filters
    assert vertex_error(dancer, out, 0, per_interval=8) <= report.error_bound
    assert_three_within_bound(dancer, out, report, 0, 3)
    assert_valid_output(dancer, out)
    with_ext = cull(dancer, ext, compress="meshopt")
    assert report.animation_bytes_after < with_ext.animation_bytes_after
