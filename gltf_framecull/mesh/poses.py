"""The poses skinned primitives are measured at: the most bent frames of the animations, and
each skin's joint matrices there."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..anim.pose import skin_joints, world_matrices
from ..anim.quaternion import normalize
from ..anim.sample import channels, frame_grid, read_samplers
from ..anim.stack import LocalTransforms, local_transforms, rest_transforms
from ..gltf.document import Asset
from ..measure.probes import skin_data

POSES = 4  # animated poses skinned primitives are measured at (the most bent frames)


def animated_poses(
    asset: Asset, parents: np.ndarray, animations: list[int], count: int = POSES
) -> np.ndarray:
    """Every node's world matrix [P, N, 4, 4] at the P ≤ count most bent frames of the given
    animations: per animation the frame whose skin joints turn farthest, in total, from
    their rest rotations; then those frames, most bent first. Skinned primitives are
    measured there (`decimate_asset`)."""
    gltf = asset.gltf
    rest = rest_transforms(gltf)
    joints = skin_joints(gltf)
    if not joints.size or not animations:
        return np.zeros((0, len(gltf.get("nodes", [])), 4, 4))
    unit = normalize(rest.rotation[0, joints])
    found = []
    for index in animations:
        animation = gltf["animations"][index]
        samplers = read_samplers(asset, animation)
        frames = frame_grid([s.times for s in samplers.values()])
        local = local_transforms(gltf, samplers, channels(animation), frames)
        turned = normalize(local.rotation[:, joints])
        cosine = np.clip(np.abs(np.einsum("fjc,jc->fj", turned, unit)), 0.0, 1.0)
        bend = (2 * np.arccos(cosine)).sum(axis=1)
        frame = int(np.argmax(bend))
        found.append((float(bend[frame]), index, local, frame))
    found.sort(key=lambda f: -f[0])
    chosen = found[:count]
    local = LocalTransforms(
        np.concatenate([f[2].translation[f[3] : f[3] + 1] for f in chosen]),
        np.concatenate([f[2].rotation[f[3] : f[3] + 1] for f in chosen]),
        np.concatenate([f[2].scale[f[3] : f[3] + 1] for f in chosen]),
    )
    return world_matrices(asset, local, parents)


def mesh_skins(gltf: dict[str, Any]) -> dict[int, int]:
    """The skin each mesh is drawn with (the first node that skins it)."""
    found: dict[int, int] = {}
    for node in gltf.get("nodes", []):
        if "mesh" in node and "skin" in node:
            found.setdefault(node["mesh"], node["skin"])
    return found


def skin_matrices(asset: Asset, world: np.ndarray, skins: set[int]) -> dict[int, np.ndarray]:
    """Joint matrices [P, J, 4, 4] of each of the `skins` given every node's world matrix
    [P, N, 4, 4] at P poses (world(joint) · inverseBind). Raises AssetError or ValueError
    when a skin cannot be read."""
    inverse_binds, joints = skin_data(asset)
    return {s: world[:, joints[s]] @ inverse_binds[s] for s in skins}
