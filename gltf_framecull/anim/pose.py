"""Forward kinematics: local transforms and the node hierarchy → world matrices.

The one FK implementation of the project, batched over frames: the only Python loop is
over the depth levels of the hierarchy.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..gltf.document import Asset
from ..gltf.scene import depth_levels
from .quaternion import quaternion_matrices
from .sample import (
    Channel,
    LocalTransforms,
    Sampler,
    channels,
    local_transforms,
    read_samplers,
)


def trs_matrices(local: LocalTransforms) -> np.ndarray:
    """Local matrices T · R · S [F, N, 4, 4] from translation, rotation and scale."""
    frames, count = local.rotation.shape[:2]
    matrices = np.zeros((frames, count, 4, 4))
    matrices[..., :3, :3] = quaternion_matrices(local.rotation) * local.scale[..., None, :]
    matrices[..., :3, 3] = local.translation
    matrices[..., 3, 3] = 1.0
    return matrices


def node_matrices(gltf: dict[str, Any]) -> dict[int, np.ndarray]:
    """Static local matrices [4, 4] of the nodes given by `matrix` (column-major in JSON)."""
    return {
        index: np.array(node["matrix"], float).reshape(4, 4).T
        for index, node in enumerate(gltf.get("nodes", []))
        if "matrix" in node
    }


def world_matrices(asset: Asset, local: LocalTransforms, parents: np.ndarray) -> np.ndarray:
    """World matrices [F, N, 4, 4] of every node: parent world · local, root first."""
    world = trs_matrices(local)
    for index, matrix in node_matrices(asset.gltf).items():
        world[:, index] = matrix
    for level in depth_levels(parents)[1:]:
        world[:, level] = world[:, parents[level]] @ world[:, level]
    return world


def joint_positions(world: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """World positions [F, J, 3] of the nodes `joints` [J]."""
    return world[:, joints][..., :3, 3]


def skin_joints(gltf: dict[str, Any]) -> np.ndarray:
    """Every node that is a joint of some skin, sorted and unique [J]."""
    joints = [j for skin in gltf.get("skins", []) for j in skin.get("joints", [])]
    return np.unique(np.array(joints, dtype=np.int64))


def tracked_nodes(gltf: dict[str, Any], chans: list[Channel]) -> np.ndarray:
    """The points the criteria and the joint error look at [J]: every skin joint, plus every
    node the animation drives (so rigid, skin-less animations are measured too)."""
    animated = [c.node for c in chans]
    return np.union1d(skin_joints(gltf), np.array(animated, dtype=np.int64))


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
