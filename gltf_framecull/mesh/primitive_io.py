"""A glTF primitive read for decimation, and the accessors of its simplified form.

Attributes are gathered as stored (every component type, normalized or not): POSITION gets
the new positions in its own component type, the skin's WEIGHTS_n are renormalized to sum 1
in theirs, everything else is copied from the source vertex or, for the attributes a moved
vertex takes from its place on the surface (`INTERPOLATED`), blended there (`unweld.reproject`).
Skin influences are the primitive's `influence_sets` (gltf.primitives), as measurement reads
them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..anim.pose import blend_matrices
from ..gltf.accessors import (
    ARRAY_BUFFER,
    COMPONENT_DTYPES,
    NORMALIZED_DIVISOR,
    UNSIGNED_INT,
    UNSIGNED_SHORT,
    AccessorWriter,
    encode_values,
    is_normalized,
    read_accessor,
)
from ..gltf.document import Asset, AssetError
from ..gltf.primitives import TRIANGLES, influence_sets, read_indices, triangle_list
from ..gltf.problems import pointer

if TYPE_CHECKING:
    from .unweld import Unwelded  # a type only: this module does not load the simplifier

WELD_TOLERANCE_REL = 1e-6  # positions this close (× the primitive's diagonal) are one vertex
WEIGHT_QUANTUM = 1e-4  # skin weights this close are the same influence when welding
# attributes a moved vertex takes from its place on the surface (`reproject`); the others
# (skin, custom "_" attributes, ids) from the vertex it came from
INTERPOLATED = ("NORMAL", "TANGENT", "TEXCOORD_", "COLOR_")


@dataclass(frozen=True, eq=False)
class NewAccessor:
    """Accessor data to write: values [count, components] as stored (storage dtype)."""

    values: np.ndarray
    component_type: int
    normalized: bool = False
    bounds: bool = False  # write min and max
    name: str | None = None

    def write(self, writer: AccessorWriter, target: int = ARRAY_BUFFER) -> int:
        """Append it through `writer` (one bufferView per accessor); returns its index."""
        return writer.add_stored(
            self.values,
            self.component_type,
            self.normalized,
            target=target,
            bounds=self.bounds,
            name=self.name,
        )


@dataclass(frozen=True, eq=False)
class NewPrimitive:
    """The accessors of a simplified primitive, by attribute name; targets as in glTF."""

    attributes: dict[str, NewAccessor]
    indices: NewAccessor
    targets: list[dict[str, NewAccessor]]


@dataclass(frozen=True, eq=False)
class Stored:
    """A primitive's accessors, read: raw [V, C] as stored and decoded float [V, C]."""

    accessor: dict[str, Any]
    raw: np.ndarray
    decoded: np.ndarray


def read_stored(asset: Asset, index: int, count: int) -> Stored:
    stored = Stored(
        asset.gltf["accessors"][index],
        read_accessor(asset, index, raw=True),
        read_accessor(asset, index),
    )
    if stored.raw.shape[0] != count:
        problem = f"has {stored.raw.shape[0]} elements, not the {count} of its primitive"
        raise AssetError(asset.path, problem, pointer("accessors", index))
    return stored


def _influence_key(attributes: dict[str, Stored]) -> np.ndarray:
    """Skin influences (`influence_sets`) as sorted codes [V, K]: joint and weight (to
    WEIGHT_QUANTUM), zero for a zero weight, so vertices with the same influences in another
    order agree."""
    pairs = influence_sets(attributes)
    count = next(iter(attributes.values())).raw.shape[0]
    if not pairs:
        return np.zeros((count, 0), np.int64)
    joints = np.concatenate([attributes[j].raw.astype(np.int64) for j, _ in pairs], axis=1)
    weights = np.concatenate([attributes[w].decoded for _, w in pairs], axis=1)
    quanta = np.round(weights / WEIGHT_QUANTUM).astype(np.int64)
    return np.sort(np.where(quanta > 0, (joints << 20) | quanta, 0), axis=1)


def _is_skin(name: str) -> bool:
    """JOINTS_n and WEIGHTS_n (of the skin or not): no wedge attribute."""
    return name.startswith(("JOINTS_", "WEIGHTS_"))


