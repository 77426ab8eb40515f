"""Which probes are measured how: the points one matrix moves alone, grouped by that matrix
(`bone_points`, measure/bones.py), and the others, measured by their positions
(`position_probes`: morphing meshes, and static points that blend several matrices)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .bones import BonePoints, group_points
from .probes import MeshPoints, Probes, mesh_positions


def _single_matrix(probes: Probes, mesh: MeshPoints) -> bool:
    """Every point of a static mesh moves with one matrix (at most one positive weight)."""
    return mesh.skin is None or bool(np.all((mesh.weights > 0).sum(axis=1) <= 1))


def bone_points(probes: Probes) -> BonePoints:
    """The static probe points that one matrix moves alone (hull points, rigid hulls, virtual
    points), grouped by that matrix (measure/bones.py); `position_probes` has the others."""
    if probes._bones is not None:
        return probes._bones
    skins = sorted(probes.skin_joints)
    offsets, joints_total = {}, 0
    for skin in skins:
        offsets[skin], joints_total = joints_total, joints_total + probes.skin_joints[skin].size
    ids, points, scales = [], [], []
    for mesh in probes.static_meshes():
        if not _single_matrix(probes, mesh):
            continue
        if mesh.skin is None:
            ids.append(np.full(mesh.positions.shape[0], joints_total + mesh.node))
            scales.append(np.ones(mesh.positions.shape[0]))
        else:
            slot = np.argmax(mesh.weights, axis=1)
            rows = np.arange(mesh.positions.shape[0])
            ids.append(offsets[mesh.skin] + mesh.joints[rows, slot])
            scales.append(mesh.weights[rows, slot])
        points.append(mesh.positions)
    for node, offsets_of_node in zip(probes.virtual_nodes, probes.virtual_offsets, strict=True):
        ids.append(np.full(4, joints_total + int(node)))
        scales.append(np.ones(4))
        points.append(offsets_of_node)
    if not ids:
        empty = BonePoints(np.zeros(0, np.int64), np.zeros((0, 4, 4)), np.zeros((0, 3)), [], 0)
        probes._bones = empty
        return empty
    distinct, centroids, forms, corners = group_points(
        np.concatenate(ids).astype(np.int64), np.concatenate(points), np.concatenate(scales)
    )
    nodes, binds = np.empty(distinct.size, np.int64), np.tile(np.eye(4), (distinct.size, 1, 1))
    for k, bone in enumerate(distinct.tolist()):
        if bone >= joints_total:
            nodes[k] = bone - joints_total
            continue
        skin = max(s for s in skins if offsets[s] <= bone)
        nodes[k] = probes.skin_joints[skin][bone - offsets[skin]]
        binds[k] = probes.inverse_binds[skin][bone - offsets[skin]]
    count = sum(f.shape[0] for f in forms)
    probes._bones = BonePoints(nodes, binds, centroids, forms, count, corners)
    return probes._bones


@dataclass(frozen=True)
class PositionProbes:
    """The probes measured by their positions: morphing meshes (every vertex) and static
    points that blend several matrices."""

    probes: Probes
    meshes: list[MeshPoints]

    @property
    def count(self) -> int:
        return sum(m.positions.shape[0] for m in self.meshes)

    def positions(self, world: np.ndarray, morph_weights: dict[int, np.ndarray]) -> np.ndarray:
        """World positions [T, P, 3] at world matrices [T, N, 4, 4], morph weights."""
        parts = [mesh_positions(self.probes, m, world, morph_weights) for m in self.meshes]
        return np.concatenate(parts, axis=1) if parts else np.zeros((world.shape[0], 0, 3))


def position_probes(probes: Probes) -> PositionProbes:
    """The probes `bone_points` leaves out, measured as positions."""
    if probes._positioned is None:
        blended = [m for m in probes.static_meshes() if not _single_matrix(probes, m)]
        probes._positioned = PositionProbes(probes, blended + probes.morphed_meshes())
    return probes._positioned
