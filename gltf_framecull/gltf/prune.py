"""Prune what the rewrite left unused and repack every buffer into one.

Accessors no longer referenced are removed, then bufferViews no longer referenced, and the
bytes of the surviving bufferViews are copied into a single buffer (each view keeps its
offset modulo 4, so every accessor stays aligned as it was). All indices are remapped.

References are looked up in the core schema and in the extensions known to hold accessor or
bufferView indices (KHR_draco_mesh_compression, EXT_mesh_gpu_instancing). An extension we
do not know may hold indices we cannot see: if any such extension object in the document
holds an integer, nothing is removed or renumbered and the new data is only appended.

Compressed data is copied as it came: a Draco bitstream is an ordinary bufferView; a
meshopt bufferView's compressed bytes go into the one buffer too (its extension's `buffer`
and `byteOffset` renumbered), and its decoded layout either stays in that buffer, when the
input had uncompressed fallback data, or is laid out in a fallback buffer without data
(`fallback: true`, no uri), as gltfpack writes it. With a `Compression` (compress.py), the
views it covers are compressed here too, and the decoded layout of every compressed view
goes in a fallback buffer: without data (the extension required) or, with its `fallback`,
holding the uncompressed data (the extension only used). A compression extension that
nothing uses any more (every Draco primitive decimated, every compressed bufferView
pruned) leaves `extensionsUsed` and `extensionsRequired`.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from . import compress, draco, meshopt
from .accessors import stored_parts
from .compress import Compression
from .strict import COMPRESSED, KEEPABLE_EXTENSIONS

# Draco's attribute ids are not indices; meshopt's buffer index is renumbered here
EXTENSIONS_WITHOUT_HIDDEN_REFERENCES = KEEPABLE_EXTENSIONS | set(COMPRESSED)

Slot = tuple[dict[str, Any], str]


def _holds_integer(value: Any) -> bool:
    if isinstance(value, dict):
        return any(_holds_integer(v) for v in value.values())
    if isinstance(value, list):
        return any(_holds_integer(v) for v in value)
    return isinstance(value, int) and not isinstance(value, bool)


_CONTAINERS = (dict, list)  # a tuple: `dict | list` would be built again at every test


def _extension_objects(value: Any) -> Iterator[tuple[str, Any]]:
    """Every (extension name, extension object) anywhere in the document (in no particular
    order; one walk with a stack). Scalars are skipped, and so is every array whose first
    item is not an object or an array: glTF's arrays hold one kind of item, so that one
    holds data (numbers, strings, indices), and an object further in it would be no glTF
    object (Knight, 8,839 accessors: 46 → 24 ms)."""
    stack = [value]
    while stack:
        item = stack.pop()
        if isinstance(item, dict):
            extensions = item.get("extensions")
            if isinstance(extensions, dict):
                yield from extensions.items()
            stack += [v for v in item.values() if isinstance(v, _CONTAINERS)]
        elif item and isinstance(item[0], _CONTAINERS):
            stack += [v for v in item if isinstance(v, _CONTAINERS)]


def hidden_reference_extensions(doc: dict[str, Any]) -> list[str]:
    """Unknown extensions whose objects hold integers, possibly indices (empty: safe to prune)."""
    names = {
        name
        for name, body in _extension_objects(doc)
        if name not in EXTENSIONS_WITHOUT_HIDDEN_REFERENCES
        and not name.startswith("KHR_materials_")
        and _holds_integer(body)
    }
    return sorted(names)


def accessor_slots(doc: dict[str, Any]) -> Iterator[Slot]:
    """Every (holder, key) whose value is an accessor index."""
    for mesh in doc.get("meshes", []):
        for primitive in mesh.get("primitives", []):
            attributes = primitive.get("attributes", {})
            yield from ((attributes, name) for name in attributes)
            if "indices" in primitive:
                yield primitive, "indices"
            for target in primitive.get("targets", []):
                yield from ((target, name) for name in target)
    for skin in doc.get("skins", []):
        if "inverseBindMatrices" in skin:
            yield skin, "inverseBindMatrices"
    for animation in doc.get("animations", []):
        for sampler in animation.get("samplers", []):
            yield sampler, "input"
            yield sampler, "output"
    for node in doc.get("nodes", []):
        instancing = node.get("extensions", {}).get("EXT_mesh_gpu_instancing", {})
        attributes = instancing.get("attributes", {})
        yield from ((attributes, name) for name in attributes)


def buffer_view_slots(doc: dict[str, Any]) -> Iterator[Slot]:
    """Every (holder, key) whose value is a bufferView index."""
    for accessor in doc.get("accessors", []):
        if "bufferView" in accessor:
            yield accessor, "bufferView"
        sparse = accessor.get("sparse")
        if sparse:
            yield sparse["indices"], "bufferView"
            yield sparse["values"], "bufferView"
    for image in doc.get("images", []):
        if "bufferView" in image:
            yield image, "bufferView"
    for mesh in doc.get("meshes", []):
        for primitive in mesh.get("primitives", []):
            draco = primitive.get("extensions", {}).get("KHR_draco_mesh_compression", {})
            if "bufferView" in draco:
                yield draco, "bufferView"


def _compact(items: list[Any], slots: list[Slot]) -> list[Any]:
    """Keep the items some slot references, in order, and renumber the slots."""
    used = sorted({holder[key] for holder, key in slots})
    remap = {old: new for new, old in enumerate(used)}
    for holder, key in slots:
        holder[key] = remap[holder[key]]
    return [items[i] for i in used]


def repack(
    doc: dict[str, Any], buffers: list[bytes], compression: Compression | None = None
) -> tuple[list[bytes], list[str]]:
    """Prune unused accessors and bufferViews, merge all buffers into buffer 0, and with
    `compression` compress the bufferViews it covers (compress.py).

    Mutates `doc`; returns the buffers' bytes (buffer 0; then the fallback buffers, empty
    when they hold no data) and warnings.
    """
    warnings: list[str] = []
    hidden = hidden_reference_extensions(doc)
    if hidden:
        warnings.append(
            "old animation data kept in the file: extension(s) "
            f"{', '.join(hidden)} may reference accessors by index, so nothing is renumbered"
        )
    else:
        doc["accessors"] = _compact(doc.get("accessors", []), list(accessor_slots(doc)))
        doc["bufferViews"] = _compact(doc.get("bufferViews", []), list(buffer_view_slots(doc)))
    fallbacks = _Fallbacks(compression is not None and compression.fallback)
    merged = _lay_out(doc, buffers, compression, fallbacks)
    merged += b"\0" * (-len(merged) % 4)
    doc["buffers"] = [_first_buffer(doc, len(merged))] if merged or fallbacks.layouts else []
    for name, (_, length, _) in fallbacks.layouts.items():
        doc["buffers"].append({"byteLength": length, "extensions": {name: {"fallback": True}}})
    if not doc["buffers"]:
        doc.pop("buffers", None)
    _drop_unused_compression(doc)
    if compression is not None:
        compress.list_extensions(doc, fallbacks.with_data)
    datas = [bytes(data) for _, _, data in fallbacks.layouts.values()]
    return ([bytes(merged), *datas] if doc.get("buffers") else []), warnings


class _Fallbacks:
    """The fallback buffers, one per meshopt extension: the decoded layout of compressed
    bufferViews, without data (a reader must decode) or `with_data` (readers without a
    meshopt decoder read that)."""

    def __init__(self, with_data: bool) -> None:
        self.with_data = with_data
        self.layouts: dict[str, list[Any]] = {}  # name → [buffer index, byteLength, data]

    def put(self, name: str, view: dict[str, Any], data: bytes) -> None:
        """Lay compressed `view` out in `name`'s fallback buffer, at its byteOffset modulo
        4, holding `data` when `with_data`."""
        layout = self.layouts.setdefault(name, [1 + len(self.layouts), 0, bytearray()])
        index, end, out = layout
        start = end + (view.get("byteOffset", 0) % 4 - end) % 4
        view["buffer"], view["byteOffset"] = index, start
        if start == 0:
            del view["byteOffset"]
        layout[1] = start + view["byteLength"]
        if self.with_data:
            out += bytes(start - len(out)) + data


def _lay_out(
    doc: dict[str, Any], buffers: list[bytes], compression: Compression | None, fallbacks: Any
) -> bytearray:
    """Every bufferView's bytes in one buffer, returned. A compressed view's compressed
    bytes go in it; its decoded layout too when the input had that data and nothing is
    compressed (`compression` None), else in a fallback buffer (`_Fallbacks`)."""
    merged = bytearray()
    encoded = compress.encode_views(doc, buffers, compression) if compression else {}
    for index, view in enumerate(doc.get("bufferViews", [])):
        data = _slice(view, buffers[view["buffer"]])  # b"": a fallback buffer's layout
        found = meshopt.extension(view)
        if index in encoded:
            body, payload, data = encoded[index]
            view.setdefault("extensions", {})[compression.name] = body
            view["byteLength"], found = len(data), (compression.name, body)
            _put(merged, body, payload)
        elif found is not None:
            _put(merged, found[1], _slice(found[1], buffers[found[1]["buffer"]]))
        if found is None or (compression is None and data):
            _put(merged, view, data)
            continue
        if fallbacks.with_data and not data:  # the input had no data: decode it
            data = compress.decoded_bytes(found[1], _slice(found[1], merged))
        fallbacks.put(found[0], view, data)
    return merged


def _slice(holder: dict[str, Any], source: bytes) -> bytes:
    """The bytes `holder` (a bufferView or a meshopt extension object) names in `source`."""
    offset = holder.get("byteOffset", 0)
    return source[offset : offset + holder["byteLength"]]


def _put(out: bytearray, holder: dict[str, Any], data: bytes) -> None:
    """Append `data` to `out` at `holder`'s byteOffset modulo 4 (a bufferView or a meshopt
    extension object), and point `holder` there in buffer 0."""
    out += b"\0" * ((holder.get("byteOffset", 0) % 4 - len(out)) % 4)
    holder["buffer"], holder["byteOffset"] = 0, len(out)
    out += data
    if holder["byteOffset"] == 0:
        del holder["byteOffset"]


def _first_buffer(doc: dict[str, Any], length: int) -> dict[str, Any]:
    """The merged buffer's object: the first buffer's, without uri or fallback tag."""
    first = dict(doc["buffers"][0]) if doc.get("buffers") else {}
    first.pop("uri", None)
    first["byteLength"] = length
    extensions = {k: v for k, v in first.get("extensions", {}).items() if k not in meshopt.NAMES}
    first.pop("extensions", None)
    if extensions:
        first["extensions"] = extensions
    return first


def _drop_unused_compression(doc: dict[str, Any]) -> None:
    """Compression extensions no primitive or bufferView uses any more leave the lists."""
    used = {meshopt.extension(v)[0] for v in doc.get("bufferViews", []) if meshopt.extension(v)}
    if draco.compressed_primitives(doc):
        used.add(draco.NAME)
    for key in ("extensionsUsed", "extensionsRequired"):
        if key in doc:
            doc[key] = [n for n in doc[key] if n not in COMPRESSED or n in used]
            if not doc[key]:
                del doc[key]


def animation_bytes(doc: dict[str, Any]) -> int:
    """Bytes of accessor data that animation samplers use, as stored: each accessor once;
    a part of one (its elements, its sparse indices or values) in a bufferView compressed
    with EXT_/KHR_meshopt_compression counts as that bufferView's compressed byteLength,
    each such bufferView once however many accessors share it; any other part its decoded
    size (count × element size)."""
    accessors, views = doc.get("accessors", []), doc.get("bufferViews", [])
    used = {
        sampler[key]
        for animation in doc.get("animations", [])
        for sampler in animation.get("samplers", [])
        for key in ("input", "output")
    }
    total, compressed = 0, set()
    for index in sorted(used):
        for view, size in stored_parts(accessors[index]):
            found = meshopt.extension(views[view])
            if found is None:
                total += size
            elif view not in compressed:
                compressed.add(view)
                total += found[1]["byteLength"]
    return total

