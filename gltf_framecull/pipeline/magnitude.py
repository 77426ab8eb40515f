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

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..anim.sample import Sampler, channels, read_samplers
from ..gltf.accessors import read_accessor, read_inverse_binds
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


def _norm(values: Any) -> float:
    """The Euclidean (Frobenius) norm of JSON numbers, without overflow for finite ones."""
    return float(_row_norms(np.ravel(np.asarray(values, float))[None])[0])


def _row_norms(rows: np.ndarray) -> np.ndarray:
    """[R] the Euclidean norms of the rows [R, C], each scaled by its largest |component|
    first (no overflow for finite values); a row whose largest is 0 or not finite: that."""
    rows = np.abs(rows)
    largest = rows.max(axis=1, initial=0.0)
    scaled = largest > 0.0
    scaled &= np.isfinite(largest)
    units = rows / np.where(scaled, largest, 1.0)[:, None]
    with np.errstate(over="ignore"):  # a norm beyond float64 is infinite, as Python's is
        return np.where(scaled, largest * np.sqrt(np.square(units).sum(axis=1)), largest)


def _lengths(values: np.ndarray) -> np.ndarray:
    """Euclidean lengths of the rows of float32-range data [..., C] (no overflow)."""
    return np.sqrt(np.square(values).sum(axis=-1))


@dataclass(eq=False)
class _Mesh:
    """What bounds the vertices of one primitive drawn by `node`."""

    node: int
    at: str  # its JSON pointer
    vertex: float  # max |v|
    targets: np.ndarray  # [M] max |δ_m| of its POSITION morph targets (0 where none)
    skin: int | None  # skinned by this skin
    weight_sum: float  # max Σ|w| of a vertex (1 when rigid)


@dataclass(eq=False)
class _Rest:
    """The local bounds S, T [N] and morph weights of the rest pose, with the pointer of
    what gave each its value; the meshes, and per skin (joints [J], ‖IBM‖ [J], |t_IBM| [J])."""

    scale: np.ndarray
    move: np.ndarray
    weights: dict[int, np.ndarray]
    sources: dict[str, list[str]]
    meshes: list[_Mesh]
    skins: list[tuple[np.ndarray, np.ndarray, np.ndarray]]

    def copy(self) -> _Rest:
        sources = {key: list(value) for key, value in self.sources.items()}
        weights = dict(self.weights)
        return _Rest(self.scale.copy(), self.move.copy(), weights, sources, self.meshes, self.skins)


def _rest(asset: Asset) -> _Rest:
    """The rest bounds of `asset`, made once (the asset's data does not change once read)."""
    if "magnitude" not in asset.decoded:
        gltf = asset.gltf
        nodes = gltf.get("nodes", [])
        sources: dict[str, list[str]] = {key: [""] * len(nodes) for key in "STW"}
        scale, move = np.ones(len(nodes)), np.zeros(len(nodes))
        rest = _Rest(scale, move, {}, sources, _meshes(asset), _skins(asset))
        for i, node in enumerate(nodes):
            _node_bounds(rest, gltf, i, node)
        asset.decoded["magnitude"] = rest
    return asset.decoded["magnitude"]


def _node_bounds(rest: _Rest, gltf: dict[str, Any], i: int, node: dict[str, Any]) -> None:
    if "matrix" in node:
        m = np.array(node["matrix"], float).reshape(4, 4)  # rows: the columns of M
        rest.scale[i], rest.move[i] = _norm(m[:3, :3]), _norm(m[3, :3])
        rest.sources["S"][i] = rest.sources["T"][i] = f"/nodes/{i}/matrix"
    else:
        rest.scale[i] = np.abs(np.array(node.get("scale", [1.0]), float)).max()
        rest.move[i] = _norm(node.get("translation", [0.0]))
        rest.sources["S"][i], rest.sources["T"][i] = f"/nodes/{i}/scale", f"/nodes/{i}/translation"
    mesh = gltf["meshes"][node["mesh"]] if "mesh" in node else {}
    for holder, where in ((node, f"/nodes/{i}"), (mesh, f"/meshes/{node.get('mesh')}")):
        if "weights" in holder:
            rest.weights[i] = np.abs(np.array(holder["weights"], float))
            rest.sources["W"][i] = f"{where}/weights"
            break


