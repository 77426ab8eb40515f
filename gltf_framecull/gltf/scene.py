"""The node hierarchy of a glTF document (glTF 2.0 §3.5.3): parents, depth levels,
breadth-first order, subtrees and the nodes the animations drive. Node indices are those of
`gltf["nodes"]`; reads the JSON only (depends on `document` alone).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .document import Asset, AssetError


def node_parents(asset: Asset) -> np.ndarray:
    """Parent index of every node [N] (-1 for roots). Rejects shared children and cycles."""
    nodes = asset.gltf.get("nodes", [])
    parents = np.full(len(nodes), -1, dtype=np.int64)
    for index, node in enumerate(nodes):
        for child in node.get("children", []):
            if not 0 <= child < len(nodes) or parents[child] != -1 or child == index:
                where = f"/nodes/{index}/children"
                raise AssetError(asset.path, f"child {child} is invalid or shared", where)
            parents[child] = index
    depth_levels(parents, asset)
    return parents


def node_depths(parents: np.ndarray) -> np.ndarray:
    """Depth of every node [N] (0 for roots), -1 for nodes on a cycle: pointer jumping,
    O(N log N) vectorized (a chain of 100,000 nodes takes 17 passes)."""
    depth = (parents >= 0).astype(np.int64)  # steps from each node to `ancestor`
    ancestor = parents.astype(np.int64, copy=True)
    for _ in range(max(1, int(parents.size).bit_length() + 1)):
        climbing = np.flatnonzero(ancestor >= 0)
        if not climbing.size:
            break
        above = ancestor[climbing]
        depth[climbing] += depth[above]
        ancestor[climbing] = ancestor[above]
    depth[ancestor >= 0] = -1  # never reached a root: a cycle
    return depth


def depth_levels(parents: np.ndarray, asset: Asset | None = None) -> list[np.ndarray]:
    """Node indices grouped by depth: level 0 the roots, level d children of level d-1."""
    depth = node_depths(parents)
    if np.any(depth < 0):
        where = asset.path if asset else "hierarchy"
        raise AssetError(where, "the node hierarchy has a cycle", "/nodes")
    if not depth.size:
        return []
    order = np.argsort(depth, kind="stable")
    ends = np.cumsum(np.bincount(depth))
    starts = np.concatenate([[0], ends[:-1]]).astype(np.int64)
    return [order[a:b] for a, b in zip(starts.tolist(), ends.tolist(), strict=True) if b > a]


def breadth_first(nodes: list[dict[str, Any]]) -> list[int]:
    """Node indices, every parent before its children."""
    children = {c for n in nodes for c in n.get("children", [])}
    order = [i for i in range(len(nodes)) if i not in children]
    for index in order:
        order.extend(nodes[index].get("children", []))
    return order


def subtree(gltf: dict[str, Any], roots: set[int]) -> set[int]:
    """`roots` and all their descendants."""
    nodes, found, stack = gltf.get("nodes", []), set(), list(roots)
    while stack:
        index = stack.pop()
        if index not in found:
            found.add(index)
            stack.extend(nodes[index].get("children", []))
    return found


def animation_targets(animation: dict[str, Any]) -> set[tuple[int, str]]:
    """(node, path) of every channel of one animation that targets a node."""
    return {
        (c["target"]["node"], c["target"].get("path"))
        for c in animation.get("channels", [])
        if "node" in c.get("target", {})
    }


def animated_targets(gltf: dict[str, Any], skip: int | None = None) -> set[tuple[int, str]]:
    """(node, path) of every animation channel that targets a node, over every animation
    but number `skip`."""
    found: set[tuple[int, str]] = set()
    for i, animation in enumerate(gltf.get("animations", [])):
        if i != skip:
            found |= animation_targets(animation)
    return found


def animated_nodes(gltf: dict[str, Any], path: str | None = None) -> set[int]:
    """Nodes that some animation channel targets (on `path` only, when given)."""
    return {node for node, p in animated_targets(gltf) if path is None or p == path}


def chain_maxima(nodes: list[dict[str, Any]], own: np.ndarray) -> np.ndarray:
    """[N]: for each node n, the largest sum of `own` [N] (int) over the nodes of any
    root-to-leaf chain through n (at least 1)."""
    above = np.zeros(len(nodes), dtype=np.int64)  # sum of `own` on the path root..n, n included
    below = np.zeros(len(nodes), dtype=np.int64)  # largest sum on a path n..leaf, n excluded
    parents = {c: p for p, n in enumerate(nodes) for c in n.get("children", [])}
    order = breadth_first(nodes)
    for index in order:
        above[index] = own[index] + (above[parents[index]] if index in parents else 0)
    for index in reversed(order):
        children = nodes[index].get("children", [])
        below[index] = max((own[c] + below[c] for c in children), default=0)
    return np.maximum(above + below, 1)


def input_counts(gltf: dict[str, Any], index: int) -> list[int]:
    """The key counts of animation `index`'s samplers, as their input accessors' `count`
    says in the JSON (a sampler whose input or count is not one counts 0)."""
    accessors, counts = gltf.get("accessors", []), []
    animation = gltf.get("animations", [])[index]
    for sampler in animation.get("samplers", []) if isinstance(animation, dict) else []:
        source = sampler.get("input") if isinstance(sampler, dict) else None
        known = isinstance(source, int) and 0 <= source < len(accessors)
        accessor = accessors[source] if known else None
        count = accessor.get("count") if isinstance(accessor, dict) else 0
        counts.append(count if isinstance(count, int) else 0)
    return counts
