"""Issue 13, `--compress meshopt`: outputs written with EXT_meshopt_compression.

Losslessly first (`no_quantize`, which also turns the filters off): every output is
compared with the same run without compression: its accessors, decoded here by
meshoptimizer's own decoder (reference.py, not the tool's reader), and by three.js with its
MeshoptDecoder (js/three_mesh.mjs), are exactly the uncompressed output's; the JSON is the
same but for the layout; the bound holds (the report, and the reference's every-vertex
measure); the glTF-Validator finds no new error (it reports EXT_meshopt_compression as an
UNSUPPORTED_EXTENSION info); the file is smaller. With `--compress-fallback`, a reader that
ignores the extension reads the same values from the fallback buffer. Then with the filters
(QUATERNION, EXPONENTIAL) at the bits the final measure allows: within the bound, as the
reference and three.js pose the file, in fewer bytes: test_compress_filters.py.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import meshopt
import numpy as np
import pytest
from compressed_inputs import EXT, compressed_views, document, meshopt_encoded
from conftest import assert_valid_output, real_asset, three_posed, validate
from reference import Reference, vertex_error

from gltf_framecull import cull
from gltf_framecull.gltf.compress import Compression, encode_view

SHRINKING = ["chain.glb", "multi.glb", "textured.glb", "layouts.gltf"]
TINY = ["quantized.glb", "rigid.gltf"]  # too little data for compression to pay
REAL = ["CesiumMan.glb", "Fox.glb", "RiggedSimple.glb"]
LOSSLESS = {"no_quantize": True}  # no lossy storage: no quantized keys, no filters
EXTENSION_JSON = 150  # bytes of an extension object for a compressed view, at most
LAYOUT = ("buffers", "bufferViews", "extensionsUsed", "extensionsRequired")


def without_layout(doc: dict) -> dict:
    """The JSON without what compression may change: buffers, bufferViews, the extension
    lists, where accessors and images lie, and the compression settings of the record."""
    doc = json.loads(json.dumps(doc))
    for key in LAYOUT:
        doc.pop(key, None)
    for item in [*doc.get("accessors", []), *doc.get("images", [])]:
        item.pop("bufferView", None)
        item.pop("byteOffset", None)
    settings = doc["asset"]["extras"]["gltf-framecull"]["settings"]
    settings.pop("compress", None)
    settings.pop("compress_fallback", None)
    return doc


def assert_same_accessors(plain: Path, packed: Path) -> None:
    """Every accessor of `packed`, decoded by the reference (meshoptimizer's decoder for
    compressed views), exactly as in `plain`; the JSON the same but for the layout."""
    a, b = Reference(plain), Reference(packed)
    assert len(a.gltf.accessors) == len(b.gltf.accessors)
    for index in range(len(a.gltf.accessors)):
        assert np.array_equal(a.accessor(index), b.accessor(index)), index
    assert without_layout(document(plain)) == without_layout(document(packed))


def assert_modes_follow_the_data(doc: dict) -> None:
    """Index data in TRIANGLES or INDICES mode, everything else ATTRIBUTES with the view's
    byteStride (or its elements' size); no filter, version 0 of the attribute codec."""
    index_views = {
        doc["accessors"][p["indices"]]["bufferView"]
        for mesh in doc.get("meshes", [])
        for p in mesh["primitives"]
        if "indices" in p
    }
    for index, ext in compressed_views(doc).items():
        view = doc["bufferViews"][index]
        assert "filter" not in ext and view["byteLength"] == ext["byteStride"] * ext["count"]
        if index in index_views:
            assert ext["mode"] in ("TRIANGLES", "INDICES") and ext["byteStride"] in (2, 4)
        else:
            assert ext["mode"] == "ATTRIBUTES" and ext["byteStride"] % 4 == 0
            assert ext["byteStride"] == view.get("byteStride", ext["byteStride"])


def without_extension(path: Path, name: str) -> Path:
    """A copy of .gltf `path` (beside it, as `name`, sharing its buffers) as a reader that
    ignores EXT_meshopt_compression sees it."""
    doc = document(path)
    for view in doc["bufferViews"]:
        view.get("extensions", {}).pop(EXT, None)
    doc["extensionsUsed"] = [n for n in doc["extensionsUsed"] if n != EXT]
    out = path.parent / name
    out.write_text(json.dumps(doc))
    return out


@pytest.mark.parametrize("name", SHRINKING)
def test_compressed_outputs_hold_the_same_data_in_fewer_bytes(
    name: str, synthetic: Path, tmp_path: Path
) -> None:
    source = synthetic / name
    plain = tmp_path / f"plain{source.suffix}"
    expected = cull(source, plain, **LOSSLESS)
    packed = tmp_path / f"packed{source.suffix}"
    report = cull(source, packed, compress="meshopt", **LOSSLESS)
    doc = document(packed)
    assert compressed_views(doc) and doc["extensionsRequired"][-1] == EXT
    assert [b.get("extensions") for b in doc["buffers"]][1:] == [{EXT: {"fallback": True}}]
    assert report.file_bytes_after < expected.file_bytes_after
    assert report.max_vertex_error == expected.max_vertex_error <= report.error_bound
    assert report.settings["compress"] == "meshopt"
    assert doc["asset"]["extras"]["gltf-framecull"]["settings"]["compress"] == "meshopt"
    assert_same_accessors(plain, packed)
    assert_modes_follow_the_data(doc)
    assert_valid_output(source, packed)
    assert (
        cull(packed, tmp_path / "again.glb", compress="meshopt", **LOSSLESS).status
        == "already processed"
    )


@pytest.mark.parametrize("name", ["chain.glb", "layouts.gltf"])
def test_a_fallback_buffer_holds_the_same_data_for_readers_without_the_extension(
    name: str, synthetic: Path, tmp_path: Path
) -> None:
    source = synthetic / name
    cull(source, tmp_path / "plain.gltf", **LOSSLESS)
    out = tmp_path / "packed.gltf"
    cull(source, out, compress="meshopt", compress_fallback=True, **LOSSLESS)
    doc = document(out)
    assert compressed_views(doc) and EXT in doc["extensionsUsed"]
    assert EXT not in doc.get("extensionsRequired", [])
    fallback = doc["buffers"][1]
    assert fallback["extensions"] == {EXT: {"fallback": True}}
    if name == "layouts.gltf":  # an external .bin: the fallback data in a file beside it
        assert fallback["uri"] == "packed.fallback.bin"
        assert (tmp_path / fallback["uri"]).stat().st_size == fallback["byteLength"]
    assert_same_accessors(tmp_path / "plain.gltf", out)
    blind = without_extension(out, "blind.gltf")
    assert_same_accessors(tmp_path / "plain.gltf", blind)
    glb = tmp_path / "packed.glb"  # one binary chunk: the fallback data inside it
    cull(source, glb, compress="meshopt", compress_fallback=True, **LOSSLESS)
    assert len(document(glb)["buffers"]) == 1 and compressed_views(document(glb))
    assert_same_accessors(tmp_path / "plain.gltf", glb)
    assert_valid_output(source, out)
    assert_valid_output(source, glb)


@pytest.mark.parametrize("name", TINY)
def test_nothing_is_compressed_where_it_would_not_pay(
    name: str, synthetic: Path, tmp_path: Path
) -> None:
    """Every view too small for its compressed bytes and extension object to be smaller:
    no view compressed and the extension not listed, the output valid."""
    source = synthetic / name
    cull(source, tmp_path / f"plain{source.suffix}", **LOSSLESS)
    out = tmp_path / f"packed{source.suffix}"
    cull(source, out, compress="meshopt", **LOSSLESS)
    doc = document(out)
    assert not compressed_views(doc) and EXT not in doc.get("extensionsUsed", [])
    assert_same_accessors(tmp_path / f"plain{source.suffix}", out)
    assert_valid_output(source, out)


def views_of(data: bytes, role: str, accessor: dict, **view) -> tuple:
    """A bufferView holding `data` and how one accessor uses it (for encode_view)."""
    return {"buffer": 0, "byteLength": len(data), **view}, data, [(role, accessor, 4)]


def test_views_that_cannot_be_encoded_stay_uncompressed() -> None:
    """Odd element sizes, 1-byte indices, images and views nothing uses: None; data that
    can be encoded decodes, by meshoptimizer, to exactly its bytes (padded to whole
    elements)."""
    required = Compression(EXT, animation_only=False, fallback=False)
    ramp = np.arange(3000, dtype=np.float32).tobytes()
    cases = [
        views_of(bytes(3000), "animation", {"componentType": 5121, "type": "SCALAR"}),
        views_of(bytes(3000), "animation", {"componentType": 5122, "type": "VEC3"}),
        views_of(bytes(3000), "index", {"componentType": 5121, "type": "SCALAR"}),
        views_of(ramp, "image", {}),
        ({"buffer": 0, "byteLength": len(ramp)}, ramp, []),
    ]
    for view, data, found in cases:
        assert encode_view(view, data, found, required) is None
    float_ramp = {"componentType": 5126, "type": "VEC3", "count": 1000}
    body, payload, decoded = encode_view(*views_of(ramp, "vertex", float_ramp), required)
    assert (body["mode"], body["byteStride"], body["count"]) == ("ATTRIBUTES", 12, 1000)
    assert meshopt.decode_gltf_buffer(payload, 1000, 12, "ATTRIBUTES").tobytes() == ramp
    strip = np.arange(3001, dtype=np.uint16).tobytes()  # a line strip: INDICES, odd count
    body, payload, decoded = encode_view(
        {"buffer": 0, "byteLength": len(strip)},
        strip,
        [("index", {"componentType": 5123, "type": "SCALAR"}, 3)],
        required,
    )
    assert (body["mode"], body["byteStride"], body["count"], decoded) == ("INDICES", 2, 3001, strip)
    assert meshopt.decode_gltf_buffer(payload, 3001, 2, "INDICES").tobytes() == strip
    animation_only = Compression(EXT, animation_only=True, fallback=False)
    assert encode_view(*views_of(ramp, "vertex", float_ramp), animation_only) is None


def test_triangles_the_codec_would_rotate_are_written_as_indices() -> None:
    """meshoptimizer's triangle codec may rotate a triangle's corners; such indices go in
    INDICES mode, exact. Triangles in the order it expects go in TRIANGLES mode."""
    required = Compression(EXT, animation_only=False, fallback=False)
    grid = np.array(
        [[a, a + 31, a + 1, a + 1, a + 31, a + 32] for a in range(0, 900)], np.uint32
    ).ravel()
    shuffled = grid.reshape(-1, 3)[np.random.default_rng(3).permutation(grid.size // 3)].ravel()
    found = [("index", {"componentType": 5125, "type": "SCALAR"}, 4)]
    for indices, mode in ((grid, "TRIANGLES"), (shuffled, "INDICES")):
        data = indices.tobytes()
        rotated = meshopt.decode_index_buffer(meshopt.encode_index_buffer(indices), indices.size, 4)
        assert np.array_equal(rotated, indices) == (mode == "TRIANGLES")
        body, payload, _ = encode_view(
            {"buffer": 0, "byteLength": len(data)}, data, found, required
        )
        assert body["mode"] == mode
        decoded = meshopt.decode_gltf_buffer(payload, indices.size, 4, mode)
        assert np.array_equal(decoded, indices)


@pytest.mark.parametrize("name", ["chain.glb", "textured.glb"])
def test_three_js_decodes_and_poses_the_compressed_output_within_the_bound(
    name: str, synthetic: Path, tmp_path: Path
) -> None:
    source = synthetic / name
    cull(source, tmp_path / "plain.glb", **LOSSLESS)
    out = tmp_path / "packed.glb"
    report = cull(source, out, compress="meshopt", **LOSSLESS)
    assert compressed_views(document(out))
    worst = max(report.animations, key=lambda a: a.max_vertex_error)
    assert vertex_error(source, out, worst.index) <= report.error_bound
    times = Reference(source).measured_times(worst.index)
    for time in times[np.linspace(0, times.size - 1, 2).astype(int)]:
        posed = three_posed(out, worst.index, float(time))
        assert np.array_equal(posed, three_posed(tmp_path / "plain.glb", worst.index, float(time)))
        distance = np.linalg.norm(posed - three_posed(source, worst.index, float(time)), axis=1)
        assert distance.max() <= report.error_bound + 1e-5 * report.model_size


@pytest.mark.parametrize("fallback", [False, True], ids=["required", "fallback"])
def test_animation_keys_that_came_compressed_go_out_compressed(
    fallback: bool, synthetic: Path, tmp_path: Path
) -> None:
    """By default (compress none): the new animation keys compressed with the input's
    extension, required as the input required it; the uncompressed mesh data left as is."""
    source = meshopt_encoded(
        synthetic / "chain.glb",
        tmp_path / f"in{'.gltf' if fallback else '.glb'}",
        fallback=fallback,
    )
    out = tmp_path / "out.gltf"
    report = cull(source, out, **LOSSLESS)
    assert report.max_vertex_error <= report.error_bound
    doc = document(out)
    animation = {
        doc["accessors"][s[key]]["bufferView"]
        for a in doc["animations"]
        for s in a["samplers"]
        for key in ("input", "output")
    }
    packed = set(compressed_views(doc))
    assert animation & packed and (EXT in doc.get("extensionsRequired", [])) is not fallback
    reference = Reference(out)
    for index in animation - packed:  # what is left would not be smaller compressed
        data, start = reference._view(index)
        chunk = np.frombuffer(data, np.uint8, doc["bufferViews"][index]["byteLength"], start)
        encoded = meshopt.encode_vertex_buffer_level(
            chunk[: chunk.size // 4 * 4].reshape(-1, 4), 2, 0
        )
        assert len(encoded) + EXTENSION_JSON >= chunk.size
    cull(synthetic / "chain.glb", tmp_path / "plain.gltf", **LOSSLESS)
    a, b = Reference(tmp_path / "plain.gltf"), Reference(out)
    for index in range(len(a.gltf.accessors)):
        assert np.array_equal(a.accessor(index), b.accessor(index)), index
    assert_valid_output(source, out)


def test_bad_compress_values_exit_2(synthetic: Path, tmp_path: Path) -> None:
    from test_cli import run

    done = run(synthetic / "chain.glb", tmp_path / "out.glb", "--compress", "draco")
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1
    assert "--compress" in done.stderr and not (tmp_path / "out.glb").exists()
    (tmp_path / ".gltf-framecull.toml").write_text('compress = "zip"\n')
    shutil.copy(synthetic / "chain.glb", tmp_path / "in.glb")
    done = run(tmp_path / "in.glb", tmp_path / "out.glb")
    assert done.returncode == 2 and "compress" in done.stderr, done.stderr


@pytest.mark.parametrize("name", REAL)
def test_real_assets_shrink_with_the_same_data(name: str, tmp_path: Path) -> None:
    source = real_asset(name)
    expected = cull(source, tmp_path / "plain.glb", **LOSSLESS)
    report = cull(source, tmp_path / "packed.glb", compress="meshopt", **LOSSLESS)
    assert report.file_bytes_after < expected.file_bytes_after
    assert report.max_vertex_error == expected.max_vertex_error <= report.error_bound
    assert_same_accessors(tmp_path / "plain.glb", tmp_path / "packed.glb")
    before, after = validate(tmp_path / "plain.glb", tmp_path / "packed.glb")
    assert after["errors"] == before["errors"] == 0
