"""Writing bufferViews compressed with EXT_meshopt_compression (`--compress meshopt`), or
with KHR_meshopt_compression (`--compress meshopt-khr`, or an input that uses it), whose
ATTRIBUTES data is written in version 1 of meshoptimizer's vertex codec (EXT_ knows only
version 0; version 1 packs the same animation keys 10-15% smaller on most files).

The compression is lossless: every bufferView decodes to the bytes it would hold
uncompressed. `encode_view` chooses a view's mode from what uses it:

- index data (primitive indices, sparse indices) of 2- or 4-byte components: TRIANGLES for
  triangle lists, when meshoptimizer's triangle codec gives the indices back unchanged (it
  may rotate a triangle's corners when the triangles are not in the order it expects),
  INDICES otherwise; whichever exact one is smaller;
- anything else that accessors use (vertex attributes, morph targets, skins, animation keys):
  ATTRIBUTES, with the view's byteStride, or for a packed view the largest stride that
  divides every accessor's element size and offset, when it is a multiple of 4 up to 256;
  the view's byteLength is padded to a whole number of elements, as the extension requires;
- nothing else: images, Draco bitstreams, views nothing known uses, odd strides, and views
  that compressed data (with its extension object in the JSON) would not make smaller.

Animation keys are first regrouped (`regroup_animation`): every accessor of animation
samplers whose element size is a multiple of 4 moves to one packed bufferView per element
size, so that each is compressed with its own stride; the outputs that `Compression.filters`
names go through a meshopt filter (filters.py), one view per element size and filter (each
element carries its bits), compressed right there.

`prune.repack` lays the result out: the compressed bytes in the one buffer, and the decoded
layout either in a fallback buffer without data (`fallback: true`, the extension required,
as gltfpack -c writes it) or, with `fallback`, as uncompressed data in the one buffer too
(the extension used, not required: readers without a meshopt decoder read that).
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..options import Options
from . import meshopt
from .filters import filter_plan, filtered
from .layout import COMPONENT_DTYPES, element_size

EXT, KHR = meshopt.EXT, meshopt.KHR
CODEC_VERSION = {EXT: 0, KHR: 1}  # EXT_meshopt_compression knows version 0 of ATTRIBUTES
TRIANGLE_LISTS = 4  # primitive mode
INDEX, VERTEX, ANIMATION, DATA = "index", "vertex", "animation", "data"
VIEW_COST = 60  # JSON bytes of a bufferView object: a group of keys must save more
EXTENSION_COST = 80  # JSON bytes of a fallback buffer and the lists, besides 3 × the name


@dataclass(frozen=True)
class Compression:
    """How to compress an output: `name` the extension of newly compressed views;
    `animation_only`: compress only views that animation samplers alone use; `fallback`:
    keep every compressed view's uncompressed data (the extension not required); `filters`:
    animation index → (QUATERNION level, EXPONENTIAL bits) of its outputs, and `arms` the
    per-node lever arms [N] that set each rotation output's bits from its level
    (filters.filter_plan)."""

    name: str
    animation_only: bool
    fallback: bool
    filters: dict[int, tuple[float, int]] = field(default_factory=dict)
    arms: np.ndarray | None = field(default=None, compare=False)


def animation_accessors(doc: dict[str, Any]) -> set[int]:
    """The accessors animation samplers use (inputs and outputs)."""
    return {
        sampler[key]
        for animation in doc.get("animations", [])
        for sampler in animation.get("samplers", [])
        for key in ("input", "output")
        if isinstance(sampler.get(key), int)
    }


def compressed_animation(doc: dict[str, Any]) -> list[str]:
    """The meshopt extensions of the bufferViews holding animation keys (sorted)."""
    accessors, views = doc.get("accessors", []), doc.get("bufferViews", [])
    names = set()
    for index in animation_accessors(doc):
        view = accessors[index].get("bufferView") if index < len(accessors) else None
        found = meshopt.extension(views[view]) if isinstance(view, int) else None
        if found is not None:
            names.add(found[0])
    return sorted(names)


def compression_for(doc: dict[str, Any], options: Options) -> Compression | None:
    """The compression of an output of input `doc`: everything with `compress="meshopt"`
    (KHR_meshopt_compression when the input uses it and not EXT_, else EXT_) or
    `"meshopt-khr"` (KHR_); otherwise the animation keys when the input's were compressed
    (with the input's extension, and its fallback data when it did not require the
    extension); else None."""
    used = doc.get("extensionsUsed", [])
    if options.compress in ("meshopt", "meshopt-khr"):
        khr = options.compress == "meshopt-khr" or (KHR in used and EXT not in used)
        name = KHR if khr else EXT
        return Compression(name, animation_only=False, fallback=options.compress_fallback)
    names = compressed_animation(doc)
    if not names:
        return None
    name = EXT if EXT in names else KHR
    optional = name not in doc.get("extensionsRequired", [])
    return Compression(name, animation_only=True, fallback=options.compress_fallback or optional)


def view_uses(doc: dict[str, Any]) -> dict[int, list[tuple[str, dict[str, Any], int]]]:
    """For each bufferView, how accessors use it: (role, accessor, primitive mode), the role
    INDEX, VERTEX, ANIMATION or DATA (skins, sparse values, anything else)."""
    accessors = doc.get("accessors", [])
    roles: dict[int, tuple[str, int]] = {}
    for mesh in doc.get("meshes", []):
        for primitive in mesh.get("primitives", []):
            for holder in [primitive.get("attributes", {}), *primitive.get("targets", [])]:
                roles.update({i: (VERTEX, 0) for i in holder.values()})
            if "indices" in primitive:
                roles[primitive["indices"]] = (INDEX, primitive.get("mode", TRIANGLE_LISTS))
    for node in doc.get("nodes", []):
        instancing = node.get("extensions", {}).get("EXT_mesh_gpu_instancing", {})
        roles.update({i: (VERTEX, 0) for i in instancing.get("attributes", {}).values()})
    roles.update({i: (ANIMATION, 0) for i in animation_accessors(doc)})
    uses: dict[int, list[tuple[str, dict[str, Any], int]]] = defaultdict(list)
    for index, accessor in enumerate(accessors):
        role, mode = roles.get(index, (DATA, 0))
        if "bufferView" in accessor:
            uses[accessor["bufferView"]].append((role, accessor, mode))
        sparse = accessor.get("sparse")
        if sparse:
            indices = {"componentType": sparse["indices"]["componentType"], "type": "SCALAR"}
            indices["byteOffset"] = sparse["indices"].get("byteOffset", 0)
            uses[sparse["indices"]["bufferView"]].append((INDEX, indices, 0))
            values = {**accessor, "byteOffset": sparse["values"].get("byteOffset", 0)}
            uses[sparse["values"]["bufferView"]].append((DATA, values, 0))
    for image in doc.get("images", []):
        if "bufferView" in image:
            uses[image["bufferView"]].append(("image", {}, 0))
    return uses


def regroup_animation(doc: dict[str, Any], buffers: list[bytes], compression: Compression) -> None:
    """Move the keys of animation accessors out of uncompressed, packed bufferViews that
    only animation samplers use, into one new packed bufferView per element size that is a
    multiple of 4 (up to 256) and filter, and one for the other sizes (each accessor 4-byte
    aligned), in a new buffer appended to `buffers` (the old views, no longer used, are
    pruned by the repack). A filtered group is compressed here, its compressed bytes in one
    more buffer; a group that compression would not make smaller is not filtered, and not
    given a view of its own. Mutates `doc` and `buffers`."""
    views, uses = doc.get("bufferViews", []), view_uses(doc)
    movable = [
        index
        for index, found in sorted(uses.items())
        if all(role == ANIMATION and "sparse" not in a for role, a, _ in found)
        and meshopt.extension(views[index]) is None
        and "byteStride" not in views[index]
    ]
    entries = []  # [accessor, group key, stored bytes]: key 0 for sizes not to be compressed
    for accessor in (a for i in movable for _, a, _ in uses[i]):
        size = element_size(accessor)
        view = views[accessor["bufferView"]]
        start = view.get("byteOffset", 0) + accessor.get("byteOffset", 0)
        data = buffers[view["buffer"]][start : start + size * accessor["count"]]
        entries.append([accessor, size if size % 4 == 0 and size <= 256 else 0, data])
    plan = filter_plan(doc, compression.filters, compression.arms)
    inputs = _filter_groups(entries, plan, compression.name)
    groups: dict[Any, bytearray] = {}
    placed: dict[Any, list[dict[str, Any]]] = defaultdict(list)
    for accessor, key, data in entries:
        group = groups.setdefault(key, bytearray())
        group += bytes(-len(group) % 4)
        accessor["byteOffset"] = len(group)
        group += data
        placed[key].append(accessor)
    for key in [k for k in groups if isinstance(k, int) and k]:
        if _saving(compression, key, groups[key]) <= VIEW_COST:
            _merge_group(groups, placed, key)
    _append_groups(doc, buffers, compression.name, groups, placed, inputs)


def _filter_groups(entries: list[list[Any]], plan: dict[int, Any], name: str) -> dict:
    """Filter the `entries` that `plan` names (filters.filter_plan): their key becomes
    (size, filter) and their bytes the decoded ones, for every such group that
    compresses to fewer bytes than it holds (JSON counted). Returns each filtered group's
    filter input."""
    batches: dict[tuple[int, str, int], list[list[Any]]] = defaultdict(list)
    for entry in entries:
        accessor, size, _ = entry
        if size and id(accessor) in plan:
            batches[(size, *plan[id(accessor)])].append(entry)
    sides: dict[int, tuple[bytes, bytes]] = {}  # id(entry) → (filter input, decoded bytes)
    for (size, kind, bits), members in batches.items():  # one filter call per batch
        raw, values = filtered(b"".join(e[2] for e in members), size, kind, bits)
        start = 0
        for entry in members:
            end = start + len(entry[2])
            sides[id(entry)] = raw[start:end], values[start:end]
            start = end
    inputs: dict[Any, bytearray] = defaultdict(bytearray)
    decoded: dict[Any, list[tuple[list[Any], bytes]]] = defaultdict(list)
    for entry in (e for e in entries if id(e) in sides):  # in the order they are placed
        key = (entry[1], plan[id(entry[0])][0])  # one view per filter: each element its bits
        inputs[key] += sides[id(entry)][0]
        decoded[key].append((entry, sides[id(entry)][1]))
    for key, members in decoded.items():
        payload = _attributes(bytes(inputs[key]), key[0], name)
        if len(payload) + VIEW_COST + 2 * _cost(name, {}) >= len(inputs[key]):
            del inputs[key]
            continue
        for entry, values in members:
            entry[1], entry[2] = key, values
    return inputs


def _append_groups(
    doc: dict[str, Any], buffers: list[bytes], name: str, groups: dict, placed: dict, inputs: dict
) -> None:
    """One packed bufferView per group, in a new buffer; a filtered group's view compressed
    (ATTRIBUTES with its filter), its compressed bytes in another new buffer."""
    views, buffer, merged, packed = (
        doc.setdefault("bufferViews", []),
        len(buffers),
        bytearray(),
        bytearray(),
    )
    for key, data in groups.items():
        for accessor in placed[key]:
            accessor["bufferView"] = len(views)
            if not accessor["byteOffset"]:
                del accessor["byteOffset"]
        view = {"buffer": buffer, "byteOffset": len(merged), "byteLength": len(data)}
        if key in inputs:
            payload = _attributes(bytes(inputs[key]), key[0], name)
            body = {"buffer": buffer + 1, "byteOffset": len(packed), "byteLength": len(payload),
                    "byteStride": key[0], "mode": "ATTRIBUTES", "count": len(data) // key[0],
                    "filter": key[1]}  # fmt: skip
            view["extensions"] = {name: body}
            packed += payload + bytes(-len(payload) % 4)
        views.append(view)
        merged += data + bytes(-len(data) % 4)
    for data in (merged, packed) if packed else (merged,):
        if data:
            doc.setdefault("buffers", []).append({"byteLength": len(data)})
            buffers.append(bytes(data))


def _merge_group(groups: dict[int, bytearray], placed: dict, key: int) -> None:
    """Move group `key`'s accessors to the end of group 0 (4-byte aligned)."""
    target = groups.setdefault(0, bytearray())
    target += bytes(-len(target) % 4)
    for accessor in placed[key]:
        accessor["byteOffset"] = len(target) + accessor.get("byteOffset", 0)
    placed[0] += placed.pop(key)
    target += groups.pop(key)


