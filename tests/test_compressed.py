"""Issue 13, compressed inputs read: meshopt bufferViews (EXT_ and KHR_meshopt_compression)
and Draco primitives are decoded for everything the tool measures, and written back as they
came. Here on the synthetic fixtures, compressed by meshoptimizer's own encoder and by
gltf-transform: the same results as the uncompressed file, the filters decoded within their
known precision, and corrupted compressed data refused with its JSON pointer
(test_compressed_real.py: every real asset)."""

from __future__ import annotations

from pathlib import Path

import meshopt
import numpy as np
import pytest
from compressed_inputs import DRACO, EXT, KHR, compressed_bytes, made_with, meshopt_encoded
from conftest import assert_valid_output
from reference import vertex_error
from strict_cases import edited, glb_parts, set_path, write_glb
from test_strict import assert_refused

from gltf_framecull import cull
from gltf_framecull.gltf.accessors import read_accessor
from gltf_framecull.gltf.document import read_asset

rng = np.random.default_rng(13)


@pytest.mark.parametrize(("name", "version"), [(EXT, 0), (KHR, 1)])
def test_a_meshopt_file_is_culled_as_its_uncompressed_self(
    synthetic: Path, tmp_path: Path, name: str, version: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every bufferView compressed losslessly: the same model size, frames and errors as
    the plain file (errors: without the meshopt filters its compressed keys now get,
    test_compress.py; frames: with the whole bound given to them, as for the plain file,
    not the other shares of steps.FRAME_SHARES, and the key modes chosen as for the plain
    file, not also tried on shared frames, steps._key_alternatives); the mesh data written
    back compressed, byte for byte."""
    from gltf_framecull.pipeline import steps

    monkeypatch.setattr(steps, "FRAME_SHARES", (1.0,))
    monkeypatch.setattr(steps, "_key_alternatives", lambda run: [run])
    plain = synthetic / "chain.glb"
    packed = meshopt_encoded(plain, tmp_path / "in.glb", name, version)
    expected = cull(plain, tmp_path / "plain.glb")
    report = cull(packed, tmp_path / "out.glb")
    assert report.model_size == expected.model_size
    assert max(report.max_vertex_error, expected.max_vertex_error) <= report.error_bound
    assert [a.frames_after for a in report.animations] == [
        a.frames_after for a in expected.animations
    ]
    lossless = cull(packed, tmp_path / "lossless.glb", no_quantize=True)
    assert (
        lossless.max_vertex_error
        == cull(plain, tmp_path / "p.glb", no_quantize=True).max_vertex_error
    )
    kept = compressed_bytes(tmp_path / "out.glb")["meshopt"]
    assert kept and sorted(kept) == sorted(compressed_bytes(packed)["meshopt"])
    doc, _ = glb_parts(tmp_path / "out.glb")
    assert doc["extensionsRequired"] == [name]
    assert [b.get("extensions") for b in doc["buffers"]] == [None, {name: {"fallback": True}}]
    assert_valid_output(packed, tmp_path / "out.glb")
    worst = max(report.animations, key=lambda a: a.max_vertex_error)
    assert vertex_error(packed, tmp_path / "out.glb", worst.index) <= report.error_bound


def test_uncompressed_fallback_data_is_kept_beside_the_compressed(
    synthetic: Path, tmp_path: Path
) -> None:
    """A fallback buffer with data (the extension used, not required): written into the
    one buffer beside the compressed bytes, each view's fallback what its data decodes to."""
    source = meshopt_encoded(synthetic / "chain.glb", tmp_path / "in.gltf", fallback=True)
    report = cull(source, tmp_path / "out.glb")
    assert report.model_size == cull(synthetic / "chain.glb", tmp_path / "p.glb").model_size
    doc, binary = glb_parts(tmp_path / "out.glb")
    assert len(doc["buffers"]) == 1 and "extensionsRequired" not in doc
    views = [v for v in doc["bufferViews"] if EXT in v.get("extensions", {})]
    assert views
    for view in views:
        ext, start = view["extensions"][EXT], view.get("byteOffset", 0)
        packed = binary[ext.get("byteOffset", 0) : ext.get("byteOffset", 0) + ext["byteLength"]]
        rows = meshopt.decode_gltf_buffer(
            packed, ext["count"], ext["byteStride"], ext["mode"], ext.get("filter", "NONE")
        )
        assert rows.tobytes() == binary[start : start + view["byteLength"]]
    assert_valid_output(source, tmp_path / "out.glb")


def _with_views(source: Path, out: Path, name: str, entries: list[tuple]) -> Path:
    """`source` (GLB) with one compressed bufferView and accessor per entry (rows of bytes
    [n, stride] as the filter left them, mode, filter, accessor properties), their decoded
    layout in a fallback buffer without data."""
    doc, binary = glb_parts(source)
    data, end = bytearray(binary), 0
    doc["buffers"].append({"byteLength": 1, "extensions": {name: {"fallback": True}}})
    for rows, mode, kind, accessor in entries:
        count, stride = rows.shape if mode == "ATTRIBUTES" else (rows.size, rows.itemsize)
        encoded = meshopt.encode_gltf_buffer(rows, mode, 1 if name == KHR else 0)
        data += b"\0" * (-len(data) % 4)
        ext = {"buffer": 0, "byteOffset": len(data), "byteLength": len(encoded)}
        ext |= {"byteStride": stride, "mode": mode, "count": count, "filter": kind}
        data += encoded
        view = {"buffer": len(doc["buffers"]) - 1, "byteOffset": end}
        view |= {"byteLength": count * stride, "extensions": {name: ext}}
        end += -(-count * stride // 4) * 4
        doc["bufferViews"].append(view)
        doc["accessors"].append({"bufferView": len(doc["bufferViews"]) - 1, **accessor})
    doc["buffers"][0]["byteLength"], doc["buffers"][-1]["byteLength"] = len(data), end
    doc["extensionsUsed"] = [*doc.get("extensionsUsed", []), name]
    doc["extensionsRequired"] = [*doc.get("extensionsRequired", []), name]
    return write_glb(out, doc, bytes(data))


def _unit(n: int, width: int) -> np.ndarray:
    values = rng.normal(size=(n, width))
    return values / np.linalg.norm(values, axis=1, keepdims=True)


def test_filters_decode_within_their_precision(synthetic: Path, tmp_path: Path) -> None:
    """Values encoded with each filter (meshoptimizer's encoder), read back through the one
    accessor reader: within the filter's quantization step; index modes exactly."""
    quats, offsets = _unit(200, 4), rng.normal(scale=[0.01, 3.0, 300.0], size=(200, 3))
    normals, colors = _unit(200, 3), rng.uniform(size=(200, 4))
    triangles, sequence = rng.integers(0, 500, 300).astype(np.uint16), np.arange(99, dtype="u4")
    vec = {"type": "VEC4", "count": 200, "normalized": True}
    entries = [
        (meshopt.encode_filter_quat(quats, 8, 12), "ATTRIBUTES", "QUATERNION",
         vec | {"componentType": 5122}),
        (meshopt.encode_filter_exp(offsets, 15, "SharedVector"), "ATTRIBUTES", "EXPONENTIAL",
         {"type": "VEC3", "count": 200, "componentType": 5126}),
        (meshopt.encode_filter_oct(np.c_[normals, np.ones(200)], 8, 12), "ATTRIBUTES",
         "OCTAHEDRAL", vec | {"componentType": 5122}),
        (meshopt.encode_filter_color(colors, 4, 8), "ATTRIBUTES", "COLOR",
         vec | {"componentType": 5121}),
        (triangles, "TRIANGLES", "NONE", {"type": "SCALAR", "count": 300, "componentType": 5123}),
        (sequence, "INDICES", "NONE", {"type": "SCALAR", "count": 99, "componentType": 5125}),
    ]  # fmt: skip
    source = _with_views(synthetic / "chain.glb", tmp_path / "f.glb", KHR, entries)
    asset = read_asset(source)
    first = len(asset.gltf["accessors"]) - len(entries)
    got = [read_accessor(asset, first + k) for k in range(len(entries))]
    step = {12: 1 / (2**11 - 1), 8: 1 / 255}  # one quantization step of [-1, 1] or [0, 1]
    signs = np.sign(np.sum(got[0] * quats, axis=1, keepdims=True))  # q and -q: one rotation
    assert np.abs(got[0] * signs - quats).max() <= step[12]  # of ±1/√2: a step covers it
    # the shared exponent keeps the largest component below 2^14 mantissa steps (15 bits
    # signed), so a step is at most 2^-13 of it: half a step, plus float32 rounding
    bound = np.abs(offsets).max(axis=1, keepdims=True) * 2**-14 * (1 + 1e-6)
    assert np.all(np.abs(got[1] - offsets) <= bound)
    assert np.abs(got[2][:, :3] - normals).max() <= 2 * step[12]  # two encoded coordinates
    assert np.abs(got[3] - colors).max() <= 2 * step[8]  # YCoCg: two rounding steps
    assert np.array_equal(got[4][:, 0], triangles)
    assert np.array_equal(got[5][:, 0], sequence)
    assert np.abs(got[1] - offsets).max() > 0  # lossy: these are the filtered values


@pytest.fixture(scope="module")
def packed(synthetic: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """chain.glb with every bufferView compressed (EXT_meshopt_compression)."""
    return meshopt_encoded(synthetic / "chain.glb", tmp_path_factory.mktemp("m") / "in.glb")


@pytest.fixture(scope="module")
def draco(synthetic: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """chain.glb with its mesh Draco-compressed by gltf-transform."""
    out = tmp_path_factory.mktemp("d") / "in.glb"
    return made_with("draco", synthetic / "chain.glb", out)


def test_a_draco_file_is_read_culled_and_kept(synthetic: Path, draco: Path, tmp_path: Path) -> None:
    """Positions decoded (not zeros): the model size of the plain file within Draco's
    quantization; the bound holds by the reference's own Draco decoding; the bitstream is
    written back as it came."""
    expected = cull(synthetic / "chain.glb", tmp_path / "plain.glb")
    report = cull(draco, tmp_path / "out.glb")
    assert report.model_size == pytest.approx(expected.model_size, rel=1e-3)
    assert report.max_vertex_error <= report.error_bound
    worst = max(report.animations, key=lambda a: a.max_vertex_error)
    assert vertex_error(draco, tmp_path / "out.glb", worst.index) <= report.error_bound
    assert compressed_bytes(tmp_path / "out.glb")["draco"] == compressed_bytes(draco)["draco"]
    assert_valid_output(draco, tmp_path / "out.glb")


def test_a_decimated_draco_primitive_is_written_uncompressed(draco: Path, tmp_path: Path) -> None:
    report = cull(draco, tmp_path / "out.glb", decimate=0.5)
    assert report.primitives[0].status == "decimated"
    assert report.triangles_after < report.triangles_before
    doc, _ = glb_parts(tmp_path / "out.glb")
    assert DRACO not in str(doc)  # the extension and its names are gone
    assert_valid_output(draco, tmp_path / "out.glb")


def _bytes_edited(source: Path, out: Path, view: int, at: int) -> Path:
    """`source` with byte `at` of bufferView `view`'s compressed data inverted."""
    doc, binary = glb_parts(source)
    ext = doc["bufferViews"][view]["extensions"][EXT]
    data = bytearray(binary)
    data[ext["byteOffset"] + at] ^= 0xFF
    return write_glb(out, doc, bytes(data))


M = f"/bufferViews/3/extensions/{EXT}"
MESHOPT_CASES = [
    (f"{M}/byteLength", 40, f"{M}: ATTRIBUTES data cannot be decoded"),  # truncated
    (f"{M}/count", 161, f"{M}: byteStride 4 × count 161 is not the bufferView's"),
    (f"{M}/mode", "FOO", f'{M}/mode: "FOO" is not one of'),
    (f"{M}/mode", "TRIANGLES", f"{M}/count: 160 is not a multiple of 3"),
    (f"{M}/filter", "QUATERNION", f"{M}/byteStride: 4 is not a byteStride of the QUATERNION"),
    (f"{M}/filter", "COLOR", f'{M}/filter: "COLOR" is not one of'),  # KHR only
    (f"{M}/buffer", 1, f"{M}/buffer: buffer 1 is a fallback buffer"),
    (f"{M}/byteOffset", 10**6, f"{M}: bytes 1000000.."),
    (f"{M}/count", 2**28, f"{M}: byteStride 4 × count"),
    ("/bufferViews/3/extensions", {}, "/bufferViews/3: buffer 1 is a meshopt fallback buffer"),
]  # fmt: skip


@pytest.mark.parametrize(("where", "value", "expected"), MESHOPT_CASES)
def test_corrupted_meshopt_data_is_refused(
    capsys, packed: Path, tmp_path: Path, where: str, value, expected: str
) -> None:
    """Exit 2, one line with the extension's JSON pointer, nothing written."""
    source = edited(packed, tmp_path / "in.glb", lambda d: set_path(d, where, value))
    assert_refused(capsys, source, tmp_path / "out.glb", expected)


def test_meshopt_data_corrupted_inside_is_refused(capsys, packed: Path, tmp_path: Path) -> None:
    """A wrong header byte, a count that needs more data than there is, more elements than
    the compressed bytes can hold (refused before anything is decoded)."""
    source = _bytes_edited(packed, tmp_path / "header.glb", 3, 0)
    assert_refused(capsys, source, tmp_path / "out.glb", f"{M}: ATTRIBUTES data cannot be")

    def more(doc: dict) -> None:  # 96 more elements, the parent's length to match
        doc["bufferViews"][3]["extensions"][EXT]["count"] = 256
        doc["bufferViews"][3]["byteLength"] = 1024

    source = edited(packed, tmp_path / "count.glb", more)
    assert_refused(capsys, source, tmp_path / "out.glb", f"{M}: ATTRIBUTES data cannot be")

    def huge(doc: dict) -> None:
        doc["bufferViews"][3]["extensions"][EXT]["count"] = 2**26
        doc["bufferViews"][3]["byteLength"], doc["buffers"][1]["byteLength"] = 2**28, 2**29

    source = edited(packed, tmp_path / "huge.glb", huge)
    assert_refused(capsys, source, tmp_path / "out.glb", "elements of 4 bytes cannot come from")


D = f"/meshes/0/primitives/0/extensions/{DRACO}"
DRACO_CASES = [
    ("/bufferViews/2/byteLength", 100, f"{D}: cannot be decoded"),
    (f"{D}/attributes/POSITION", 9, f"{D}/attributes/POSITION: attribute id 9 is not in"),
    (f"{D}/attributes/TEXCOORD_0", 1, f"{D}/attributes/TEXCOORD_0: is not an attribute of"),
    ("/accessors/0/count", 210, "/meshes/0/primitives/0/indices: decodes to 216 × 1 values"),
    ("/accessors/4/componentType", 5121, f"{D}/attributes/WEIGHTS_0: decodes to float32"),
    ("/meshes/0/primitives/0/mode", 5, "/meshes/0/primitives/0/mode: only TRIANGLES Draco"),
    (f"{D}/bufferView", 7, f"{D}/bufferView: 7 is not a valid index"),
]  # fmt: skip


@pytest.mark.parametrize(("where", "value", "expected"), DRACO_CASES)
def test_corrupted_draco_data_is_refused(
    capsys, draco: Path, tmp_path: Path, where: str, value, expected: str
) -> None:
    source = edited(draco, tmp_path / "in.glb", lambda d: set_path(d, where, value))
    assert_refused(capsys, source, tmp_path / "out.glb", expected)
