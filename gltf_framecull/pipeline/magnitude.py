"""Values too large to measure: glTF allows any finite number, but the measurement poses
the skeleton in float64, skins the probe points in float32 (measure/probes) and squares
distances, so translations of 1e300 or scales of 1e200 would make the reported error
Infinity or NaN. Such an asset is bad input, refused (AssetError, exit 2) before anything
is measured, naming the node, skin, accessor or sampler that makes it so.

Every point the measurement evaluates is bounded from above, in O(nodes + keys + vertices):

- a node's local linear part has norm ≤ S(n) = max |scale| (rotations are unit; a
  `matrix`: its Frobenius norm) and its translation |t| ≤ T(n), over the rest pose and
  every key of the animation measured (CUBICSPLINE: the largest value plus twice the
  longest interval times the largest tangent, as the Hermite basis weights the tangents
  by less than one and the values by a convex combination);
- world: A(n) = A(p) · S(n) and P(n) = P(p) + A(p) · T(n), p the parent;
- a joint matrix J = world(joint) · IBM: ‖J‖ ≤ A · ‖IBM‖ and |t_J| ≤ A · |t_IBM| + P;
- a skinned vertex: Σ|w| · (‖J‖ |v| + |t_J|) at most; a rigid one A |v| + P; morph
  targets add Σ_m |w_m| · max |δ_m| to |v|; a virtual point A · |offset| + P.

Each bound must stay below MEASURABLE scene units. Squares of such distances (1e30) and
their sums stay far inside float32's 3.4e38, and no real scene comes near (the Earth's
radius is 6.4e6 m).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..anim.sample import Sampler, channels, read_samplers
from ..gltf.accessors import read_accessor
from ..gltf.document import Asset, AssetError
from ..gltf.scene import depth_levels
from ..measure.probes import Probes

MEASURABLE = 1e15  # scene units: the largest coordinate the measurement is trusted with
TOO_LARGE = "values too large to measure"


def _curve_bound(sampler: Sampler) -> np.ndarray:
    """[C] the largest |component| a sampler's curve takes between and at its keys."""
    bound = np.abs(sampler.key_values).max(axis=0)
    if sampler.interpolation == "CUBICSPLINE" and sampler.times.size > 1:
        tangents = np.abs(sampler.values[:, [0, 2]]).max(axis=(0, 1))
        bound = bound + 2.0 * float(np.diff(sampler.times).max()) * tangents
    return bound


class _Bounds:
    """The local bounds S, T [N] and morph weights of one asset, with the pointer of what
    gave each its value."""

    def __init__(self, gltf: dict[str, Any]) -> None:
        nodes = gltf.get("nodes", [])
        self.scale, self.move = np.ones(len(nodes)), np.zeros(len(nodes))
        self.weights: dict[int, np.ndarray] = {}
        self.sources: dict[str, list[str]] = {key: [""] * len(nodes) for key in "STW"}
        for i, node in enumerate(nodes):
            if "matrix" in node:
                m = np.array(node["matrix"], float).reshape(4, 4)  # rows: columns of M
                self.scale[i], self.move[i] = _norm(m[:3, :3]), _norm(m[3, :3])
                self.sources["S"][i] = self.sources["T"][i] = f"/nodes/{i}/matrix"
            else:
                self.scale[i] = np.abs(node.get("scale", [1.0])).max()
                self.move[i] = _norm(np.array(node.get("translation", [0.0]), float))
                self.sources["S"][i] = f"/nodes/{i}/scale"
                self.sources["T"][i] = f"/nodes/{i}/translation"
            mesh = gltf["meshes"][node["mesh"]] if "mesh" in node else {}
            if "weights" in node:
                self.weights[i] = np.abs(np.array(node["weights"], float))
                self.sources["W"][i] = f"/nodes/{i}/weights"
            elif "weights" in mesh:
                self.weights[i] = np.abs(np.array(mesh["weights"], float))
                self.sources["W"][i] = f"/meshes/{node['mesh']}/weights"

    def animate(self, asset: Asset, index: int) -> None:
        """Raise the bounds by the keys of animation `index`."""
        animation = asset.gltf["animations"][index]
        samplers = read_samplers(asset, animation)
        for channel in channels(animation):
            bound = _curve_bound(samplers[channel.sampler])
            where = f"/animations/{index}/samplers/{channel.sampler}/output"
            node = channel.node
            if channel.path == "weights":
                old = self.weights.get(node, np.zeros(0))
                size = max(old.size, bound.size)
                self.weights[node] = np.maximum(
                    np.pad(old, (0, size - old.size)), np.pad(bound, (0, size - bound.size))
                )
                self.sources["W"][node] = where
            elif channel.path in ("scale", "translation"):
                key, array = ("S", self.scale) if channel.path == "scale" else ("T", self.move)
                value = bound.max() if channel.path == "scale" else _norm(bound)
                if value > array[node]:
                    array[node], self.sources[key][node] = value, where


def _norm(values: np.ndarray) -> float:
    """The Euclidean (Frobenius) norm, without overflow for finite values."""
    values = np.abs(np.asarray(values, float))
    largest = float(values.max(initial=0.0))
    if largest == 0.0 or not np.isfinite(largest):
        return largest
    return largest * float(np.sqrt(np.sum((values / largest) ** 2)))