def _weights(sets: list[Stored], rows: np.ndarray) -> list[np.ndarray]:
    """The weights of `rows` over the skin's WEIGHTS_n sets, renormalized to sum 1 and encoded as
    each set stores them. Normalized integers are rounded by largest remainder, so their
    integer sum is exactly the type's maximum."""
    widths = [s.raw.shape[1] for s in sets]
    weights = np.concatenate([s.decoded[rows] for s in sets], axis=1)
    total = weights.sum(axis=1, keepdims=True)
    weights = np.where(total > 0, weights / np.where(total > 0, total, 1.0), weights)
    types = {(s.accessor["componentType"], is_normalized(s.accessor)) for s in sets}
    kind = next(iter(types))
    if len(types) == 1 and kind[1]:  # normalized (is_normalized: a normalizable type)
        divisor = NORMALIZED_DIVISOR[kind[0]]
        scaled = weights * divisor
        units = np.floor(scaled)
        missing = np.where(total[:, 0] > 0, divisor - units.sum(axis=1), 0).astype(np.int64)
        rank = np.argsort(np.argsort(units - scaled, axis=1, kind="stable"), axis=1)
        units += rank < missing[:, None]
        encoded = [units.astype(COMPONENT_DTYPES[kind[0]])]
    else:
        encoded = [weights]
    flat = np.concatenate(encoded, axis=1)
    parts, start = [], 0
    for stored, width in zip(sets, widths, strict=True):
        block = flat[:, start : start + width]
        if block.dtype.kind == "f":
            block = encode_values(
                block, stored.accessor["componentType"], is_normalized(stored.accessor)
            )
        parts.append(block)
        start += width
    return parts


def _new(stored: Stored, values: np.ndarray, bounds: bool | None = None) -> NewAccessor:
    """An accessor like `stored` holding values [V', C] (storage dtype); min and max when
    `bounds`, or when None, where the original has them."""
    accessor = stored.accessor
    return NewAccessor(
        values,
        accessor["componentType"],
        is_normalized(accessor),
        ("min" in accessor and "max" in accessor) if bounds is None else bounds,
        accessor.get("name"),
    )


def _interpolated(name: str, stored: Stored, result: Unwelded, offsets: bool = False) -> np.ndarray:
    """An attribute's values [V', C] for the new vertices, in its own storage type: for
    INTERPOLATED attributes, blended at each vertex's place on its chart (`reproject`;
    normals and tangent directions renormalized unless they are morph-target `offsets`, a
    tangent's handedness from the source), everything else copied from the source vertex."""
    if result.corners is None or not name.startswith(INTERPOLATED):
        return stored.raw[result.source]
    moved = np.flatnonzero(np.any(result.corners != result.source[:, None], axis=1))
    values = stored.raw[result.source]
    if not moved.size:
        return values
    blended = np.einsum(
        "vk,vkc->vc", result.barycentric[moved], stored.decoded[result.corners[moved]]
    )
    if name in ("NORMAL", "TANGENT") and not offsets:
        length = np.linalg.norm(blended[:, :3], axis=1, keepdims=True)
        fallback = stored.decoded[result.source[moved], :3]
        blended[:, :3] = np.where(
            length > 1e-12, blended[:, :3] / np.maximum(length, 1e-30), fallback
        )
    if name == "TANGENT" and stored.decoded.shape[1] == 4:
        blended[:, 3] = stored.decoded[result.source[moved], 3]
    accessor = stored.accessor
    normalized = is_normalized(accessor)
    values[moved] = encode_values(blended, accessor["componentType"], normalized)
    return values


def new_primitive(
    attributes: dict[str, Stored], targets: list[dict[str, Stored]], result: Unwelded
) -> NewPrimitive:
    """The accessors of a simplified primitive: POSITION the new positions, skin influences
    and morph position offsets from the anchor vertex (the skin's weights renormalized),
    everything else `_interpolated`."""
    anchor = result.anchor
    weight_names = [w for _, w in influence_sets(attributes)]
    new: dict[str, NewAccessor] = {}
    for name, stored in attributes.items():
        if name == "POSITION":
            accessor = stored.accessor
            values = encode_values(
                result.positions, accessor["componentType"], is_normalized(accessor)
            )
            new[name] = _new(stored, values, bounds=True)
        elif _is_skin(name) and name not in weight_names:
            new[name] = _new(stored, stored.raw[anchor])
        elif not _is_skin(name):
            new[name] = _new(stored, _interpolated(name, stored, result))
    if weight_names:
        encoded = _weights([attributes[n] for n in weight_names], anchor)
        for name, values in zip(weight_names, encoded, strict=True):
            new[name] = _new(attributes[name], values)
    new = {name: new[name] for name in attributes if name in new}  # the original order
    return NewPrimitive(new, _indices(result.triangles), _morphs(targets, result))


def _morphs(targets: list[dict[str, Stored]], result: Unwelded) -> list[dict[str, NewAccessor]]:
    """The morph targets' accessors of a simplified primitive: POSITION offsets (with min and
    max) from the anchor vertex, the other offsets `_interpolated`."""
    return [
        {
            name: _new(
                stored,
                stored.raw[result.anchor]
                if name == "POSITION"
                else _interpolated(name, stored, result, offsets=True),
                name == "POSITION" or None,
            )
            for name, stored in target.items()
        }
        for target in targets
    ]


def _indices(triangles: np.ndarray) -> NewAccessor:
    """The index accessor of triangles [T, 3]: unsigned short unless an index needs more."""
    flat = triangles.ravel()
    wide = flat.size and int(flat.max()) >= 0xFFFF  # 65535 is the restart value, not an index
    return NewAccessor(
        flat.astype(np.uint32 if wide else np.uint16)[:, None],
        UNSIGNED_INT if wide else UNSIGNED_SHORT,
    )


