"""Draco-compressed primitives: KHR_draco_mesh_compression.

Such a primitive keeps its geometry in one Draco bitstream (the extension's `bufferView`);
its `attributes` and `indices` name accessors that describe the decoded data (count, type,
component type) and hold no data of their own, or only an uncompressed fallback that a
reader of the extension ignores. The bitstream is decoded with Google's Draco decoder (the
DracoPy binding): each attribute by the extension's attribute id, the triangles as the
indices. Draco may reorder and deduplicate vertices, so every attribute and the indices of
a primitive come from the same decoded mesh; attributes the extension does not name, and
morph targets (Draco does not compress them), are read from their accessors as usual.

`decoded_values` gives the one accessor reader the decoded values of an accessor, so every
stage sees plain data; the bitstream is written back as it came (prune.py keeps its
bufferView). `check_primitives` checks the extension objects for the strict reader;
`decode_all` decodes every compressed primitive, refusing bad data with its JSON pointer.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from .layout import COMPONENT_DTYPES, TYPE_COMPONENTS
from .meshopt import view_data
from .problems import AssetError, pointer

if TYPE_CHECKING:
    from .document import Asset

NAME = "KHR_draco_mesh_compression"
CACHE_KEY = "draco"  # Asset.decoded[CACHE_KEY]: {accessor index: values [count, n] as stored}
TRIANGLES = 4


def extension(primitive: Any) -> dict[str, Any] | None:
    """A primitive's Draco extension object, or None."""
    extensions = primitive.get("extensions") if isinstance(primitive, dict) else None
    body = extensions.get(NAME) if isinstance(extensions, dict) else None
    return body if isinstance(body, dict) else None


def compressed_primitives(doc: dict[str, Any]) -> list[tuple[str, dict[str, Any], dict[str, Any]]]:
    """(JSON pointer, primitive, extension object) of every Draco primitive."""
    return [
        (pointer("meshes", i, "primitives", j), primitive, body)
        for i, mesh in enumerate(doc.get("meshes", []))
        for j, primitive in enumerate(mesh.get("primitives", []))
        if (body := extension(primitive)) is not None
    ]


def owned_accessors(doc: dict[str, Any]) -> set[int]:
    """The accessors whose data a Draco bitstream holds (its attributes and indices)."""
    owned = set()
    for _, primitive, body in compressed_primitives(doc):
        owned |= {primitive["attributes"][n] for n in body.get("attributes", {})}
        owned |= {primitive["indices"]} if "indices" in primitive else set()
    return owned


def check_primitives(check: Any) -> None:
    """The Draco extension objects of every primitive, for the strict reader (`check`: its
    `_Check`, whose methods raise AssetError)."""
    accessors = check.items("accessors")
    for at, primitive, _ in compressed_primitives(check.doc):
        where = f"{at}/extensions/{NAME}"
        body = check.obj(primitive["extensions"], NAME, f"{at}/extensions")
        check.index(body, "bufferView", where, "bufferViews", required=True)
        attributes = check.obj(body, "attributes", where, required=True)
        for name in attributes:
            check.integer(attributes, name, f"{where}/attributes")
            if name not in primitive["attributes"]:
                check.fail(f"{where}/attributes/{name}", "is not an attribute of the primitive")
        if primitive.get("mode", TRIANGLES) != TRIANGLES:
            check.fail(f"{at}/mode", "only TRIANGLES Draco primitives are read")
        if "indices" not in primitive:
            check.fail(at, "a Draco primitive needs an indices accessor for its triangles")
        for index in [primitive["attributes"][n] for n in attributes] + [primitive["indices"]]:
            if "sparse" in accessors[index]:
                check.fail(pointer("accessors", index), "is Draco data and cannot be sparse")