def check_measurable(
    asset: Asset, parents: np.ndarray, probes: Probes | None = None, animation: int | None = None
) -> None:
    """Refuse (AssetError) an asset whose rest pose, or whose pose in `animation`, makes a
    point of the measurement (every vertex; with `probes`, its virtual points too) larger
    than MEASURABLE, naming what makes it so."""
    bounds = _Bounds(asset.gltf)
    if animation is not None:
        bounds.animate(asset, animation)
    with np.errstate(over="ignore", invalid="ignore"):
        linear, reach = _world(bounds, parents)
        _check_nodes(asset, bounds, parents, linear, reach)
        _check_meshes(asset, bounds, linear, reach)
        if probes is not None:
            for node, offsets in zip(probes.virtual_nodes, probes.virtual_offsets, strict=True):
                extent = linear[node] * np.linalg.norm(offsets, axis=-1).max() + reach[node]
                if not extent <= MEASURABLE:
                    raise AssetError(asset.path, TOO_LARGE, f"/nodes/{int(node)}")


def _world(bounds: _Bounds, parents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A [N] (world linear norm) and P [N] (world translation length), roots first."""
    linear, reach = bounds.scale.copy(), bounds.move.copy()
    for level in depth_levels(parents)[1:]:
        up = parents[level]
        reach[level] = reach[up] + linear[up] * bounds.move[level]
        linear[level] = linear[up] * bounds.scale[level]
    return linear, reach


def _check_nodes(asset: Asset, bounds: _Bounds, parents, linear, reach) -> None:
    """The shallowest node whose world transform exceeds the limit is refused, by the
    source of its own scale or translation (its parent is still measurable)."""
    over = ~((linear <= MEASURABLE) & (reach <= MEASURABLE))
    if not over.any():
        return
    for level in depth_levels(parents):
        found = level[over[level]]
        if found.size:
            node = int(found.min())
            key = "S" if not linear[node] <= MEASURABLE else "T"
            raise AssetError(asset.path, TOO_LARGE, bounds.sources[key][node] or f"/nodes/{node}")


def _joint_bounds(asset: Asset, skin: int, linear, reach) -> tuple[float, float]:
    """(max ‖J‖, max |t_J|) over the joint matrices of skin `skin`."""
    data = asset.gltf["skins"][skin]
    joints = np.array(data["joints"], dtype=np.int64)
    if "inverseBindMatrices" in data:
        columns = read_accessor(asset, data["inverseBindMatrices"])[: joints.size]
        ibm = columns.reshape(-1, 4, 4)
        size = np.array([_norm(m[:3, :3]) for m in ibm])
        move = np.array([_norm(m[3, :3]) for m in ibm])
    else:
        size, move = np.full(joints.size, np.sqrt(3.0)), np.zeros(joints.size)
    where = f"/skins/{skin}/inverseBindMatrices"
    matrix = linear[joints] * size
    shift = linear[joints] * move + reach[joints]
    if not (matrix.max() <= MEASURABLE and shift.max() <= MEASURABLE):
        raise AssetError(asset.path, TOO_LARGE, where)
    return float(matrix.max()), float(shift.max())


def _check_meshes(asset: Asset, bounds: _Bounds, linear, reach) -> None:
    """Every vertex of every mesh node, skinned or rigid, morphed by its weights."""
    gltf = asset.gltf
    for index, node in enumerate(gltf.get("nodes", [])):
        if "mesh" not in node:
            continue
        for j, primitive in enumerate(gltf["meshes"][node["mesh"]]["primitives"]):
            attributes = primitive["attributes"]
            if "POSITION" not in attributes:
                continue
            at = f"/meshes/{node['mesh']}/primitives/{j}"
            vertex = _norm_rows(read_accessor(asset, attributes["POSITION"]))
            if "skin" in node and "JOINTS_0" in attributes:
                matrix, shift = _joint_bounds(asset, node["skin"], linear, reach)
                total = _weight_sum(asset, attributes)
            else:
                matrix, shift, total = linear[index], reach[index], 1.0
            if not total * (matrix * vertex + shift) <= MEASURABLE:
                name = "POSITION" if matrix * vertex + shift > MEASURABLE else "WEIGHTS_0"
                raise AssetError(asset.path, TOO_LARGE, f"{at}/attributes/{name}")
            morph = _morph_bound(asset, primitive, bounds.weights.get(index))
            if not total * (matrix * (vertex + morph) + shift) <= MEASURABLE:
                raise AssetError(asset.path, TOO_LARGE, bounds.sources["W"][index] or at)


def _norm_rows(values: np.ndarray) -> float:
    """The largest Euclidean length of the rows of `values` [V, C] (0 when empty)."""
    return float(np.sqrt(np.square(values).sum(axis=-1)).max(initial=0.0))


def _weight_sum(asset: Asset, attributes: dict[str, int]) -> float:
    """The largest Σ|w| of a vertex over every WEIGHTS_n set."""
    names = [name for name in attributes if name.startswith("WEIGHTS_")]
    sets = [read_accessor(asset, attributes[name]) for name in names]
    return float(sum(np.abs(w).sum(axis=-1) for w in sets).max(initial=0.0)) if sets else 1.0


def _morph_bound(asset: Asset, primitive: dict[str, Any], weights: np.ndarray | None) -> float:
    """Σ_m |w_m| · max |δ_m| over the POSITION morph targets (0 without weights)."""
    if weights is None:
        return 0.0
    total = 0.0
    for m, target in enumerate(primitive.get("targets", [])[: weights.size]):
        if "POSITION" in target and weights[m] > 0:
            total += weights[m] * _norm_rows(read_accessor(asset, target["POSITION"]))
    return total
