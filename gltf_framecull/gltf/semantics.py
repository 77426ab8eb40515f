"""What the tool assumes of a primitive's and a skin's accessors, checked after the
structure (strict.py): attribute types by semantic, one vertex count per primitive, index
and joint values in range, enough inverse bind matrices. Refused with a JSON pointer."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .draco import owned_accessors
from .layout import element_size
from .problems import AssetError, pointer

FLOAT, UBYTE, USHORT, UINT = 5126, 5121, 5123, 5125
ZEROS = 1 << 27  # bytes the accessors without a bufferView may stand for together (memory)
LAST_ROW_TOLERANCE = 1e-6  # an inverse bind matrix's last row against (0, 0, 0, 1), unitless
# An inverse bind matrix whose 3×3 part has σ_min < SINGULAR_REL · σ_max is singular: float32
# holds about 7 digits, so below that it is singular within its own rounding.
SINGULAR_REL = 1e-6
QUANTIZED = (5120, 5121, 5122, 5123, FLOAT)  # KHR_mesh_quantization
# semantic prefix → (types, component types); None: any component type
SEMANTICS: dict[str, tuple[tuple[str, ...], tuple[int, ...] | None]] = {
    "POSITION": (("VEC3",), QUANTIZED),
    "NORMAL": (("VEC3",), (5120, 5122, FLOAT)),
    "TANGENT": (("VEC4",), (5120, 5122, FLOAT)),
    "JOINTS_": (("VEC4",), (UBYTE, USHORT)),
    "WEIGHTS_": (("VEC4",), (UBYTE, USHORT, FLOAT)),
    "TEXCOORD_": (("VEC2",), QUANTIZED),
    "COLOR_": (("VEC3", "VEC4"), (UBYTE, USHORT, FLOAT)),
}


def _semantic(name: str) -> tuple[tuple[str, ...], tuple[int, ...] | None] | None:
    for prefix, rule in SEMANTICS.items():
        if name == prefix or (prefix.endswith("_") and name.startswith(prefix)):
            return rule
    return None


def _check_attribute(path: Path, accessor: dict[str, Any], name: str, where: str) -> None:
    rule = _semantic(name)
    if rule is None:
        return
    types, kinds = rule
    if accessor["type"] not in types or (kinds and accessor["componentType"] not in kinds):
        raise AssetError(
            path, f"{name} accessor is {accessor['type']} of {accessor['componentType']}", where
        )


def _check_primitive(path: Path, doc: dict[str, Any], primitive: dict[str, Any], at: str) -> None:
    accessors = doc.get("accessors", [])
    counts = set()
    for holder, base in [(primitive["attributes"], f"{at}/attributes")] + [
        (t, f"{at}/targets/{k}") for k, t in enumerate(primitive.get("targets", []))
    ]:
        for name, index in holder.items():
            if holder is primitive["attributes"]:
                _check_attribute(path, accessors[index], name, f"{base}/{name}")
            elif name in ("POSITION", "NORMAL", "TANGENT") and accessors[index]["type"] != "VEC3":
                raise AssetError(path, f"a morph target {name} is not VEC3", f"{base}/{name}")
            counts.add(accessors[index]["count"])
    if len(counts) > 1:
        raise AssetError(path, f"attributes have different counts {sorted(counts)}", at)
    attributes = primitive["attributes"]
    for name in attributes:
        pair = {"JOINTS_": "WEIGHTS_", "WEIGHTS_": "JOINTS_"}.get(name[: name.find("_") + 1])
        if pair and pair + name.split("_", 1)[1] not in attributes:
            problem = f"{name} has no {pair + name.split('_', 1)[1]} beside it"
            raise AssetError(path, problem, f"{at}/attributes")
    if "indices" in primitive:
        indices = accessors[primitive["indices"]]
        if indices["type"] != "SCALAR" or indices["componentType"] not in (UBYTE, USHORT, UINT):
            raise AssetError(path, "indices are not SCALAR unsigned integers", f"{at}/indices")


def check_semantics(path: Path, doc: dict[str, Any]) -> None:
    """Attribute and skin accessors of the types the mesh and skinning code read."""
    accessors = doc.get("accessors", [])
    compressed = owned_accessors(doc)  # their data is Draco's (draco.py), not zeros
    zeros = 0  # bytes all accessors without a bufferView stand for, together
    for i, accessor in enumerate(accessors):
        if "bufferView" not in accessor and i not in compressed:
            zeros += accessor["count"] * element_size(accessor)
            if zeros > ZEROS:
                problem = f"{accessor['count']} elements without data (over {ZEROS} bytes in all)"
                raise AssetError(path, problem, f"/accessors/{i}")
    for i, mesh in enumerate(doc.get("meshes", [])):
        for j, primitive in enumerate(mesh["primitives"]):
            _check_primitive(path, doc, primitive, pointer("meshes", i, "primitives", j))
    for i, skin in enumerate(doc.get("skins", [])):
        first: dict[int, int] = {}
        for k, node in enumerate(skin["joints"]):
            if first.setdefault(node, k) != k:
                problem = f"node {node} is joint {first[node]} already"
                raise AssetError(path, problem, pointer("skins", i, "joints", k))
        if "inverseBindMatrices" not in skin:
            continue
        matrices = accessors[skin["inverseBindMatrices"]]
        if matrices["type"] != "MAT4" or matrices["componentType"] != FLOAT:
            raise AssetError(path, "is not MAT4 float", pointer("skins", i, "inverseBindMatrices"))
        if matrices["count"] < len(skin["joints"]):
            raise AssetError(
                path,
                f"{matrices['count']} matrices for {len(skin['joints'])} joints",
                pointer("skins", i, "inverseBindMatrices"),
            )


def _largest(asset: Any, index: int) -> int:
    from .accessors import read_accessor  # the one accessor reader (it imports document)

    values = read_accessor(asset, index, raw=True)
    return int(values.max()) if values.size else -1


def _finite(asset: Any, index: int, where: str) -> None:
    from .accessors import read_accessor

    if not np.isfinite(read_accessor(asset, index)).all():
        raise AssetError(asset.path, "holds values that are not finite", where)


def _check_finite(asset: Any) -> None:
    """The vertex data the bound is measured on finite: positions (and their morph
    targets), skin weights, inverse bind matrices."""
    gltf = asset.gltf
    for i, mesh in enumerate(gltf.get("meshes", [])):
        for j, primitive in enumerate(mesh["primitives"]):
            at = pointer("meshes", i, "primitives", j)
            holders = [(primitive["attributes"], f"{at}/attributes")]
            targets = primitive.get("targets", [])
            holders += [(t, f"{at}/targets/{k}") for k, t in enumerate(targets)]
            for holder, base in holders:
                for name, index in holder.items():
                    if name == "POSITION" or name.startswith("WEIGHTS_"):
                        _finite(asset, index, f"{base}/{name}")
    for i, skin in enumerate(gltf.get("skins", [])):
        if "inverseBindMatrices" in skin:
            where = pointer("skins", i, "inverseBindMatrices")
            _finite(asset, skin["inverseBindMatrices"], where)
            _check_inverse_binds(asset, skin, where)


def _check_inverse_binds(asset: Any, skin: dict[str, Any], where: str) -> None:
    """The inverse bind matrix of every joint affine (last row 0, 0, 0, 1 within
    LAST_ROW_TOLERANCE) and invertible: its 3×3 part's smallest singular value at least
    SINGULAR_REL × its largest (a condition number, so any uniform scale is fine)."""
    from .accessors import read_inverse_binds

    count = len(skin["joints"])
    rows = read_inverse_binds(asset, skin)
    off = np.abs(rows[:, 3] - (0.0, 0.0, 0.0, 1.0)).max(axis=1) > LAST_ROW_TOLERANCE
    if off.any():
        k = int(np.argmax(off))
        row = ", ".join(f"{v:.9g}" for v in rows[k, 3])
        problem = f"matrix {k} has the last row ({row}), not (0, 0, 0, 1)"
        raise AssetError(asset.path, problem, where)
    try:
        singular = np.linalg.svd(rows[:, :3, :3], compute_uv=False)  # [J, 3], descending
    except np.linalg.LinAlgError:  # no convergence: no matrix to trust
        singular = np.zeros((count, 3))
    with np.errstate(all="ignore"):
        bad = ~(singular[:, 2] >= SINGULAR_REL * singular[:, 0]) | (singular[:, 0] <= 0)
    if bad.any():
        raise AssetError(asset.path, f"matrix {int(np.argmax(bad))} is singular", where)


def check_contents(asset: Any) -> None:
    """What needs the bytes: index values below the primitive's vertex count, joint
    values below the joint count of every skin the mesh is used with, finite vertex data."""
    _check_finite(asset)
    gltf = asset.gltf
    accessors = gltf.get("accessors", [])
    skins = {}
    for node in gltf.get("nodes", []):
        if "mesh" in node and "skin" in node:
            joints = len(gltf["skins"][node["skin"]]["joints"])
            skins[node["mesh"]] = min(joints, skins.get(node["mesh"], joints))
    for i, mesh in enumerate(gltf.get("meshes", [])):
        for j, primitive in enumerate(mesh["primitives"]):
            at = pointer("meshes", i, "primitives", j)
            attributes = primitive["attributes"]
            vertices = accessors[next(iter(attributes.values()))]["count"] if attributes else 0
            if "indices" in primitive and _largest(asset, primitive["indices"]) >= vertices:
                raise AssetError(asset.path, f"an index is not below {vertices}", f"{at}/indices")
            for name in [n for n in attributes if n.startswith("JOINTS_")] if i in skins else []:
                if _largest(asset, attributes[name]) >= skins[i]:
                    problem = f"a joint index is not below the skin's {skins[i]} joints"
                    raise AssetError(asset.path, problem, f"{at}/attributes/{name}")
