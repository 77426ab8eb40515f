"""Issue 12: every input handled. One table-driven test per class of bad input, each on
inputs made here from the synthetic fixtures (strict_cases.py): the error boundary, the
confined file system, valid output, the structural reader and the vertex data (animation
content and bounded time: test_strict_animation.py).

The contract: bad input → exit 2 and one line `gltf-framecull: error: FILE: /pointer:
problem`, nothing written; a bug → exit 3 and one line."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import pytest
from strict_cases import (
    PREFIX,
    assert_refused,
    edited,
    edited_floats,
    glb_parts,
    json_text_glb,
    run,
    set_path,
    write_glb,
)

from gltf_framecull.gltf.document import Asset, serialize
from gltf_framecull.shell import cli

# --- 1. the error boundary --------------------------------------------------------------


def test_error_boundary(capsys, synthetic: Path, tmp_path: Path, monkeypatch) -> None:
    """Bad input: exit 2 with one line; a bug: exit 3 with one line, the traceback only
    with --debug; a folder as the output: exit 2."""
    folder = tmp_path / "out.glb"
    folder.mkdir()
    code, lines = run(capsys, synthetic / "chain.glb", folder)
    assert code == 2 and len(lines) == 1 and "is a folder" in lines[0], lines

    def broken(*args, **kwargs):
        raise KeyError("a bug")

    monkeypatch.setattr(cli, "cull", broken)
    for flags, traceback in (([], False), (["--debug"], True)):
        code, lines = run(capsys, synthetic / "chain.glb", tmp_path / "o.glb", *flags)
        assert code == 3, lines
        assert lines[0].startswith(PREFIX) and "internal error, please report" in lines[0]
        assert ("Traceback (most recent call last):" in lines) is traceback
        assert traceback or len(lines) == 1


def test_batch_failures_go_through_the_same_map(synthetic, tmp_path, monkeypatch) -> None:
    """batch.run_one: bad input is a failed file with the reader's line, a bug is marked
    internal (the batch exits 3)."""
    from gltf_framecull.shell import batch

    bad = edited(synthetic / "chain.glb", tmp_path / "bad.glb", lambda d: set_path(d, "/scene", 9))
    result = batch.run_one(bad, tmp_path / "out" / "bad.glb", batch.Options.make())
    assert not result.internal and "/scene: 9 is not a valid index" in result.error
    monkeypatch.setattr(batch, "cull", lambda *a: {}["bug"])
    good = synthetic / "chain.glb"
    result = batch.run_one(good, tmp_path / "out" / "c.glb", batch.Options.make())
    assert result.internal and "internal error, please report" in result.error


def test_a_bound_too_large_to_compute_is_bad_input(capsys, synthetic, tmp_path) -> None:
    """1e308 of the model size overflows: bad input, not an internal error."""
    expected = "the error bound, 1e+308 of the model size 2.268, is too large to compute"
    source = synthetic / "chain.glb"
    assert_refused(capsys, source, tmp_path / "out.glb", expected, "--max-error-rel", "1e308")


# --- 2. a confined file system ------------------------------------------------------------


def _gltf_with_buffer_uri(synthetic: Path, folder: Path, uri: str) -> Path:
    doc = json.loads((synthetic / "layouts.gltf").read_text())
    doc["buffers"][0]["uri"] = uri
    path = folder / "asset.gltf"
    path.write_text(json.dumps(doc))
    return path


def _outside(synthetic: Path, tmp: Path) -> tuple[Path, str]:
    (tmp / "x.bin").write_bytes((synthetic / "layouts.bin").read_bytes())
    return tmp / "in", "../x.bin"


def _symlink(synthetic: Path, tmp: Path) -> tuple[Path, str]:
    (tmp / "x.bin").write_bytes((synthetic / "layouts.bin").read_bytes())
    (tmp / "in" / "link.bin").symlink_to(tmp / "x.bin")
    return tmp / "in", "link.bin"


def _fifo(synthetic: Path, tmp: Path) -> tuple[Path, str]:
    os.mkfifo(tmp / "in" / "pipe.bin")
    return tmp / "in", "pipe.bin"


def _larger(synthetic: Path, tmp: Path) -> tuple[Path, str]:
    (tmp / "in" / "big.bin").write_bytes((synthetic / "layouts.bin").read_bytes() + b"\0" * 64)
    return tmp / "in", "big.bin"


def _fixed(uri: str):
    return lambda synthetic, tmp: (tmp / "in", uri)


@pytest.mark.parametrize(
    ("make", "expected"),
    [
        (_outside, "outside the asset's folder"),
        (_fixed("..%2Fx.bin"), "outside the asset's folder"),
        (_symlink, "outside the asset's folder"),
        (_fifo, "is not a regular file"),
        (_larger, "more than byteLength"),
        (_fixed("/etc/passwd"), "/buffers/0/uri"),
        (_fixed("file:///etc/passwd"), "not a relative file reference"),
        (_fixed("https://example.com/x.bin"), "not a relative file reference"),
        (_fixed("data:text/plain;base64,AAAA"), "is not one of"),
        (_fixed("data:application/octet-stream,%00%01"), "byteLength is"),
    ],
    ids=["dotdot", "percent-dotdot", "symlink", "fifo", "larger", "absolute", "file-scheme",
         "network", "data-mime", "data-percent-short"],
)
def test_confined_file_system(capsys, synthetic: Path, tmp_path: Path, make, expected) -> None:
    (tmp_path / "in").mkdir()
    folder, uri = make(synthetic, tmp_path)
    source = _gltf_with_buffer_uri(synthetic, folder, uri)
    started = time.monotonic()
    assert_refused(capsys, source, tmp_path / "out.glb", expected)
    assert time.monotonic() - started < 20  # a FIFO is never opened


def test_symlink_loops_are_bad_input_or_skipped(capsys, synthetic: Path, tmp_path: Path) -> None:
    """A symlink loop given as the input is bad input (exit 2, one line); one found in a
    folder is no file, and the folder's files are processed."""
    loop, other = tmp_path / "a.glb", tmp_path / "b.glb"
    os.symlink(other, loop)
    os.symlink(loop, other)
    assert_refused(capsys, loop, tmp_path / "out.glb", "cannot read file")
    folder = tmp_path / "art"
    folder.mkdir()
    (folder / "c.glb").write_bytes((synthetic / "chain.glb").read_bytes())
    os.symlink(folder / "d.glb", folder / "e.glb")
    os.symlink(folder / "e.glb", folder / "d.glb")
    code, _ = run(capsys, "--out-dir", tmp_path / "out", folder)
    assert code == 0 and (tmp_path / "out" / "c.glb").is_file()