def _meshes(asset: Asset) -> list[_Mesh]:
    found = []
    for index, node in enumerate(asset.gltf.get("nodes", [])):
        if "mesh" not in node:
            continue
        for j, primitive in enumerate(asset.gltf["meshes"][node["mesh"]]["primitives"]):
            attributes = primitive["attributes"]
            if "POSITION" not in attributes:
                continue
            vertex = _largest(asset, attributes["POSITION"])
            targets = [t.get("POSITION") for t in primitive.get("targets", [])]
            targets = np.array([0.0 if t is None else _largest(asset, t) for t in targets])
            skinned = "skin" in node and "JOINTS_0" in attributes
            names = [name for name in attributes if name.startswith("WEIGHTS_")]
            sums = sum(np.abs(read_accessor(asset, attributes[n])).sum(axis=-1) for n in names)
            weight_sum = float(np.max(sums)) if skinned and names else 1.0
            at = f"/meshes/{node['mesh']}/primitives/{j}"
            found.append(_Mesh(index, at, vertex, targets, node["skin"] if skinned else None,
                               weight_sum))  # fmt: skip
    return found


def _largest(asset: Asset, accessor: int) -> float:
    """The longest element of a vector accessor."""
    return float(_lengths(read_accessor(asset, accessor)).max(initial=0.0))


def _skins(asset: Asset) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    found = []
    for skin in asset.gltf.get("skins", []):
        joints = np.array(skin["joints"], dtype=np.int64)
        rows = read_inverse_binds(asset, skin)  # [J, 4, 4]
        found.append((joints, _lengths(rows[:, :3, :3].reshape(-1, 9)), _lengths(rows[:, :3, 3])))
    return found


def _curve_bounds(samplers: dict[int, Sampler]) -> dict[int, np.ndarray]:
    """`_curve_bound` of every sampler: the STEP and LINEAR ones of each width at once (a
    few numpy calls per animation, not per sampler: Knight's 115 a clip)."""
    found, groups = {}, {}
    for index, sampler in samplers.items():
        if sampler.interpolation == "CUBICSPLINE":
            found[index] = _curve_bound(sampler)
        else:
            groups.setdefault(sampler.values.shape[1], []).append(index)
    for members in groups.values():
        parts = [samplers[index].values for index in members]
        starts = np.cumsum([0] + [part.shape[0] for part in parts[:-1]])
        largest = np.maximum.reduceat(np.abs(np.concatenate(parts)), starts)
        found.update(zip(members, largest, strict=True))
    return found


def _animate(bounds: _Rest, asset: Asset, index: int) -> None:
    """Raise the bounds by the keys of animation `index`."""
    animation = asset.gltf["animations"][index]
    curve_bounds = _curve_bounds(read_samplers(asset, animation))
    chans = channels(animation)
    moved = sorted({c.sampler for c in chans if c.path == "translation"})
    lengths = _row_norms(np.array([curve_bounds[k] for k in moved])) if moved else np.zeros(0)
    length = dict(zip(moved, lengths.tolist(), strict=True))
    for channel in chans:
        bound = curve_bounds[channel.sampler]
        where, node = f"/animations/{index}/samplers/{channel.sampler}/output", channel.node
        if channel.path == "weights":
            old = bounds.weights.get(node, np.zeros(0))
            size = max(old.size, bound.size)
            bounds.weights[node] = np.maximum(
                np.pad(old, (0, size - old.size)), np.pad(bound, (0, size - bound.size))
            )
            bounds.sources["W"][node] = where
        elif channel.path in ("scale", "translation"):
            key, array = ("S", bounds.scale) if channel.path == "scale" else ("T", bounds.move)
            value = bound.max() if channel.path == "scale" else length[channel.sampler]
            if value > array[node]:
                array[node], bounds.sources[key][node] = value, where


