"""Errors of a result against the original, measured the way a runtime plays the files.

Both assets are evaluated with the project's one sampler (`animation.sample`) and one FK
(`skeleton.pose`): the original's animation and the written file's animation with the same
index, at every frame of the original and at the midpoint between consecutive frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .animation import channels, frame_grid, midpoints, read_samplers
from .io import Asset
from .skeleton import joint_positions, node_parents, pose, tracked_nodes


@dataclass(frozen=True)
class JointError:
    """Joint-position error of one animation, scene units.

    times: [T] the original frames and their midpoints (s); per_time: [T] the largest
    distance over the tracked joints at each time; maximum: its largest value.
    """

    times: np.ndarray
    per_time: np.ndarray
    maximum: float


def evaluation_times(asset: Asset, animation_index: int) -> np.ndarray:
    """The original frames of an animation and the midpoints between them [2F − 1] (s)."""
    animation = asset.gltf["animations"][animation_index]
    return midpoints(frame_grid([s.times for s in read_samplers(asset, animation).values()]))


def joint_error(original: Asset, result: Asset, animation_index: int) -> JointError:
    """Largest world-position distance of the tracked joints between the two files."""
    times = evaluation_times(original, animation_index)
    positions = []
    for asset in (original, result):
        animation = asset.gltf["animations"][animation_index]
        nodes = tracked_nodes(original.gltf, channels(original.gltf["animations"][animation_index]))
        world = pose(asset, animation, times, node_parents(asset))
        positions.append(joint_positions(world, nodes))
    distance = np.linalg.norm(positions[0] - positions[1], axis=-1)
    per_time = distance.max(axis=1) if distance.size else np.zeros(times.size)
    return JointError(times, per_time, float(per_time.max(initial=0.0)))