def _attributes(data: bytes, stride: int, name: str) -> bytes:
    """`data` (whole elements of `stride` bytes) compressed in ATTRIBUTES mode."""
    import meshopt as codec  # meshoptimizer's own encoder, loaded only to compress

    rows = np.frombuffer(data, np.uint8).reshape(-1, stride)
    version = CODEC_VERSION[name]
    return codec.encode_vertex_buffer_level(rows, 3 if version else 2, version)


def _cost(name: str, body: dict[str, Any]) -> int:
    """The JSON bytes a compressed view's extension object adds."""
    return len(json.dumps({"extensions": {name: body}}, separators=(",", ":")))


def _saving(compression: Compression, stride: int, data: bytes) -> int:
    """Bytes saved by compressing `data` as one ATTRIBUTES view of `stride` (JSON counted)."""
    payload = _attributes(data, stride, compression.name)
    body = {"buffer": 0, "byteOffset": len(data), "byteLength": len(payload),
            "byteStride": stride, "mode": "ATTRIBUTES", "count": len(data) // stride}  # fmt: skip
    return len(data) - len(payload) - _cost(compression.name, body)


def _stride(view: dict[str, Any], found: list[tuple[str, dict[str, Any], int]]) -> int:
    """The ATTRIBUTES element size of a view (0: none fits)."""
    stride = view.get("byteStride") or 0
    if not stride:
        for _, accessor, _ in found:
            stride = math.gcd(stride, element_size(accessor), accessor.get("byteOffset", 0))
    return stride if stride % 4 == 0 and 0 < stride <= 256 else 0


def _index_candidates(data: bytes, found: list[tuple[str, dict[str, Any], int]]) -> list:
    """(mode, stride, payload) of every exact index encoding of `data` (may be empty)."""
    types = {a["componentType"] for _, a, _ in found}
    size = COMPONENT_DTYPES[types.pop()].itemsize if len(types) == 1 else 0
    if size not in (2, 4) or len(data) % size:
        return []
    indices = np.frombuffer(data, np.uint16 if size == 2 else np.uint32)
    import meshopt as codec

    encoded = [("INDICES", size, codec.encode_index_sequence(indices))]
    triangles = all(mode == TRIANGLE_LISTS and role == INDEX for role, _, mode in found)
    if triangles and indices.size % 3 == 0:
        payload = codec.encode_index_buffer(indices)
        if np.array_equal(codec.decode_index_buffer(payload, indices.size, size), indices):
            encoded.append(("TRIANGLES", size, payload))
    return encoded


def encode_view(
    view: dict[str, Any],
    data: bytes,
    found: list[tuple[str, dict[str, Any], int]],
    compression: Compression,
) -> tuple[dict[str, Any], bytes, bytes] | None:
    """(extension object, compressed bytes, decoded bytes: `data` padded) for an
    uncompressed bufferView holding `data`, used as `found` says (`view_uses`); None when it
    is to stay uncompressed (see the module docstring). The object's buffer and byteOffset
    are set by the repack."""
    roles = {role for role, _, _ in found}
    if not found or not roles <= {INDEX, VERTEX, ANIMATION, DATA}:
        return None
    if compression.animation_only and roles != {ANIMATION}:
        return None
    if roles == {INDEX}:
        candidates = _index_candidates(data, found)
    else:
        stride = _stride(view, found)
        if not stride:
            return None
        data += bytes(-len(data) % stride)
        candidates = [("ATTRIBUTES", stride, _attributes(data, stride, compression.name))]
    if not candidates:
        return None
    mode, stride, payload = min(candidates, key=lambda c: len(c[2]))
    body = {"buffer": 0, "byteOffset": 0, "byteLength": len(payload), "byteStride": stride,
            "mode": mode, "count": len(data) // stride}  # fmt: skip
    smaller = len(payload) + _cost(compression.name, body) < len(data)
    return (body, payload, data) if smaller else None


def encode_views(
    doc: dict[str, Any], buffers: list[bytes], compression: Compression
) -> dict[int, tuple[dict[str, Any], bytes, bytes]]:
    """`encode_view` of every uncompressed bufferView that compression makes smaller, by
    index; none when all of them together would not save the JSON that the extension
    itself adds (its names and a fallback buffer)."""
    views, uses, encoded = doc.get("bufferViews", []), view_uses(doc), {}
    for index, view in enumerate(views):
        if meshopt.extension(view) is None:
            data = buffers[view["buffer"]][view.get("byteOffset", 0) :][: view["byteLength"]]
            found = encode_view(view, data, uses.get(index, []), compression)
            if found is not None:
                encoded[index] = found
    saved = sum(len(d) - len(p) - _cost(compression.name, b) for b, p, d in encoded.values())
    used = any(meshopt.extension(v) for v in views) or compression.name in doc.get(
        "extensionsUsed", []
    )
    return encoded if used or saved > EXTENSION_COST + len(compression.name) * 3 else {}


def decoded_bytes(body: dict[str, Any], payload: bytes) -> bytes:
    """The bytes a compressed bufferView decodes to (its extension object, its data)."""
    import meshopt as codec

    decoded = codec.decode_gltf_buffer(
        payload, body["count"], body["byteStride"], body["mode"], body.get("filter", "NONE")
    )
    return decoded.tobytes()


def list_extensions(doc: dict[str, Any], fallback_data: bool) -> None:
    """Every meshopt extension the bufferViews use in `extensionsUsed`, and in
    `extensionsRequired` unless the fallback buffers hold data (`fallback_data`): then
    readers without a meshopt decoder read that."""
    used = {found[0] for found in map(meshopt.extension, doc.get("bufferViews", [])) if found}
    required = set() if fallback_data else used
    for key, names in (("extensionsUsed", used), ("extensionsRequired", required)):
        kept = [n for n in doc.get(key, []) if n not in meshopt.NAMES or n in names]
        doc[key] = kept + sorted(names - set(kept))
        if not doc[key]:
            del doc[key]