def check_measurable(
    asset: Asset,
    parents: np.ndarray,
    probes: Probes | None = None,
    animation: int | list[int] | None = None,
) -> None:
    """Refuse (AssetError) an asset whose rest pose, or whose pose in `animation`, makes a
    point of the measurement (every vertex; with `probes`, its virtual points too) larger
    than MEASURABLE, naming what makes it so. A list of animations is checked at once on
    the largest bounds of them all: when that passes, each of them passes alone."""
    bounds = _rest(asset)
    if animation is not None:
        bounds = bounds.copy()
        for index in [animation] if isinstance(animation, int) else animation:
            _animate(bounds, asset, index)
    with np.errstate(over="ignore", invalid="ignore"):
        linear, reach = _world(bounds, parents)
        _check_nodes(asset, bounds, parents, linear, reach)
        _check_meshes(asset, bounds, linear, reach)
        if probes is not None and probes.virtual_nodes.size:
            nodes = probes.virtual_nodes
            offsets = _lengths(probes.virtual_offsets).max(axis=1)
            extent = linear[nodes] * offsets + reach[nodes]
            if not (extent <= MEASURABLE).all():
                node = int(nodes[np.argmin(extent <= MEASURABLE)])
                raise AssetError(asset.path, TOO_LARGE, f"/nodes/{node}")


def _world(bounds: _Rest, parents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A [N] (world linear norm) and P [N] (world translation length), roots first."""
    linear, reach = bounds.scale.copy(), bounds.move.copy()
    for level in depth_levels(parents)[1:]:
        up = parents[level]
        reach[level] = reach[up] + linear[up] * bounds.move[level]
        linear[level] = linear[up] * bounds.scale[level]
    return linear, reach


def _check_nodes(asset: Asset, bounds: _Rest, parents, linear, reach) -> None:
    """The shallowest node whose world transform exceeds the limit is refused, by the
    source of the largest term of its world scale or translation: along its path to the
    root, the largest own scale, or the largest translation as its parent's scale moves
    it (a child that tips a root already at the limit over it names the root)."""
    over = ~((linear <= MEASURABLE) & (reach <= MEASURABLE))
    if not over.any():
        return
    for level in depth_levels(parents):
        found = level[over[level]]
        if found.size:
            node = int(found.min())
            key = "S" if not linear[node] <= MEASURABLE else "T"
            path = [node]
            while parents[path[-1]] >= 0:
                path.append(int(parents[path[-1]]))
            above = np.array([linear[parents[k]] if parents[k] >= 0 else 1.0 for k in path])
            terms = bounds.scale[path] if key == "S" else above * bounds.move[path]
            culprit = path[int(np.argmax(terms))]  # the first of equal terms: the deepest
            where = bounds.sources[key][culprit] or f"/nodes/{culprit}"
            raise AssetError(asset.path, TOO_LARGE, where)


def _check_meshes(asset: Asset, bounds: _Rest, linear, reach) -> None:
    """Every joint matrix, and every vertex of every mesh node, skinned or rigid, morphed
    by its weights."""
    joint_bounds = []
    for skin, (joints, size, move) in enumerate(bounds.skins):
        matrix = float((linear[joints] * size).max())
        shift = float((linear[joints] * move + reach[joints]).max())
        if not (matrix <= MEASURABLE and shift <= MEASURABLE):
            raise AssetError(asset.path, TOO_LARGE, f"/skins/{skin}/inverseBindMatrices")
        joint_bounds.append((matrix, shift))
    for mesh in bounds.meshes:
        if mesh.skin is not None:
            matrix, shift = joint_bounds[mesh.skin]
        else:
            matrix, shift = linear[mesh.node], reach[mesh.node]
        if not mesh.weight_sum * (matrix * mesh.vertex + shift) <= MEASURABLE:
            name = "POSITION" if not matrix * mesh.vertex + shift <= MEASURABLE else "WEIGHTS_0"
            raise AssetError(asset.path, TOO_LARGE, f"{mesh.at}/attributes/{name}")
        weights = bounds.weights.get(mesh.node, np.zeros(0))[: mesh.targets.size]
        morph = float(np.dot(weights, mesh.targets[: weights.size]))
        if not mesh.weight_sum * (matrix * (mesh.vertex + morph) + shift) <= MEASURABLE:
            where = bounds.sources["W"][mesh.node] or mesh.at
            raise AssetError(asset.path, TOO_LARGE, where)
