"""The points that bound the error of every vertex, and the virtual points of bare nodes.

Linear blend skinning moves a vertex v (mesh space) to Σ_k w_k · J_k · v, with J_k the joint
matrix world(joint_k) · inverseBind_k. Between the original (J_k) and the result (J'_k) the
vertex moves by

    e(v) = Σ_k w_k · D_k · v,   D_k = J'_k − J_k  (an affine map),

so |e(v)| ≤ Σ_k w_k |D_k v| ≤ S · max_k |D_k v| with S = Σ_k w_k (1 for normalized weights).
|D_k v| is a convex function of v, and the largest value of a convex function over a point
set is reached on a vertex of the set's convex hull. So the error of every vertex that joint
k influences is at most S_k times the largest |D_k h| over the hull vertices h of that set:
`joint_hull_points` gives those points, each attached to its joint alone with the weight S_k
(the largest weight sum among the vertices the joint influences). The bound is exact for a
vertex weighted to one joint alone at a hull vertex, and conservative where weights blend.
A mesh without a skin moves by one affine map (its node's world matrix): the hull of its
vertices bounds all of them exactly. Meshes whose morph targets are animated or weighted are
measured on every vertex (`build_probes`), since their points move with the weights;
vertices equal in position, morph offsets and influences are measured once
(`distinct_morphing`).

Virtual points (after ACL's) stand for what has no geometry to measure: a node without a
mesh whose subtree holds no measured vertex (a bone end, an attachment point, a camera, a
light). Its origin and three points along its axes at the reach of what hangs below it (the
rest distance to its farthest descendant), so a rotation of a node with something below it
is never invisible; a leaf has its origin only, unless it carries a camera or a light
(then VIRTUAL_DISTANCE_REL of the model size).
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ..anim.pose import runs
from ..anim.sample import distinct
from ..gltf.scene import depth_levels

if TYPE_CHECKING:
    from .probes import MeshPoints

VIRTUAL_DISTANCE_REL = 0.02  # a camera's or light's axes: of the model's rest diagonal
# Hulls from this many points of one skin (vertex-joint pairs) or one rigid mesh. Importing
# Qhull (scipy.spatial) alone takes 0.25-0.4 s; measured on the largest skins we have, the
# evaluation of the points a hull drops costs less: Adventurer (25,803 pairs: 6,448 points,
# 2,144 hulled) and the 100-joint × 10,000-frame clip (4,013 points, 1,680 hulled, when
# hulled) ran no faster with hulls even with Qhull already imported, and wrote the same
# bytes. The bound is the same either way: hulls only drop interior points.
HULL_FROM_POINTS = 100_000
FLAT_REL = 1e-9  # a point set thinner than this × its extent is flat (hull in its plane)


def hull_indices(points: np.ndarray) -> np.ndarray:
    """Indices [H] of the points [V, 3] that are vertices of their convex hull (every
    extreme point: the maximum of any convex function over the points is at one of them).
    Flat or collinear sets are hulled in their own plane or line; where Qhull cannot
    decide, every point is kept."""
    from scipy.spatial import ConvexHull, QhullError  # 0.4 s to import: only when measuring

    count = points.shape[0]
    if count <= 4:
        return np.arange(count)
    centred = points - points.mean(axis=0)
    _, singular, axes = np.linalg.svd(centred, full_matrices=False)
    extent = singular[0]
    if extent <= 0.0:
        return np.arange(1)
    rank = int(np.sum(singular > FLAT_REL * extent))
    if rank == 1:
        along = centred @ axes[0]
        return distinct([int(np.argmin(along)), int(np.argmax(along))])
    try:
        hull = ConvexHull(centred @ axes[:rank].T)
    except QhullError:
        return np.arange(count)
    return np.sort(hull.vertices)


def distinct_points(points: np.ndarray) -> np.ndarray:
    """Indices [U], in order, of the first of each distinct row of points [V, C] (seams,
    welds)."""
    return np.sort(np.unique(points, axis=0, return_index=True)[1])


def extreme_points(points: np.ndarray, hull: bool) -> np.ndarray:
    """Indices of points [V, 3] that include every vertex of their convex hull: the hull
    vertices (`hull_indices`) or, when hulls do not pay, every distinct point."""
    return hull_indices(points) if hull else distinct_points(points)


def joint_hull_sets(
    joints: np.ndarray, weights: np.ndarray, positions: np.ndarray, joint_count: int
) -> list[tuple[int, np.ndarray, float]]:
    """Per joint k of a skin that some vertex weighs (w > 0): (k, points [H, 3] among the
    vertices it influences that include all their hull vertices (`extreme_points`), S_k the
    largest weight sum among them). joints, weights: [V, K] influences; positions [V, 3] in
    mesh space."""
    sums = weights.sum(axis=1)
    used = weights > 0
    rows = np.repeat(np.arange(joints.shape[0]), joints.shape[1])[used.ravel()]
    owners = joints.ravel()[used.ravel()]
    valid = (owners >= 0) & (owners < joint_count)
    rows, owners = rows[valid], owners[valid]
    order = np.argsort(owners, kind="stable")
    rows, owners = rows[order], owners[order]
    found, hulled = [], owners.size >= HULL_FROM_POINTS
    for start, end in runs(owners):
        members = distinct(rows[start:end])
        kept = members[extreme_points(positions[members], hulled)]
        found.append((int(owners[start]), positions[kept], float(sums[members].max())))
    return found


def distinct_morphing(meshes: list[MeshPoints]) -> list[MeshPoints]:
    """The morphing primitives of one node (one skin, as many targets) as one point set, each
    distinct vertex once: vertices equal in position, morph offsets and influences (copies
    at UV seams and hard edges) move alike at every instant, so one measures them all."""
    groups: dict[tuple, list[MeshPoints]] = {}
    for mesh in meshes:
        groups.setdefault((mesh.node, mesh.skin, mesh.morph_deltas.shape[0]), []).append(mesh)
    found = []
    for group in groups.values():
        positions = np.concatenate([m.positions for m in group])
        deltas = np.concatenate([m.morph_deltas for m in group], axis=1)  # [M, V, 3]
        columns = [positions, np.swapaxes(deltas, 0, 1).reshape(positions.shape[0], -1)]
        joints = weights = None
        if group[0].skin is not None:
            joints, weights = stacked_influences(group)
            columns += [joints, weights]
        keep = distinct_points(np.concatenate(columns, axis=1))
        first, many = group[0], len(group) > 1
        found.append(
            replace(
                first,
                mesh=-1 if many else first.mesh,
                primitive=-1 if many else first.primitive,
                positions=positions[keep],
                morph_deltas=deltas[:, keep],
                joints=None if joints is None else joints[keep],
                weights=None if weights is None else weights[keep],
            )
        )
    return found


def stacked_influences(meshes: list[MeshPoints]) -> tuple[np.ndarray, np.ndarray]:
    """The skin influences of meshes of one skin, one under the other: joints and weights
    [ΣV, K], K the most any of them has (the others padded with zero weights)."""
    width = max(m.joints.shape[1] for m in meshes)
    pad = [((0, 0), (0, width - m.joints.shape[1])) for m in meshes]
    joints = np.concatenate([np.pad(m.joints, p) for m, p in zip(meshes, pad, strict=True)])
    weights = np.concatenate([np.pad(m.weights, p) for m, p in zip(meshes, pad, strict=True)])
    return joints, weights


def reach_below(parents: np.ndarray, rest_world: np.ndarray) -> np.ndarray:
    """[N] for every node an upper bound of the rest distance from its origin to any of its
    descendants' origins (scene units; 0 for a leaf): the largest over its children c of
    |o_c − o_n| + reach(c), by one pass from the deepest level up."""
    origins = rest_world[:, :3, 3]
    reach = np.zeros(parents.size)
    for level in reversed(depth_levels(parents)):
        children = level[parents[level] >= 0]
        if not children.size:
            continue
        up = parents[children]
        step = np.linalg.norm(origins[children] - origins[up], axis=1) + reach[children]
        np.maximum.at(reach, up, step)
    return reach


def below_mask(parents: np.ndarray, marked: np.ndarray) -> np.ndarray:
    """[N] bool: the node or one of its descendants is marked ([N] bool)."""
    found = marked.copy()
    for level in reversed(depth_levels(parents)):
        children = level[parents[level] >= 0]
        np.logical_or.at(found, parents[children], found[children])
    return found


def carries_something(node: dict[str, Any]) -> bool:
    """A node whose own orientation is seen with no geometry: a camera or a light."""
    return "camera" in node or "KHR_lights_punctual" in node.get("extensions", {})


def virtual_offsets(
    gltf: dict[str, Any],
    nodes: np.ndarray,
    reach: np.ndarray,
    rest_world: np.ndarray,
    model_size: float,
) -> np.ndarray:
    """[B, 4, 3] node-local points of the bare `nodes`: the origin and one point along each
    local axis at the node's reach (below its own rest scale), VIRTUAL_DISTANCE_REL × the
    model size for a camera or light leaf, the origin alone for any other leaf."""
    offsets = np.zeros((nodes.size, 4, 3))
    if not nodes.size:
        return offsets
    distance = reach[nodes].copy()
    lit = np.array([carries_something(gltf["nodes"][int(n)]) for n in nodes], dtype=bool)
    distance[(distance <= 0) & lit] = VIRTUAL_DISTANCE_REL * model_size
    scale = np.cbrt(np.abs(np.linalg.det(rest_world[nodes, :3, :3])))
    scale = np.where(scale > 1e-12, scale, 1.0)
    offsets[:, 1:, :] = np.eye(3)[None] * (distance / scale)[:, None, None]
    return offsets
