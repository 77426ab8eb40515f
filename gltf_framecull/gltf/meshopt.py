"""Compressed bufferViews: EXT_meshopt_compression and KHR_meshopt_compression.

A bufferView with one of these extensions keeps its data compressed in the byte range the
extension names (`buffer`, `byteOffset`, `byteLength`); the bufferView's own `buffer`,
`byteOffset` and `byteLength` describe where the decoded data would lie, in a *fallback*
buffer that may hold no data at all (no uri, not the GLB chunk: `fallback_only`). The data
is decoded with meshoptimizer's own decoder (the `meshopt` binding): modes ATTRIBUTES,
TRIANGLES and INDICES; filters NONE, OCTAHEDRAL, QUATERNION, EXPONENTIAL and, for the KHR
extension, COLOR. `view_data` gives the decoded bytes to the one accessor reader, so every
stage sees plain data; the compressed bytes are written back as they came (prune.py).

`check_views` checks the extension objects' structure for the strict reader; `decode_all`
decodes every compressed bufferView once, refusing bad data with the extension's JSON
pointer (`/bufferViews/3/extensions/EXT_meshopt_compression: ...`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .problems import AssetError, pointer

if TYPE_CHECKING:
    from .document import Asset

EXT, KHR = "EXT_meshopt_compression", "KHR_meshopt_compression"
NAMES = (EXT, KHR)
MODES = ("ATTRIBUTES", "TRIANGLES", "INDICES")
FILTERS = {
    EXT: ("NONE", "OCTAHEDRAL", "QUATERNION", "EXPONENTIAL"),
    KHR: ("NONE", "OCTAHEDRAL", "QUATERNION", "EXPONENTIAL", "COLOR"),
}
# The most decoded bytes one compressed byte can stand for, with a margin of 2: an
# ATTRIBUTES block of 256 elements needs a control byte per 4 bytes of an element (v1), a
# triangle one code byte (≤ 12 index bytes), an index one byte at least (≤ 4 bytes). A
# count that claims more is refused before anything is allocated.
EXPANSION = {"ATTRIBUTES": 2048, "TRIANGLES": 24, "INDICES": 8}
MAX_DECODED = 1 << 30  # decoded bytes of all compressed bufferViews of one document
CACHE_KEY = "meshopt"  # Asset.decoded[CACHE_KEY]: {bufferView index: decoded bytes}


def extension(view: Any) -> tuple[str, dict[str, Any]] | None:
    """(name, object) of a bufferView's meshopt extension, or None."""
    extensions = view.get("extensions") if isinstance(view, dict) else None
    if not isinstance(extensions, dict):
        return None
    for name in NAMES:
        if isinstance(extensions.get(name), dict):
            return name, extensions[name]
    return None


def is_fallback(buffer: dict[str, Any]) -> bool:
    """Whether a buffer is tagged as a meshopt fallback buffer (`fallback: true`)."""
    extensions = buffer.get("extensions")
    if not isinstance(extensions, dict):
        return False
    return any(
        isinstance(extensions.get(name), dict) and extensions[name].get("fallback") is True
        for name in NAMES
    )


def fallback_only(doc: dict[str, Any], index: int) -> bool:
    """Whether buffer `index` is referenced, and only by compressed bufferViews' own
    `buffer` (so it needs no data: every reader decodes the compressed bytes)."""
    views = [v for v in doc.get("bufferViews", []) if v.get("buffer") == index]
    inside = any(
        found is not None and found[1].get("buffer") == index
        for found in map(extension, doc.get("bufferViews", []))
    )
    return bool(views) and not inside and all(extension(v) is not None for v in views)


def _check_rules(check: Any, view: dict[str, Any], body: dict[str, Any], at: str) -> None:
    """The extension's rules on mode, filter, byteStride and count."""
    mode, stride, count = body["mode"], body["byteStride"], body["count"]
    kind = body.get("filter", "NONE")
    if view["byteLength"] != stride * count:
        check.fail(at, f"byteStride {stride} × count {count} is not the bufferView's "
                   f"byteLength {view['byteLength']}")  # fmt: skip
    if mode == "ATTRIBUTES" and (stride % 4 or stride > 256):
        check.fail(f"{at}/byteStride", f"{stride}: ATTRIBUTES need a multiple of 4 up to 256")
    if mode != "ATTRIBUTES" and stride not in (2, 4):
        check.fail(f"{at}/byteStride", f"{stride}: {mode} need 2 or 4")
    if mode == "TRIANGLES" and count % 3:
        check.fail(f"{at}/count", f"{count} is not a multiple of 3 (TRIANGLES)")
    if mode != "ATTRIBUTES" and kind != "NONE":
        check.fail(f"{at}/filter", f"{kind}: {mode} take no filter")
    allowed = {"OCTAHEDRAL": (4, 8), "QUATERNION": (8,), "COLOR": (4, 8)}.get(kind)
    if (allowed and stride not in allowed) or (kind == "EXPONENTIAL" and stride % 4):
        check.fail(f"{at}/byteStride", f"{stride} is not a byteStride of the {kind} filter")
    if stride * count > EXPANSION[mode] * body["byteLength"]:
        check.fail(at, f"{count} elements of {stride} bytes cannot come from "
                   f"{body['byteLength']} compressed bytes")  # fmt: skip


