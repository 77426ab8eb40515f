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
    points), each in the frame of the node whose world matrix moves it (a skin joint's
    point times its inverse bind matrix), grouped by that node (measure/bones.py);
    `position_probes` has the others."""
    if probes._bones is not None:
        return probes._bones
    nodes, points, scales = [], [], []
    for mesh in probes.static_meshes():
        if not _single_matrix(probes, mesh):
            continue
        if mesh.skin is None:
            nodes.append(np.full(mesh.positions.shape[0], mesh.node))
            scales.append(np.ones(mesh.positions.shape[0]))
            points.append(mesh.positions)
        else:
            rows = np.arange(mesh.positions.shape[0])
            slot = np.argmax(mesh.weights, axis=1)
            joint = mesh.joints[rows, slot]
            binds = probes.inverse_binds[mesh.skin][joint, :3]  # [P, 3, 4]
            homogeneous = np.c_[mesh.positions, np.ones(rows.size)]
            nodes.append(probes.skin_joints[mesh.skin][joint])
            scales.append(mesh.weights[rows, slot])
            points.append(np.einsum("pij,pj->pi", binds, homogeneous))
    for node, offsets_of_node in zip(probes.virtual_nodes, probes.virtual_offsets, strict=True):
        nodes.append(np.full(4, int(node)))
        scales.append(np.ones(4))
        points.append(offsets_of_node)
    if not nodes:
        probes._bones = BonePoints(np.zeros(0, np.int64), np.zeros((0, 3)), [], 0)
        return probes._bones
    probes._bones = group_points(
        np.concatenate(nodes).astype(np.int64), np.concatenate(points), np.concatenate(scales)
    )
    return probes._bones


@dataclass(frozen=True, eq=False)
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