def blends(attributes: dict[str, Stored], joint_matrices: np.ndarray) -> np.ndarray:
    """Each vertex's blended skinning matrix [P, V, 3, 4] at P poses: the sum over its
    influences (`influence_sets`) of weight (normalized to sum 1) × joint matrix
    [P, J, 4, 4]."""
    pairs = influence_sets(attributes)
    joints = np.concatenate([attributes[j].raw.astype(np.int64) for j, _ in pairs], axis=1)
    weights = np.concatenate([attributes[w].decoded for _, w in pairs], axis=1)
    weights = weights / np.maximum(weights.sum(axis=1, keepdims=True), 1e-12)
    joints = np.clip(joints, 0, joint_matrices.shape[1] - 1)
    return blend_matrices(joints, weights, joint_matrices)


@dataclass(frozen=True, eq=False)
class ReadPrimitive:
    """A triangle primitive read for the simplifier: its attributes and morph targets
    (`Stored`, by name), triangles [T, 3] (original vertex indices) and positions [V, 3]."""

    attributes: dict[str, Stored]
    targets: list[dict[str, Stored]]
    triangles: np.ndarray

    @property
    def positions(self) -> np.ndarray:
        """The decoded positions [V, 3]."""
        return self.attributes["POSITION"].decoded[:, :3]

    @property
    def offsets(self) -> np.ndarray | None:
        """The morph targets' position offsets [K, V, 3] (None without any)."""
        if not any("POSITION" in t for t in self.targets):
            return None
        return np.stack([t["POSITION"].decoded for t in self.targets if "POSITION" in t])

    @property
    def skinned(self) -> bool:
        """Whether it has skin influences (`influence_sets`)."""
        return bool(influence_sets(self.attributes))


def read_primitive(asset: Asset, primitive: dict[str, Any]) -> ReadPrimitive:
    """Read a TRIANGLES primitive with a POSITION: every attribute and morph target, and its
    triangles (AssetError when an index points past its vertices)."""
    count = asset.gltf["accessors"][primitive["attributes"]["POSITION"]]["count"]
    attributes = {n: read_stored(asset, i, count) for n, i in primitive["attributes"].items()}
    targets = [
        {n: read_stored(asset, i, count) for n, i in t.items()}
        for t in primitive.get("targets", [])
    ]
    sources = [primitive["attributes"], *primitive.get("targets", [])]
    for found, source in zip([attributes, *targets], sources, strict=True):
        for name, stored in found.items():
            if not np.isfinite(stored.decoded).all():  # blending would spread them
                where = pointer("accessors", source[name])
                raise AssetError(asset.path, f"{name} holds values that are not finite", where)
    flat = read_indices(asset, primitive, count)
    if flat.size and (flat.max() >= count or flat.min() < 0):
        where = pointer("accessors", primitive["indices"])
        raise AssetError(asset.path, f"indices point past the {count} vertices", where)
    return ReadPrimitive(attributes, targets, triangle_list(flat, TRIANGLES))


def _as_bytes(keys: list[np.ndarray], count: int) -> np.ndarray:
    """Key arrays [V, ...] side by side as bytes [V, B]."""
    return np.concatenate(
        [k.reshape(count, -1).view(np.uint8).reshape(count, -1) for k in keys], axis=1
    )


def weld_key_of(read: ReadPrimitive) -> np.ndarray:
    """What welds vertices, as bytes [V, B]: position and morph-target position offsets
    (each to WELD_TOLERANCE_REL of the diagonal) and skin influences (`_influence_key`)."""
    positions, count = read.positions, read.positions.shape[0]
    diagonal = float(np.linalg.norm(np.ptp(positions[np.unique(read.triangles)], axis=0)))
    grid = WELD_TOLERANCE_REL * diagonal if diagonal > 0 else 1.0
    keys = [np.round(positions / grid).astype(np.int64), _influence_key(read.attributes)]
    keys += [
        np.round(t["POSITION"].decoded / grid).astype(np.int64)
        for t in read.targets
        if "POSITION" in t
    ]
    return _as_bytes(keys, count)


def wedges_of(read: ReadPrimitive) -> tuple[np.ndarray, np.ndarray]:
    """The wedge attributes (all but POSITION and skin, and the morph offsets but POSITION's):
    as stored, as bytes [V, B] (the wedge key), and decoded side by side [V, A] (values)."""
    count = read.positions.shape[0]
    names = [n for n in read.attributes if n != "POSITION" and not _is_skin(n)]
    keys = [read.attributes[n].raw for n in names]
    keys += [s.raw for t in read.targets for n, s in t.items() if n != "POSITION"]
    values = [read.attributes[n].decoded for n in names] or [np.zeros((count, 1))]
    key = np.concatenate(
        [np.ascontiguousarray(k).view(np.uint8).reshape(count, -1) for k in keys]
        or [np.zeros((count, 1), np.uint8)],
        axis=1,
    )
    return key, np.concatenate(values, axis=1)
