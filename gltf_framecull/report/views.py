"""Posing the animated meshes for the report's images: every vertex at a given time, seen
from the front (+Z, glTF's front) with Lambert light.

The project's own sampling, FK and skinning (`anim.sample`, `anim.pose`, `measure.probes`),
as the metrics use them; plain numpy, no matplotlib.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..anim.pose import world_matrices
from ..anim.sample import channels, read_samplers
from ..anim.stack import local_transforms, rest_transforms
from ..gltf.document import Asset
from ..gltf.primitives import read_triangles
from ..gltf.scene import node_parents
from ..measure.probes import Probes, build_probes, probe_positions

LIGHT = np.array([-0.35, 0.55, 1.0]) / np.linalg.norm([-0.35, 0.55, 1.0])  # from the viewer


@dataclass(frozen=True, eq=False)
class MeshView:
    """Every vertex of the animated meshes as probes (no subsampling, no virtual points),
    their triangles [T, 3] indexing the rows of `probe_positions(probes, ...)`, and the
    primitive each run of rows comes from: parts[i] = (node, primitive index, vertices)."""

    probes: Probes
    triangles: np.ndarray
    parts: tuple[tuple[int, int, int], ...]


def mesh_view(asset: Asset, model_size: float) -> MeshView:
    """The animated meshes of `asset` in full: skinned ones, and rigid ones under animated
    nodes (the meshes `build_probes` measures, every vertex as drawn)."""
    rest = world_matrices(asset, rest_transforms(asset.gltf), node_parents(asset))[0]
    probes = build_probes(asset, rest, model_size, cover=False)
    probes = replace(
        probes, virtual_nodes=np.zeros(0, np.int64), virtual_offsets=np.zeros((0, 4, 3))
    )
    triangles, parts, start = [], [], 0
    for points in probes.static_meshes() + probes.morphed_meshes():  # probe_positions' order
        count, index = points.positions.shape[0], points.primitive
        spec = asset.gltf["meshes"][points.mesh]["primitives"][index]
        triangles.append(read_triangles(asset, spec, count) + start)
        parts.append((points.node, index, count))
        start += count
    tris = np.concatenate(triangles) if triangles else np.zeros((0, 3), np.int64)
    return MeshView(probes, tris, tuple(parts))


def meshes_at(view: MeshView, asset: Asset, times: dict[int, float]) -> dict[int, np.ndarray]:
    """World positions [V, 3] of every vertex of `view` at one time per animation
    ({animation index: t in s}) of `asset`: the project's sampler, FK and skinning, as in
    metrics. Without morphing meshes, all animations are skinned in one product."""
    parents, worlds, weights = node_parents(asset), [], []
    for index, t in times.items():
        animation = asset.gltf["animations"][index]
        local = local_transforms(
            asset.gltf, read_samplers(asset, animation), channels(animation), np.array([t])
        )
        worlds.append(world_matrices(asset, local, parents))
        weights.append(local.weights)
    if not worlds:
        return {}
    if view.probes.morphed_meshes():
        positions = [
            probe_positions(view.probes, w, m)[0] for w, m in zip(worlds, weights, strict=True)
        ]
    else:
        positions = list(probe_positions(view.probes, np.concatenate(worlds), {}))
    return dict(zip(times, positions, strict=True))


def front_view(points: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, ...]:
    """The mesh seen from +Z (orthographic onto X/Y), far triangles first (painter's
    order): corners [T, 3, 2], Lambert light per corner [T, 3] from smooth vertex normals
    (two-sided), and the order [T] of the triangles drawn."""
    corners = points[triangles]  # [T, 3, 3]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    corner_of = triangles.ravel()  # each vertex's normal: the sum over its triangles
    vertex_normals = np.stack(
        [
            np.bincount(corner_of, np.repeat(normals[:, c], 3), minlength=points.shape[0])
            for c in range(3)
        ],
        axis=1,
    ).astype(float)
    length = np.linalg.norm(vertex_normals, axis=1, keepdims=True)
    vertex_normals /= np.where(length > 0, length, 1.0)
    light = np.abs(vertex_normals @ LIGHT)[triangles]  # [T, 3]
    order = np.argsort(corners[:, :, 2].mean(axis=1), kind="stable")
    return corners[order, :, :2], light[order], order


def shading(light: np.ndarray) -> np.ndarray:
    """Brightness factor of a colour under Lambert light in [0, 1]: ambient plus diffuse."""
    return 0.38 + 0.62 * light
