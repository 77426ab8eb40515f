"""The points the error bound is measured on: what the player sees.

- Skinned vertices: linear blend skinning of the real mesh with glTF's joint matrices,
  v' = Σ_k w_k · (world(joint_k) · inverseBind_k) · v, morph targets applied first.
- Vertices of non-skinned meshes under an animated node: world(node) · v, morphs first.
- Virtual points (after ACL's "virtual vertices") only for bare nodes: a node without a
  mesh under an animated node whose subtree holds no measured vertex (bone ends, attachment
  points, cameras, lights), sized by what hangs below it (measure/cover.py).

No vertex is left out: the vertices of a mesh that does not morph are stood for by their
convex hull points, per skin joint, which bound the error of every one of them
(measure/cover.py); morphing meshes are measured on every distinct vertex.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ..anim.pose import skin_stacked, skin_vertices, transform_points
from ..gltf.accessors import read_accessor, read_inverse_binds
from ..gltf.document import Asset
from ..gltf.primitives import read_influences
from ..gltf.scene import animated_nodes, node_parents, subtree

if TYPE_CHECKING:
    from .bones import BonePoints
    from .groups import PositionProbes
from .cover import (
    HULL_FROM_POINTS,
    below_mask,
    distinct_morphing,
    extreme_points,
    joint_hull_sets,
    reach_below,
    stacked_influences,
    virtual_offsets,
)


@dataclass(frozen=True, eq=False)
class MeshPoints:
    """Vertices [V, 3] of primitive `primitive` of mesh `mesh` drawn by `node` (subsampled),
    with morph deltas [M, V, 3] and, for skinned meshes, the influences: skin-joint indices
    [V, K] and weights [V, K]."""

    node: int
    mesh: int
    primitive: int
    positions: np.ndarray
    morph_deltas: np.ndarray | None
    skin: int | None = None
    joints: np.ndarray | None = None
    weights: np.ndarray | None = None

    def every(self, stride: int) -> MeshPoints:
        """Every `stride`-th vertex of these points."""
        pick = slice(None, None, stride)
        deltas = None if self.morph_deltas is None else self.morph_deltas[:, pick]
        joints = None if self.joints is None else self.joints[pick]
        weights = None if self.weights is None else self.weights[pick]
        return replace(
            self,
            positions=self.positions[pick],
            morph_deltas=deltas,
            joints=joints,
            weights=weights,
        )


@dataclass(eq=False)
class Probes:
    """Every probe point of an asset. `count` points; evaluate with `probe_positions`."""

    meshes: list[MeshPoints] = field(default_factory=list)
    virtual_nodes: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    virtual_offsets: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 3)))
    inverse_binds: dict[int, np.ndarray] = field(default_factory=dict)
    skin_joints: dict[int, np.ndarray] = field(default_factory=dict)
    default_weights: dict[int, np.ndarray] = field(default_factory=dict)
    stride: int = 1  # every vertex is covered (kept for the report's probe_stride)
    vertices: int = 0  # the real vertices whose error the probes bound
    _layout: tuple | None = None  # (blend, rigid bone nodes), lazily; () when too large
    _bones: BonePoints | None = None  # the single-matrix points (groups.bone_points), lazily
    _positioned: PositionProbes | None = None  # the others (groups.position_probes), lazily

    @property
    def count(self) -> int:
        return sum(m.positions.shape[0] for m in self.meshes) + 4 * self.virtual_nodes.size

    def static_meshes(self) -> list[MeshPoints]:
        """Meshes whose vertices do not morph: skinned in one matrix product."""
        return [m for m in self.meshes if not self._morphs(m)]

    def morphed_meshes(self) -> list[MeshPoints]:
        return [m for m in self.meshes if self._morphs(m)]

    def _morphs(self, mesh: MeshPoints) -> bool:
        return mesh.morph_deltas is not None and (
            mesh.node in self.animated_weights or mesh.node in self.default_weights
        )

    animated_weights: frozenset[int] = frozenset()


def mesh_points(asset: Asset) -> list[MeshPoints]:
    """The vertices of every triangle-or-other primitive of every mesh node (subsample them
    with `MeshPoints.every`). Skinned nodes carry their influences."""
    gltf, found = asset.gltf, []
    for index, node in enumerate(gltf.get("nodes", [])):
        if "mesh" not in node:
            continue
        for number, primitive in enumerate(gltf["meshes"][node["mesh"]].get("primitives", [])):
            attributes = primitive.get("attributes", {})
            if "POSITION" not in attributes:
                continue
            positions = read_accessor(asset, attributes["POSITION"])
            targets = [t for t in primitive.get("targets", []) if "POSITION" in t]
            deltas = (
                np.stack([read_accessor(asset, t["POSITION"]) for t in targets])
                if targets and len(targets) == len(primitive.get("targets", []))
                else None
            )
            skin = node.get("skin")
            if skin is not None and "JOINTS_0" in attributes:
                joints, weights = read_influences(asset, attributes)
                mesh = node["mesh"]
                found.append(
                    MeshPoints(index, mesh, number, positions, deltas, skin, joints, weights)
                )
            else:
                found.append(MeshPoints(index, node["mesh"], number, positions, deltas))
    return found


def skin_data(asset: Asset) -> tuple[dict[int, np.ndarray], dict[int, np.ndarray]]:
    """Per skin index: inverse bind matrices [J, 4, 4] (row-major; identity when absent) and
    joint node indices [J]."""
    inverse_binds, joints = {}, {}
    for index, skin in enumerate(asset.gltf.get("skins", [])):
        joints[index] = np.array(skin["joints"], dtype=np.int64)
        inverse_binds[index] = read_inverse_binds(asset, skin)
    return inverse_binds, joints


def _default_weights(gltf: dict[str, Any], node: int) -> np.ndarray | None:
    data = gltf["nodes"][node]
    weights = (
        data.get("weights", gltf["meshes"][data["mesh"]].get("weights")) if "mesh" in data else None
    )
    return None if weights is None else np.array(weights, float)


def build_probes(
    asset: Asset, rest_world: np.ndarray, model_size: float, cover: bool = True
) -> Probes:
    """The probe set of an asset (rest_world: [N, 4, 4] world matrices at rest): every mesh
    that moves (skinned, or under an animated node) and the virtual points of bare nodes.
    cover: stand for the vertices of non-morphing meshes by their hull points, which bound
    the error of every one of them (measure/cover.py); False: every vertex as it is drawn
    (the report's pictures)."""
    gltf = asset.gltf
    moving = subtree(gltf, animated_nodes(gltf))
    chosen = [m for m in mesh_points(asset) if m.skin is not None or m.node in moving]
    inverse_binds, joints = skin_data(asset)
    defaults = {m.node: w for m in chosen if (w := _default_weights(gltf, m.node)) is not None}
    weighted = frozenset(animated_nodes(gltf, "weights"))
    probes = Probes(
        chosen, inverse_binds=inverse_binds, skin_joints=joints, default_weights=defaults,
        animated_weights=weighted, vertices=sum(m.positions.shape[0] for m in chosen),
    )
    if cover:
        probes.meshes = _covering_points(probes)
    parents = node_parents(asset)
    probes.virtual_nodes = _bare_nodes(gltf, moving, chosen, joints, parents)
    reach = reach_below(parents, rest_world)
    probes.virtual_offsets = virtual_offsets(
        gltf, probes.virtual_nodes, reach, rest_world, model_size
    )
    return probes


def _covering_points(probes: Probes) -> list[MeshPoints]:
    """Morphing meshes by their distinct vertices (`distinct_morphing`); every other
    skinned mesh of one skin as the hull points of each joint's vertices (one point set per
    skin); each rigid mesh by its hull."""
    found = distinct_morphing(probes.morphed_meshes())
    by_skin: dict[int, list[MeshPoints]] = {}
    for mesh in probes.static_meshes():
        if mesh.skin is None:
            hull = extreme_points(mesh.positions, mesh.positions.shape[0] >= HULL_FROM_POINTS)
            found.append(replace(mesh, positions=mesh.positions[hull], morph_deltas=None))
        else:
            by_skin.setdefault(mesh.skin, []).append(mesh)
    for skin, meshes in by_skin.items():
        joints, weights = stacked_influences(meshes)
        positions = np.concatenate([m.positions for m in meshes])
        sets = joint_hull_sets(joints, weights, positions, probes.skin_joints[skin].size)
        if not sets:
            continue
        hull_joints = np.concatenate([np.full((h.shape[0], 1), k) for k, h, _ in sets])
        hull_weights = np.concatenate([np.full((h.shape[0], 1), s) for _, h, s in sets])
        points = np.concatenate([h for _, h, _ in sets])
        first = meshes[0]
        found.append(MeshPoints(first.node, -1, -1, points, None, skin, hull_joints, hull_weights))
    return found


def _bare_nodes(
    gltf: dict[str, Any],
    moving: set[int],
    meshes: list[MeshPoints],
    skin_joints: dict[int, np.ndarray],
    parents: np.ndarray,
) -> np.ndarray:
    """The moving nodes without a mesh whose subtree holds no measured vertex: no rigid
    mesh node and no joint that weighs a vertex (sorted node indices)."""
    marked = np.zeros(parents.size, dtype=bool)
    for mesh in meshes:
        if mesh.skin is None:
            marked[mesh.node] = True
        else:
            used = mesh.joints[mesh.weights > 0]
            used = used[(used >= 0) & (used < skin_joints[mesh.skin].size)]
            marked[skin_joints[mesh.skin][used]] = True
    below = below_mask(parents, marked)
    nodes = gltf.get("nodes", [])
    return np.array(
        sorted(i for i in moving if "mesh" not in nodes[i] and not below[i]), dtype=np.int64
    )


def _mesh_vertices(points: MeshPoints, weights: np.ndarray | None, times: int) -> np.ndarray:
    """Morphed vertices [T, V, 3] (or [1, V, 3] without morph weights)."""
    if points.morph_deltas is None or weights is None:
        return points.positions[None]
    count = min(points.morph_deltas.shape[0], weights.shape[-1])
    w = np.broadcast_to(np.atleast_2d(weights)[:, :count], (times, count))
    vertices = points.positions.shape[0]  # (with no weights at all, count is 0)
    offsets = w @ points.morph_deltas[:count].reshape(count, 3 * vertices)  # one BLAS product
    return points.positions[None] + offsets.reshape(times, -1, 3)


def _layout_bytes(probes: Probes) -> int:
    """Bytes of `_bone_layout`'s blend: static points × 4 per bone × 4 bytes."""
    statics = probes.static_meshes()
    points = sum(m.positions.shape[0] for m in statics) + 4 * probes.virtual_nodes.size
    rigid = {m.node for m in statics if m.skin is None} | set(probes.virtual_nodes.tolist())
    bones = sum(j.size for j in probes.skin_joints.values()) + len(rigid)
    return 16 * points * bones


def _bone_layout(probes: Probes) -> tuple[np.ndarray, np.ndarray]:
    """The static probes as one skin: blend H [P_s, 4B] (float32) over B "bones" (every
    skin's joints, skin by skin, then one bone per rigid mesh node and virtual-point node),
    with H[v, 4b + c] = weight(v, b) · (x, y, z, 1)[c]. Returns (H, rigid bone nodes)."""
    offsets, total = {}, 0
    for skin in sorted(probes.skin_joints):
        offsets[skin], total = total, total + probes.skin_joints[skin].size
    statics = probes.static_meshes()
    rigid = sorted({m.node for m in statics if m.skin is None} | set(probes.virtual_nodes.tolist()))
    rigid_bone = {node: total + i for i, node in enumerate(rigid)}
    bones = total + len(rigid)
    rows, positions, weights = [], [], []
    for mesh in statics:
        count = mesh.positions.shape[0]
        if mesh.skin is None:
            rows.append(np.full((count, 1), rigid_bone[mesh.node]))
            weights.append(np.ones((count, 1)))
        else:
            rows.append(mesh.joints + offsets[mesh.skin])
            weights.append(mesh.weights)
        positions.append(mesh.positions)
    for node, points in zip(probes.virtual_nodes, probes.virtual_offsets, strict=True):
        rows.append(np.full((4, 1), rigid_bone[int(node)]))
        weights.append(np.ones((4, 1)))
        positions.append(points)
    count = sum(p.shape[0] for p in positions)
    blend = np.zeros((count, bones, 4), dtype=np.float32)
    start = 0
    for bone, weight, position in zip(rows, weights, positions, strict=True):
        size = position.shape[0]
        homogeneous = np.concatenate([position, np.ones((size, 1))], axis=1)
        rows_here = np.arange(start, start + size)
        for slot in range(bone.shape[1]):  # each row once per slot: a plain += adds them all
            blend[rows_here, bone[:, slot]] += weight[:, slot, None] * homogeneous
        start += size
    return blend.reshape(count, 4 * bones), np.array(rigid, dtype=np.int64)


def mesh_positions(
    probes: Probes, points: MeshPoints, world: np.ndarray, morph_weights: dict[int, np.ndarray]
) -> np.ndarray:
    """World positions [T, V, 3] of one mesh's points: morphed, then skinned (or moved by
    its node's world matrix)."""
    times = world.shape[0]
    weights = morph_weights.get(points.node, probes.default_weights.get(points.node))
    vertices = np.broadcast_to(
        _mesh_vertices(points, weights, times), (times, points.positions.shape[0], 3)
    )
    if points.skin is None:
        matrix = world[:, points.node]
        return vertices @ np.swapaxes(matrix[:, :3, :3], 1, 2) + matrix[:, None, :3, 3]
    skin = points.skin
    joint_matrices = world[:, probes.skin_joints[skin]] @ probes.inverse_binds[skin]
    return skin_vertices(vertices, points.joints, points.weights, joint_matrices)


LAYOUT_BYTES = 1 << 28  # a larger stacked blend (thousands of joints): mesh by mesh instead


def probe_positions(
    probes: Probes, world: np.ndarray, morph_weights: dict[int, np.ndarray]
) -> np.ndarray:
    """World positions [T, P, 3] of every probe, given world matrices [T, N, 4, 4] and the
    animated morph weights {node: [T, M]}. Order: static mesh vertices, virtual points,
    morphing mesh vertices (see `probe_anchors`)."""
    times = world.shape[0]
    if probes._layout is None:
        probes._layout = _bone_layout(probes) if _layout_bytes(probes) <= LAYOUT_BYTES else ()
    if probes._layout:
        blend, rigid = probes._layout
        bones = [
            world[:, probes.skin_joints[s]] @ probes.inverse_binds[s]
            for s in sorted(probes.skin_joints)
        ]
        bones.append(world[:, rigid])
        parts = [skin_stacked(blend, np.concatenate(bones, axis=1))] if blend.size else []
    else:  # too many bones for one stacked blend: the same formula mesh by mesh
        parts = [mesh_positions(probes, m, world, {}) for m in probes.static_meshes()]
        for node, points in zip(probes.virtual_nodes, probes.virtual_offsets, strict=True):
            parts.append(transform_points(world[:, int(node), None], points))
    for points in probes.morphed_meshes():
        parts.append(mesh_positions(probes, points, world, morph_weights))
    return np.concatenate(parts, axis=1) if parts else np.zeros((times, 0, 3))


def probe_anchors(probes: Probes, nodes: int) -> np.ndarray:
    """[P, N] bool: the nodes whose transform moves each probe directly (its joints, its
    mesh node, its virtual point's node), in the order of `probe_positions`."""
    rows = []
    statics, morphed = probes.static_meshes(), probes.morphed_meshes()
    for mesh in statics:
        rows.append(_mesh_anchors(probes, mesh, nodes))
    for node in probes.virtual_nodes:
        anchor = np.zeros((4, nodes), dtype=bool)
        anchor[:, node] = True
        rows.append(anchor)
    for mesh in morphed:
        rows.append(_mesh_anchors(probes, mesh, nodes))
    return np.concatenate(rows) if rows else np.zeros((0, nodes), dtype=bool)


def _mesh_anchors(probes: Probes, mesh: MeshPoints, nodes: int) -> np.ndarray:
    size = mesh.positions.shape[0]
    anchor = np.zeros((size, nodes), dtype=bool)
    if mesh.skin is None:
        anchor[:, mesh.node] = True
        return anchor
    joint_nodes = probes.skin_joints[mesh.skin][mesh.joints]
    rows = np.repeat(np.arange(size), mesh.joints.shape[1])
    used = mesh.weights.ravel() > 0
    anchor[rows[used], joint_nodes.ravel()[used]] = True
    return anchor


def model_size(asset: Asset, rest_world: np.ndarray) -> float:
    """Diagonal of the bounding box of the whole model at rest (scene units): every vertex,
    skinned, or every node's position when there is no mesh."""
    inverse_binds, joints = skin_data(asset)
    meshes = mesh_points(asset)
    defaults = {
        m.node: w for m in meshes if (w := _default_weights(asset.gltf, m.node)) is not None
    }
    everything = Probes(
        meshes, inverse_binds=inverse_binds, skin_joints=joints, default_weights=defaults
    )
    points = probe_positions(everything, rest_world[None], {})[0]
    if points.shape[0] < 2:
        points = rest_world[:, :3, 3]
    if points.shape[0] == 0:
        return 1.0
    size = float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))
    return size if size > 0 else 1.0