def test_no_file_the_input_reads_is_overwritten(capsys, synthetic: Path, tmp_path: Path) -> None:
    """`l.gltf` reads `layouts.bin`; written as `layouts.gltf` its buffer would be written
    to `layouts.bin` and break `l.gltf`: refused, nothing written. Written elsewhere, or in
    place (its own .bin, on purpose), it goes through."""
    for name in ("layouts.gltf", "layouts.bin"):
        (tmp_path / name).write_bytes((synthetic / name).read_bytes())
    source = tmp_path / "l.gltf"
    source.write_bytes((tmp_path / "layouts.gltf").read_bytes())
    kept = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    code, lines = run(capsys, source, tmp_path / "layouts.gltf")
    assert code == 2 and "writing" in lines[0] and "/buffers/0/uri" in lines[0], lines
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == kept
    assert run(capsys, source, tmp_path / "other.gltf")[0] == 0
    assert run(capsys, "--in-place", source)[0] == 0


def test_percent_encoded_data_uri_is_read(capsys, synthetic: Path, tmp_path: Path) -> None:
    import urllib.parse

    data = (synthetic / "layouts.bin").read_bytes()
    uri = "data:application/gltf-buffer," + urllib.parse.quote(data)
    source = _gltf_with_buffer_uri(synthetic, tmp_path, uri)
    code, lines = run(capsys, source, tmp_path / "out.glb")
    assert code == 0, lines