def _stored(asset: Asset, index: int, values: np.ndarray, where: str) -> np.ndarray:
    """Decoded values [count, n] in the storage type of accessor `index` (refused when they
    do not fit it)."""
    accessor = asset.gltf["accessors"][index]
    dtype = COMPONENT_DTYPES[accessor["componentType"]]
    shape = (accessor["count"], TYPE_COMPONENTS[accessor["type"]])
    values = np.asarray(values)
    values = values.reshape(-1, 1) if values.ndim == 1 else values
    if values.shape != shape:
        problem = f"decodes to {values.shape[0]} × {values.shape[1]} values, accessor {index}"
        raise AssetError(asset.path, f"{problem} says {shape[0]} × {shape[1]}", where)
    floats_for_integers = dtype.kind != "f" and values.dtype.kind == "f"
    if floats_for_integers and np.isfinite(values).all() and (values == np.round(values)).all():
        floats_for_integers = False  # DracoPy gives int16 / int8 attributes as such floats
    if floats_for_integers or (dtype.kind == "f" and values.dtype.kind != "f"):
        problem = f"decodes to {values.dtype} values, accessor {index} stores {dtype}"
        raise AssetError(asset.path, problem, where)
    if dtype.kind != "f" and values.size:
        info = np.iinfo(dtype)
        if values.min() < info.min or values.max() > info.max:
            problem = f"decodes to values outside accessor {index}'s {dtype} range"
            raise AssetError(asset.path, problem, where)
    return values.astype(dtype)


def _bitstream(asset: Asset, view_index: int) -> bytes:
    decoded = view_data(asset, view_index)  # a Draco bitstream may itself be meshopt data
    if decoded is not None:
        return decoded
    view = asset.gltf["bufferViews"][view_index]
    start = view.get("byteOffset", 0)
    return bytes(asset.buffers[view["buffer"]][start : start + view["byteLength"]])


def _decode_primitive(
    asset: Asset, at: str, primitive: dict[str, Any], body: dict[str, Any]
) -> dict[int, np.ndarray]:
    """{accessor index: stored values} of one Draco primitive."""
    import DracoPy  # Draco's decoder, loaded only for compressed files

    where = f"{at}/extensions/{NAME}"
    try:
        mesh = DracoPy.decode(_bitstream(asset, body["bufferView"]))
    except Exception as exc:  # the binding's own exception types, ValueError, RuntimeError
        raise AssetError(asset.path, f"cannot be decoded ({exc})", where) from exc
    if not isinstance(mesh, DracoPy.DracoMesh):
        raise AssetError(asset.path, "holds a point cloud, not a triangle mesh", where)
    values = {}
    for name, unique_id in body["attributes"].items():
        attribute = mesh.get_attribute_by_unique_id(unique_id)
        if attribute is None:
            problem = f"attribute id {unique_id} is not in the Draco data"
            raise AssetError(asset.path, problem, f"{where}/attributes/{name}")
        index = primitive["attributes"][name]
        values[index] = _stored(asset, index, attribute["data"], f"{where}/attributes/{name}")
    values[primitive["indices"]] = _stored(
        asset, primitive["indices"], np.asarray(mesh.faces).reshape(-1), f"{at}/indices"
    )
    return values


def _decode_every(asset: Asset) -> dict[int, np.ndarray]:
    decoded: dict[int, np.ndarray] = {}
    for at, primitive, body in compressed_primitives(asset.gltf):
        for index, values in _decode_primitive(asset, at, primitive, body).items():
            if index in decoded and not np.array_equal(decoded[index], values):
                problem = "is decoded by two Draco primitives, with different values"
                raise AssetError(asset.path, problem, pointer("accessors", index))
            decoded[index] = values
            values.setflags(write=False)
    return decoded


def decoded_values(asset: Asset, index: int) -> np.ndarray | None:
    """The decoded values [count, n] (storage type, read-only) of accessor `index` when a
    Draco primitive holds its data, else None. Every Draco primitive is decoded once."""
    cache = asset.decoded.get(CACHE_KEY)
    if cache is None:
        cache = asset.decoded[CACHE_KEY] = _decode_every(asset)
    return cache.get(index)


def decode_all(asset: Asset) -> None:
    """Decode every Draco primitive (AssetError with its pointer when one cannot)."""
    decoded_values(asset, -1)
