"""Forward kinematics: local transforms and the node hierarchy → world matrices; and linear
blend skinning with glTF's joint matrices.

The one FK implementation of the project, batched over frames: the local matrices and the
parent · child products are compiled loops (`kernels.trs`, `kernels.compose`: one pass over
the nodes in parent-first order, whatever the depth).

The one skinning of the project: v' = Σ_k w_k · M_{j_k} · v with the joint matrices
M_j = world(joint_j) · inverseBind_j. Three evaluation orders of that formula are used,
each where it is cheapest, and each rounds in its own way (callers rely on their bits):
`skin_vertices` moves the vertices by every influence and sums (float64, measurement of
morphed meshes), `blend_matrices` sums the matrices first and `transform_points` applies
them (float64, decimation, which also inverts the blended matrices), and `skin_stacked`
is one float32 matrix product over a stacked blend (measurement of static meshes).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .. import kernels
from ..gltf.document import Asset
from ..gltf.scene import depth_levels
from .sample import Channel, Sampler, channels, distinct, read_samplers
from .stack import ChannelStack, LocalTransforms, Stacked, local_transforms


def runs(sorted_values: np.ndarray) -> list[tuple[int, int]]:
    """(start, end) of each run of equal values in a sorted array [N]; none when it is empty
    (a skin whose vertices weigh no joint, a bone no row needs)."""
    if not sorted_values.size:
        return []
    starts = np.flatnonzero(np.r_[True, sorted_values[1:] != sorted_values[:-1]])
    ends = np.r_[starts[1:], sorted_values.size]
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def trs_matrices(local: LocalTransforms, renormalize: bool = True) -> np.ndarray:
    """Local matrices T · R · S [F, N, 4, 4] from translation, rotation and scale (with
    renormalize=False the quaternions are used as they are, as three.js does)."""
    return kernels.trs(local.translation, local.rotation, local.scale, renormalize)


def node_matrices(gltf: dict[str, Any]) -> dict[int, np.ndarray]:
    """Static local matrices [4, 4] of the nodes given by `matrix` (column-major in JSON)."""
    return {
        index: np.array(node["matrix"], float).reshape(4, 4).T
        for index, node in enumerate(gltf.get("nodes", []))
        if "matrix" in node
    }


def world_matrices(
    asset: Asset, local: LocalTransforms, parents: np.ndarray, renormalize: bool = True
) -> np.ndarray:
    """World matrices [F, N, 4, 4] of every node: parent world · local, root first
    (renormalize: see `trs_matrices`)."""
    below_roots, (matrices, fixed) = _hierarchy(asset, parents)
    world = trs_matrices(local, renormalize)
    world[:, fixed] = matrices[fixed]
    kernels.compose(world, below_roots, parents)
    return world


def stacked_pose(
    asset: Asset,
    stack: ChannelStack,
    values: Stacked,
    parents: np.ndarray,
    gather: np.ndarray,
    points: np.ndarray,
    whole: bool = False,
    renormalize: bool = True,
    out: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """What `world_matrices` of `stack.local(values)` gives, made row by row and kept only
    as asked (kernels.pose_rows, the same bits): the top 3 × 4 rows of the world matrices of
    the nodes `gather` [R, B, 3, 4], the world positions of the nodes `points` [R, J, 3]
    (written into `out` when given), and when `whole` every world matrix [R, N, 4, 4] (else
    None)."""
    below_roots, fixed = _hierarchy(asset, parents)
    rest = stack.rest
    return kernels.pose_rows(
        (rest.translation[0], rest.rotation[0], rest.scale[0]),
        (values.rotation, values.other),
        stack.sources,
        fixed,
        (below_roots, parents),
        renormalize,
        gather,
        points,
        whole,
        out,
    )


def _hierarchy(
    asset: Asset, parents: np.ndarray
) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """The nodes below the roots in parent-first order [K] of `parents` (by depth), and the
    static `matrix` nodes: (their matrices [N, 4, 4], zero elsewhere; flags [N] bool), once
    per asset and parents."""
    cached = asset.decoded.get("hierarchy")
    if cached is None or not np.array_equal(cached[0], parents):
        levels = depth_levels(parents)
        below_roots = np.concatenate(levels[1:]) if len(levels) > 1 else np.empty(0, np.int64)
        matrices, flags = np.zeros((parents.size, 4, 4)), np.zeros(parents.size, bool)
        for index, matrix in node_matrices(asset.gltf).items():
            matrices[index], flags[index] = matrix, True
        cached = (parents.copy(), below_roots, (matrices, flags))
        asset.decoded["hierarchy"] = cached
    return cached[1], cached[2]


def joint_positions(world: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """World positions [F, J, 3] of the nodes `joints` [J] (the translation columns, taken
    before the joints are gathered: a tenth of the bytes of whole matrices)."""
    return world[:, :, :3, 3][:, joints]


def skin_joints(gltf: dict[str, Any]) -> np.ndarray:
    """Every node that is a joint of some skin, sorted and unique [J]."""
    joints = [j for skin in gltf.get("skins", []) for j in skin.get("joints", [])]
    return distinct(np.array(joints, dtype=np.int64))


def tracked_nodes(gltf: dict[str, Any], chans: list[Channel]) -> np.ndarray:
    """The points the criteria and the joint error look at [J]: every skin joint, plus every
    node the animation drives (so rigid, skin-less animations are measured too)."""
    animated = [c.node for c in chans]
    return distinct(np.concatenate([skin_joints(gltf), np.array(animated, dtype=np.int64)]))


def pose(
    asset: Asset,
    animation: dict[str, Any],
    times: np.ndarray,
    parents: np.ndarray,
    samplers: dict[int, Sampler] | None = None,
) -> np.ndarray:
    """World matrices [F, N, 4, 4] of every node while `animation` plays at `times` [F] s."""
    chans = channels(animation)
    if samplers is None:
        samplers = read_samplers(asset, animation)
    local = local_transforms(asset.gltf, samplers, chans, times)
    return world_matrices(asset, local, parents)


def transform_points(matrices: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points [..., 3] moved by affine matrices [..., 3, 4] (or [..., 4, 4]): A · p + t."""
    x, y, z = points[..., 0:1], points[..., 1:2], points[..., 2:3]
    columns = matrices[..., :3, :]
    return columns[..., 0] * x + columns[..., 1] * y + columns[..., 2] * z + columns[..., 3]