# --- 3. valid output ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("literal", "pointer"),
    [("NaN", "/nodes/0/translation/0"), ("Infinity", "/nodes/0/translation/0"),
     ("-Infinity", "/nodes/0/translation/0"), ("1e309", "/nodes/0/translation/0")],
)  # fmt: skip
def test_non_finite_numbers_are_refused(capsys, synthetic, tmp_path, literal, pointer) -> None:
    doc, binary = glb_parts(synthetic / "chain.glb")
    doc["nodes"][0]["translation"][0] = "@@"
    text = json.dumps(doc).replace('"@@"', literal)
    source = json_text_glb(tmp_path / "in.glb", text, binary)
    assert_refused(capsys, source, tmp_path / "out.glb", f"{pointer}: number is not finite")


@pytest.mark.parametrize("key", ["extensions", "ext\\u0065nsions"])
def test_extension_objects_are_checked_however_spelled(capsys, synthetic, tmp_path, key):
    """The reader skips its walk over `extensions` when the JSON text names none: a key
    spelled with a \\u escape is still the same key, and still checked."""
    doc, binary = glb_parts(synthetic / "chain.glb")
    doc["nodes"][1]["@@"] = {"EXT_mesh_gpu_instancing": 5}
    text = json.dumps(doc).replace('"@@"', f'"{key}"')
    source = json_text_glb(tmp_path / "in.glb", text, binary)
    expected = "/nodes/1/extensions/EXT_mesh_gpu_instancing: a number where an extension"
    assert_refused(capsys, source, tmp_path / "out.glb", expected)


def test_no_empty_top_level_arrays_are_written(tmp_path: Path) -> None:
    doc = {"asset": {"version": "2.0"}, "accessors": [], "bufferViews": [], "nodes": [{}]}
    asset = Asset(tmp_path / "a.gltf", doc, [], tmp_path)
    files = serialize(asset, tmp_path / "a.gltf")
    written = json.loads(files[tmp_path / "a.gltf"])
    assert written == {"asset": {"version": "2.0"}, "nodes": [{}]}


# --- 4. the strict structural reader ------------------------------------------------------

