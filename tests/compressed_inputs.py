"""Compressed inputs for the tests: made by the tools people use (gltfpack -c, gltf-transform
draco: tests/js/node_modules), or encoded here with meshoptimizer's own encoder (the meshopt
binding), and what of them must survive a run byte for byte."""

from __future__ import annotations

import base64
import json
import subprocess
from pathlib import Path
from typing import Any

import meshopt
import numpy as np
import pytest
from conftest import JS_DIR
from reference import load_document
from strict_cases import glb_parts, write_glb

EXT, KHR = "EXT_meshopt_compression", "KHR_meshopt_compression"
DRACO = "KHR_draco_mesh_compression"
DATA_URI = "data:application/octet-stream;base64,"
TOOLS = {
    "meshopt": ("gltfpack", "-i", "{src}", "-o", "{out}", "-c", "-noq"),
    "packed": ("gltfpack", "-i", "{src}", "-o", "{out}", "-noq"),  # the same, uncompressed
    "draco": ("gltf-transform", "draco", "{src}", "{out}"),
}


def document(path: Path) -> dict:
    """The JSON document of a .glb or .gltf file."""
    return load_document(path)[0]


def compressed_views(doc: dict) -> dict[int, dict]:
    """The EXT_meshopt_compression objects of a document's bufferViews, by view index."""
    views = enumerate(doc.get("bufferViews", []))
    return {i: v["extensions"][EXT] for i, v in views if EXT in v.get("extensions", {})}


def made_with(kind: str, source: Path, out: Path) -> Path:
    """`source` made into `out` by the tool of `kind` (TOOLS)."""
    tool, *args = TOOLS[kind]
    binary = JS_DIR / "node_modules" / ".bin" / tool
    if not binary.exists():
        pytest.fail(f"{tool} is not installed: run `make test` (tests/js/package.json)")
    argv = [str(binary), *(a.format(src=source, out=out) for a in args)]
    done = subprocess.run(argv, capture_output=True, text=True)
    assert done.returncode == 0 and out.exists(), done.stderr[-2000:]
    return out


def _views_of_indices(doc: dict[str, Any]) -> set[int]:
    """bufferViews that hold primitive indices."""
    accessors = doc.get("accessors", [])
    return {
        accessors[p["indices"]]["bufferView"]
        for mesh in doc.get("meshes", [])
        for p in mesh["primitives"]
        if "indices" in p and "bufferView" in accessors[p["indices"]]
    }