def _check_view(check: Any, index: int, view: dict[str, Any], name: str) -> int:
    """One compressed bufferView's extension object; returns its decoded bytes."""
    at = pointer("bufferViews", index, "extensions", name)
    if len([n for n in NAMES if n in view.get("extensions", {})]) > 1:
        check.fail(pointer("bufferViews", index, "extensions"), f"both {EXT} and {KHR}")
    body = check.obj(view["extensions"], name, at[: -len(name) - 1])
    buffer = check.index(body, "buffer", at, "buffers", required=True)
    offset = check.integer(body, "byteOffset", at) or 0
    length = check.integer(body, "byteLength", at, low=1, required=True)
    check.integer(body, "byteStride", at, low=1, required=True)
    check.integer(body, "count", at, low=1, required=True)
    if "mode" not in body:
        check.fail(at, "'mode' is missing")
    check.string(body, "mode", at, MODES)
    check.string(body, "filter", at, FILTERS[name])
    target = check.items("buffers")[buffer]
    if is_fallback(target):
        check.fail(f"{at}/buffer", f"buffer {buffer} is a fallback buffer, with no data")
    if offset + length > target["byteLength"]:
        check.fail(at, f"bytes {offset}..{offset + length} run past buffer {buffer}'s "
                   f"byteLength {target['byteLength']}")  # fmt: skip
    if name == EXT and view.get("byteStride", body["byteStride"]) != body["byteStride"]:
        check.fail(f"{at}/byteStride", "is not the bufferView's byteStride")
    _check_rules(check, view, body, at)
    return body["byteStride"] * body["count"]


def check_views(check: Any) -> None:
    """The meshopt extension objects of every bufferView, for the strict reader (`check`:
    its `_Check`, whose methods raise AssetError); a bufferView without one may not use a
    buffer tagged as a fallback."""
    buffers, total = check.items("buffers"), 0
    for index, view in enumerate(check.items("bufferViews")):
        names = [n for n in NAMES if n in (view.get("extensions") or {})]
        if not names:
            if is_fallback(buffers[view["buffer"]]):
                problem = f"buffer {view['buffer']} is a meshopt fallback buffer"
                check.fail(pointer("bufferViews", index), f"{problem}; this view is not compressed")
            continue
        total += _check_view(check, index, view, names[0])
        if total > MAX_DECODED:
            check.fail(pointer("bufferViews", index), f"compressed bufferViews decode to more "
                       f"than {MAX_DECODED} bytes")  # fmt: skip


def _decode(asset: Asset, index: int) -> bytes:
    import meshopt  # meshoptimizer's decoder, loaded only for compressed files

    name, body = extension(asset.gltf["bufferViews"][index])
    start = body.get("byteOffset", 0)
    data = asset.buffers[body["buffer"]][start : start + body["byteLength"]]
    if len(data) < body["byteLength"]:
        raise AssetError(asset.path, "the compressed bytes run past their buffer's data",
                         pointer("bufferViews", index, "extensions", name))  # fmt: skip
    try:
        decoded = meshopt.decode_gltf_buffer(
            data, body["count"], body["byteStride"], body["mode"], body.get("filter", "NONE")
        )
    except ValueError as exc:
        where = pointer("bufferViews", index, "extensions", name)
        problem = f"{body['mode']} data cannot be decoded ({exc})"
        raise AssetError(asset.path, problem, where) from exc
    return decoded.tobytes()


def view_data(asset: Asset, index: int) -> bytes | None:
    """The decoded bytes of compressed bufferView `index` (decoded once per asset), or None
    when it is not compressed."""
    views = asset.gltf.get("bufferViews", [])
    if not 0 <= index < len(views) or extension(views[index]) is None:
        return None
    cache = asset.decoded.setdefault(CACHE_KEY, {})
    if index not in cache:
        cache[index] = _decode(asset, index)
    return cache[index]


def decode_all(asset: Asset) -> None:
    """Decode every compressed bufferView (AssetError with its pointer when one cannot)."""
    for index in range(len(asset.gltf.get("bufferViews", []))):
        view_data(asset, index)