STRUCTURE = [
    ("/asset", "2.0", "/asset: a string where an object belongs"),
    ("/nodes", {"a": 1}, "/nodes: an object where an array belongs"),
    ("/bufferViews/0", None, "/bufferViews/0: null where an object belongs"),
    ("/nodes/0/children/0", True, "/nodes/0/children/0: true is not a valid"),
    ("/nodes/0/children/0", 1.0, "/nodes/0/children/0: 1.0 is not a valid"),
    ("/nodes/0/children/0", -1, "/nodes/0/children/0: -1 is not a valid"),
    ("/nodes/6/mesh", None, "/nodes/6/mesh: null is not a valid"),
    ("/nodes/6/skin", 1, "/nodes/6/skin: 1 is not a valid index into /skins"),
    ("/meshes/0/primitives/0/indices", "4", '/meshes/0/primitives/0/indices: "4"'),
    ("/animations/0/channels/0/target/node", 7, "/animations/0/channels/0/target/node: 7"),
    ("/animations/0/channels/0/sampler", 5, "/animations/0/channels/0/sampler: 5"),
    ("/accessors/0/byteOffset", -4, "/accessors/0/byteOffset: -4 is less than 0"),
    ("/accessors/0/byteOffset", 2, "/accessors/0: byteOffset 2 is not aligned"),
    ("/accessors/0/count", 41, "/accessors/0: data ends at byte 492, past bufferView 0"),
    ("/accessors/0/componentType", 5130, "/accessors/0/componentType: 5130"),
    ("/accessors/0/type", "VEC5", '/accessors/0/type: "VEC5"'),
    ("/bufferViews/0/byteStride", 6, "/bufferViews/0/byteStride: 6 is not a multiple of 4"),
    ("/bufferViews/0/byteStride", 256, "/bufferViews/0/byteStride: 256"),
    ("/bufferViews/0/byteStride", 8, "/accessors/0: byteStride 8 of bufferView 0 is less"),
    ("/bufferViews/0/byteLength", 20000, "/bufferViews/0: bytes 0..20000 run past"),
    ("/buffers/0/byteLength", "11588", '/buffers/0/byteLength: "11588" is not an integer'),
    ("/accessors/0/sparse", {"count": 1, "indices": {"bufferView": 4, "componentType": 5126},
                             "values": {"bufferView": 0}},
     "/accessors/0/sparse/indices/componentType: 5126"),
    ("/accessors/0/sparse", {"count": 1, "indices": {"bufferView": 4, "componentType": 5123},
                             "values": {"bufferView": 4, "byteOffset": 428}},
     "/accessors/0/sparse/values: data ends at byte 440"),
    ("/accessors/0/sparse", {"count": 2, "indices": {"bufferView": 4, "componentType": 5123,
                                                     "byteOffset": 2}, "values": {"bufferView": 4}},
     "/accessors/0/sparse/indices: the indices are not strictly increasing"),  # 5, 1
    ("/accessors/0/sparse", {"count": 2, "indices": {"bufferView": 4, "componentType": 5123,
                                                     "byteOffset": 4}, "values": {"bufferView": 4}},
     "/accessors/0/sparse/indices: the indices are not strictly increasing"),  # 1, 1
    ("/accessors/0/sparse", {"count": 1, "indices": {"bufferView": 4, "componentType": 5125},
                             "values": {"bufferView": 4}},
     "/accessors/0/sparse/indices: index 327680 is past the accessor's 40 elements"),  # 0, 5
    ("/meshes/0/primitives/0/extensions", {"KHR_draco_mesh_compression": 5},
     "/primitives/0/extensions/KHR_draco_mesh_compression: a number where an extension object"),
    ("/nodes/1/extensions", {"EXT_mesh_gpu_instancing": None},
     "/nodes/1/extensions/EXT_mesh_gpu_instancing: null where an extension object belongs"),
    ("/nodes/1/extensions", {"EXT_mesh_gpu_instancing": {"attributes": [0]}},
     "/nodes/1/extensions/EXT_mesh_gpu_instancing/attributes: an array where an object"),
    ("/nodes/1/extensions", 5, "/nodes/1/extensions: a number where an object belongs"),
    ("/animations/0/samplers/0/extensions", {"KHR_x~/y": "a"},
     "/animations/0/samplers/0/extensions/KHR_x~0~1y: a string where an extension object"),
    ("/nodes/1/extras", {"extensions": 7, "a": [{"extensions": []}]}, ""),  # the application's
    ("/nodes/1/extensions", {"VENDOR_x": {"extensions": [".png"]}}, ""),  # the extension's
    ("/extensionsRequired", ["EXT_unknown_thing"], "/extensionsRequired/0: EXT_unknown_thing"),
    ("/extensionsRequired", ["KHR_draco_mesh_compression"], ""),  # decoded (test_compressed.py)
    ("/extensionsRequired", ["EXT_meshopt_compression"], ""),
    ("/extras", json.loads("[" * 150 + "]" * 150), ""),  # accepted: below the depth limit
    ("/asset/version", "1.0", '/asset/version: "1.0": only glTF 2.x'),
    ("/scene", 3, "/scene: 3 is not a valid index into /scenes"),
    ("/nodes/0/rotation", [0, 0, 0, 0], "/nodes/0/rotation: is the zero quaternion"),
    ("/animations/0/channels/0/target/path", "foo",
     '/channels/0/target/path: "foo" is not one of "translation", "rotation"'),
    ("/nodes/5/children", [0], "/nodes: the node hierarchy has a cycle"),
    ("/meshes/0/primitives/0/attributes", {"POSITION": 0, "JOINTS_0": 2},
     "/meshes/0/primitives/0/attributes: JOINTS_0 has no WEIGHTS_0 beside it"),
    ("/animations/0/channels/0/target", {"node": 2}, "/channels/0/target: 'path' is missing"),
    ("/meshes/0/primitives/0/targets", [{"POSITION": 3}], "/targets/0/POSITION: a morph"),
    ("/skins/0/joints/1", 1, "/skins/0/joints/1: node 1 is joint 0 already"),
    ("/accessors/4/componentType", 5122, "/meshes/0/primitives/0/indices: indices are not"),
    ("/meshes/0/primitives/0/attributes/JOINTS_0", 0, "/attributes/JOINTS_0: JOINTS_0 accessor"),
    ("/accessors/1/count", 39, "/meshes/0/primitives/0: attributes have different counts"),
    ("/accessors/3", {"componentType": 5126, "count": 10**30, "type": "VEC4"}, "without data"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("where", "value", "expected"), STRUCTURE, ids=[f"{w}={v!r}"[:40] for w, v, _ in STRUCTURE]
)
def test_structure_is_checked(capsys, synthetic, tmp_path, where, value, expected) -> None:
    source = edited(
        synthetic / "chain.glb", tmp_path / "in.glb", lambda d: set_path(d, where, value)
    )
    if not expected:
        assert run(capsys, source, tmp_path / "out.glb")[0] == 0
        return
    assert_refused(capsys, source, tmp_path / "out.glb", expected)


def _deep(doc: dict) -> str:
    return json.dumps(doc)[:-1] + ',"extras":' + "[" * 100_000 + "]" * 100_000 + "}"


def _glb(synthetic: Path, change) -> bytes:
    data = bytearray((synthetic / "chain.glb").read_bytes())
    change(data)
    return bytes(data)


def _set_u32(offset: int, value: int):
    return lambda data: data.__setitem__(slice(offset, offset + 4), value.to_bytes(4, "little"))


@pytest.mark.parametrize(
    ("make", "expected"),
    [
        (lambda s: _glb(s, _set_u32(8, len((s / "chain.glb").read_bytes()) - 4)),
         "GLB header says"),
        (lambda s: _glb(s, lambda d: d.extend(b"\0" * 4)), "GLB header says"),
        (lambda s: _glb(s, _set_u32(12, 6)), "not a multiple of 4"),
        (lambda s: _glb(s, _set_u32(16, 0x004E4942)), "does not start with a JSON chunk"),
        (lambda s: _glb(s, lambda d: d.__setitem__(slice(0, 4), b"glTX")), ""),
    ],
    ids=["short-header", "long-file", "chunk-length", "bin-first", "bad-magic"],
)  # fmt: skip
def test_glb_framing_is_checked(capsys, synthetic, tmp_path, make, expected) -> None:
    source = tmp_path / "in.glb"
    source.write_bytes(make(synthetic))
    assert_refused(capsys, source, tmp_path / "out.glb", expected)


def test_deep_json_is_refused_without_recursion(capsys, synthetic, tmp_path) -> None:
    doc, binary = glb_parts(synthetic / "chain.glb")
    source = json_text_glb(tmp_path / "in.glb", _deep(doc), binary)
    assert_refused(capsys, source, tmp_path / "out.glb", "levels deep, more than")


# --- 5. the vertex data ---------------------------------------------------------------------


def test_write_glb_helper_round_trips(synthetic: Path, tmp_path: Path) -> None:
    doc, binary = glb_parts(synthetic / "chain.glb")
    assert glb_parts(write_glb(tmp_path / "c.glb", doc, binary))[0] == doc


@pytest.mark.parametrize(
    ("accessor", "values", "expected"),
    [
        (0, {4: float("nan")}, "/meshes/0/primitives/0/attributes/POSITION: holds values that"),
        (5, {0: float("inf")}, "/skins/0/inverseBindMatrices: holds values that are not finite"),
        (3, {1: float("-inf")}, "/attributes/WEIGHTS_0: holds values that are not finite"),
        (4, {0: 1e-41}, "/meshes/0/primitives/0/indices: an index is not below 40"),
    ],
    ids=["position-nan", "ibm-inf", "weight-inf", "index-range"],
)
def test_vertex_data_is_checked(capsys, synthetic, tmp_path, accessor, values, expected) -> None:
    """The data the bound is measured on (1e-41 as float bits: uint16 indices 7136, 0)."""
    source = edited_floats(synthetic / "chain.glb", tmp_path / "in.glb", accessor, values)
    assert_refused(capsys, source, tmp_path / "out.glb", expected)