def meshopt_encoded(
    source: Path, out: Path, name: str = EXT, version: int = 0, fallback: bool = False
) -> Path:
    """The GLB `source` with every bufferView it can hold compressed by meshoptimizer,
    losslessly (no filter): index data in INDICES mode, other data whose length is a
    multiple of 4 in ATTRIBUTES mode (the view's byteStride, or 4); the decoded layout in a
    fallback buffer without data, as gltfpack writes it, or with `fallback` in a .gltf
    whose fallback buffer holds the uncompressed data (both buffers as data URIs)."""
    doc, binary = glb_parts(source)
    data, indices = bytearray(binary), _views_of_indices(doc)
    for index, view in enumerate(doc["bufferViews"]):
        start, length = view.get("byteOffset", 0), view["byteLength"]
        chunk = np.frombuffer(binary, np.uint8, length, start)
        if index in indices:
            kind = next(a for a in doc["accessors"] if a.get("bufferView") == index)
            size = 2 if kind["componentType"] == 5123 else 4
            values = chunk.view(np.uint16 if size == 2 else np.uint32)
            encoded, mode = meshopt.encode_index_sequence(values), "INDICES"
        elif length % 4 == 0:
            size = view.get("byteStride", 4)
            encoded = meshopt.encode_vertex_buffer_level(chunk.reshape(-1, size), 2, version)
            mode = "ATTRIBUTES"
        else:
            continue
        data += b"\0" * (-len(data) % 4)
        ext = {"buffer": 0, "byteOffset": len(data), "byteLength": len(encoded)}
        ext |= {"byteStride": size, "mode": mode, "count": length // size}
        data += encoded
        view["buffer"] = 1
        view.setdefault("extensions", {})[name] = ext
    tagged = {"byteLength": len(binary), "extensions": {name: {"fallback": True}}}
    doc["buffers"] = [{"byteLength": len(data)}, tagged]
    for key in ("extensionsUsed", "extensionsRequired")[: 1 if fallback else 2]:
        doc[key] = [*doc.get(key, []), name]
    if not fallback:
        return write_glb(out, doc, bytes(data))
    for buffer, content in zip(doc["buffers"], (bytes(data), binary), strict=True):
        buffer["uri"] = DATA_URI + base64.b64encode(content).decode()
    out.write_text(json.dumps(doc))
    return out


def compressed_bytes(path: Path) -> dict[str, list[bytes]]:
    """The compressed data of a GLB: each meshopt bufferView's bytes that meshes use
    ('meshopt'), each Draco primitive's bitstream with its attribute ids ('draco')."""
    doc, binary = glb_parts(path)
    mesh_accessors = {
        index
        for mesh in doc.get("meshes", [])
        for p in mesh["primitives"]
        for holder in [p["attributes"], *p.get("targets", []), {"i": p.get("indices")}]
        for index in holder.values()
        if index is not None
    }
    mesh_views = {doc["accessors"][i].get("bufferView") for i in mesh_accessors}
    found: dict[str, list[bytes]] = {"meshopt": [], "draco": []}
    for index, view in enumerate(doc["bufferViews"]):
        ext = view.get("extensions", {}).get(EXT) or view.get("extensions", {}).get(KHR)
        if ext and index in mesh_views:
            start = ext.get("byteOffset", 0)
            where = ("buffer", "byteOffset")  # renumbered by the repack
            layout = repr(sorted((k, v) for k, v in ext.items() if k not in where))
            found["meshopt"].append(layout.encode() + binary[start : start + ext["byteLength"]])
    for mesh in doc.get("meshes", []):
        for p in mesh["primitives"]:
            draco = p.get("extensions", {}).get(DRACO)
            if draco:
                view = doc["bufferViews"][draco["bufferView"]]
                start = view.get("byteOffset", 0)
                ids = repr(sorted(draco["attributes"].items())).encode()
                found["draco"].append(ids + binary[start : start + view["byteLength"]])
    return found


# Real assets culled in the default (bounded) mode, each in a second; the four largest
# (Knight, Adventurer, InfiniteSkinnedTentacle, RobotExpressive: 3 to 20 s each) with
# --keep 0.5, which searches no frames (the suite's time: docs/contributing.md).
BOUNDED = {
    "CesiumMan.glb", "Fox.glb", "RiggedSimple.glb", "SimpleSkin.gltf",
    "gltf_simple_skin_step.gltf", "gltf_spider_animated.gltf", "bird-animations.glb",
    "quad-creature-animations.glb",
}  # fmt: skip


def model_size(path: Path) -> float:
    """The model size the tool takes (its rest bounding-box diagonal) of a file."""
    from gltf_framecull.anim.pose import world_matrices
    from gltf_framecull.anim.stack import rest_transforms
    from gltf_framecull.gltf.document import read_asset
    from gltf_framecull.gltf.scene import node_parents
    from gltf_framecull.measure.probes import model_size as size

    asset = read_asset(path)
    rest = world_matrices(asset, rest_transforms(asset.gltf), node_parents(asset))[0]
    return size(asset, rest)


def maker(tmp_path_factory: pytest.TempPathFactory):
    """`made(kind, source)`: `source` made into a `kind` input (TOOLS), each once."""
    folder, cache = tmp_path_factory.mktemp("compressed"), {}

    def make(kind: str, source: Path) -> Path:
        if (kind, source) not in cache:
            out = folder / f"{source.stem}.{kind}.glb"
            cache[kind, source] = made_with(kind, source, out)
        return cache[kind, source]

    return make


def check_compressed_asset(kind: str, source: Path, out: Path, made) -> None:
    """A real asset made into a `kind` input: read, measured with the model size of the
    uncompressed file (the original; for gltfpack, its own output without -c), culled
    (within the bound, by the reference's own decoding, where BOUNDED), its compressed mesh
    data written back byte for byte, and no validator error the input did not have."""
    from conftest import assert_valid_output
    from reference import vertex_error

    from gltf_framecull import cull

    compressed = made(kind, source)
    plain = made("packed", source) if kind == "meshopt" else source
    bounded = source.name in BOUNDED
    report = cull(compressed, out, **({} if bounded else {"keep": 0.5}))
    # meshopt (-noq): lossless; Draco quantizes positions to 14 bits of the largest extent
    tolerance = 1e-9 if kind == "meshopt" else 1e-3
    assert report.model_size == pytest.approx(model_size(plain), rel=tolerance)
    culled = [a for a in report.animations if a.status == "culled"]
    assert culled and sum(a.keys_after for a in culled) <= sum(a.keys_before for a in culled)
    if bounded:
        assert report.max_vertex_error <= report.error_bound
        worst = max(culled, key=lambda a: a.max_vertex_error)
        assert vertex_error(compressed, out, worst.index) <= report.error_bound
    before, after = compressed_bytes(compressed)[kind], compressed_bytes(out)[kind]
    assert before and sorted(after) == sorted(before)
    assert_valid_output(compressed, out)