def blend_matrices(
    joints: np.ndarray, weights: np.ndarray, joint_matrices: np.ndarray
) -> np.ndarray:
    """Each vertex's blended skinning matrix [P, V, 3, 4] at P poses: Σ_k weights [V, K] ×
    the joint matrix [P, J, 4, 4] of joints [V, K] (weights used as given)."""
    return np.einsum("vk,pvkij->pvij", weights, joint_matrices[:, joints, :3, :])


DENSE_JOINTS = 8  # skin_vertices: up to this many joints, blend the matrices per vertex


def skin_vertices(
    vertices: np.ndarray, joints: np.ndarray, weights: np.ndarray, joint_matrices: np.ndarray
) -> np.ndarray:
    """Linear blend skinning [T, V, 3] of vertices [T, V, 3] (or [1, V, 3]) with joint
    matrices [T, J, 4, 4] and influences joints, weights [V, K] (a joint listed twice for a
    vertex adds both weights). With at most DENSE_JOINTS joints used, each vertex's matrix
    Σ_k w_k M_k is one [V, J] × [J, 12] product per time and moves the vertex; otherwise joint by
    joint, the vertices it weighs are moved by its matrix (one batched product over the
    times) and added with their weight."""
    times, count = joint_matrices.shape[0], joints.shape[0]
    vertices = np.broadcast_to(vertices, (max(times, vertices.shape[0]), count, 3))
    rows, slots = np.nonzero(weights > 0)
    owners = joints[rows, slots]
    used, column = np.unique(owners, return_inverse=True)
    if 0 < used.size <= DENSE_JOINTS:  # few joints: each vertex's matrix blended by one product
        blend = np.zeros((count, used.size))
        np.add.at(blend, (rows, column), weights[rows, slots])
        stacked = joint_matrices[:, used, :3, :].reshape(times, used.size, 12)
        blended = np.matmul(blend[None], stacked).reshape(times, count, 3, 4)
        moved = np.einsum("tvij,tvj->tvi", blended[..., :3], vertices)
        moved += blended[..., 3]
        return moved
    result = np.zeros((times, count, 3))
    order = np.argsort(owners, kind="stable")
    rows, owners, amounts = rows[order], owners[order], weights[rows, slots][order]
    for start, end in runs(owners):
        members, slot_of = np.unique(rows[start:end], return_inverse=True)
        weight = np.bincount(slot_of, weights=amounts[start:end])
        matrix = joint_matrices[:, owners[start], :3, :]  # [T, 3, 4]
        linear, offset = np.swapaxes(matrix[..., :3], 1, 2), matrix[:, None, :, 3]
        if members.size == count:  # every vertex: no gather, no scatter
            moved = vertices @ linear  # one batched product per joint over the times
            moved += offset
            moved *= weight[:, None]
            result += moved
        else:
            moved = vertices[:, members] @ linear
            moved += offset
            moved *= weight[:, None]
            result[:, members] += moved
    return result


def skin_stacked(blend: np.ndarray, joint_matrices: np.ndarray) -> np.ndarray:
    """Skinned positions [T, V, 3] from a stacked blend H [V, 4B] (float32, H[v, 4b + c] =
    weight(v, b) · (x, y, z, 1)[c]) over B bones with matrices M [T, B, 4, 4], as one float32
    matrix product: p[t, v, i] = Σ_{b,c} H[v, 4b + c] · M_b(t)[i, c]."""
    times, bones = joint_matrices.shape[:2]
    stacked = np.transpose(joint_matrices[..., :3, :4], (1, 3, 0, 2)).reshape(4 * bones, -1)
    product = blend @ stacked.astype(np.float32)
    return np.transpose(product.reshape(-1, times, 3), (1, 0, 2)).astype(np.float64)
