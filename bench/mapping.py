"""A peer's output mapped back to its original (animations by name; nodes by name and
nearest named ancestor, then by other rules; morph weights by target count; a quantized
mesh's dequantization transform left out), and its animation error posed on the original's
skeleton, meshes and probe points."""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from typing import Any

import numpy as np
from inputs import Original

from gltf_framecull.anim.pose import world_matrices
from gltf_framecull.anim.sample import channels, read_samplers, sample
from gltf_framecull.anim.stack import LocalTransforms, rest_transforms
from gltf_framecull.gltf.document import Asset
from gltf_framecull.measure.metrics import evaluation_times
from gltf_framecull.measure.probes import Probes, probe_positions

ROWS_TIMES_PROBES = 1 << 19  # times × probe points posed at once by the mapped measure


def _positions(original: Original, local: LocalTransforms) -> np.ndarray:
    """Probe positions [T, P, 3] of the original's skeleton and meshes posed by `local`."""
    world = world_matrices(original.asset, local, original.parents)
    return probe_positions(original.probes, world, local.weights)


def _assign(local: LocalTransforms, node: int, path: str, value: np.ndarray) -> None:
    if path == "weights":
        local.weights[node] = value
    else:
        getattr(local, path)[:, node] = value


def _local(rest: LocalTransforms, rows: int) -> LocalTransforms:
    return LocalTransforms(
        np.repeat(rest.translation, rows, axis=0),
        np.repeat(rest.rotation, rows, axis=0),
        np.repeat(rest.scale, rows, axis=0),
    )


def _chunks(times: np.ndarray, probes: Probes) -> Iterable[np.ndarray]:
    step = max(1, ROWS_TIMES_PROBES // max(probes.count, 1))
    for start in range(0, times.size, step):
        yield times[start : start + step]


def _names(items: list[dict[str, Any]]) -> list[str | None]:
    return [item.get("name") or None for item in items]


def _parent_list(nodes: list[dict[str, Any]]) -> list[int]:
    parents = [-1] * len(nodes)
    for index, node in enumerate(nodes):
        for child in node.get("children", []):
            if 0 <= child < len(nodes):
                parents[child] = index
    return parents


def _named_ancestor(nodes: list[dict[str, Any]], parents: list[int], index: int) -> str | None:
    parent = parents[index]
    while parent >= 0 and not nodes[parent].get("name"):
        parent = parents[parent]
    return nodes[parent].get("name") if parent >= 0 else None


def match_nodes(original: dict[str, Any], output: dict[str, Any]) -> dict[int, int]:
    """Original node → output node: by (name, nearest named ancestor's name) in order of
    appearance, then by name alone where unique, then by position in the skins' joint lists,
    then (same node count only) by index for unnamed nodes."""
    o_nodes, p_nodes = original.get("nodes", []), output.get("nodes", [])
    o_parents, p_parents = _parent_list(o_nodes), _parent_list(p_nodes)
    mapping: dict[int, int] = {}
    used: set[int] = set()

    def pair(o: int, p: int) -> None:
        if o not in mapping and p not in used:
            mapping[o] = p
            used.add(p)

    def groups(nodes: list[dict[str, Any]], parents: list[int]) -> dict[tuple, list[int]]:
        found: dict[tuple, list[int]] = {}
        for index, node in enumerate(nodes):
            if node.get("name"):
                key = (node["name"], _named_ancestor(nodes, parents, index))
                found.setdefault(key, []).append(index)
        return found

    p_groups = groups(p_nodes, p_parents)
    for key, members in groups(o_nodes, o_parents).items():
        for o, p in zip(members, p_groups.get(key, []), strict=False):
            pair(o, p)
    o_left = Counter(n.get("name") for i, n in enumerate(o_nodes) if i not in mapping)
    p_left = Counter(n.get("name") for i, n in enumerate(p_nodes) if i not in used)
    p_by_name = {n.get("name"): i for i, n in enumerate(p_nodes) if i not in used}
    for o, node in enumerate(o_nodes):
        name = node.get("name")
        if o not in mapping and name and o_left[name] == 1 and p_left[name] == 1:
            pair(o, p_by_name[name])
    for o_skin, p_skin in zip(original.get("skins", []), output.get("skins", []), strict=False):
        if len(o_skin["joints"]) == len(p_skin["joints"]):
            for o, p in zip(o_skin["joints"], p_skin["joints"], strict=True):
                pair(o, p)
    if len(o_nodes) == len(p_nodes):
        for index, node in enumerate(p_nodes):
            if not node.get("name") and not o_nodes[index].get("name"):
                pair(index, index)
    return mapping


def _target_count(gltf: dict[str, Any], node: dict[str, Any]) -> int:
    """Morph targets of the node's mesh (0 without a mesh)."""
    if "mesh" not in node:
        return 0
    return max(len(p.get("targets", [])) for p in gltf["meshes"][node["mesh"]]["primitives"])


def match_morph_nodes(
    original: dict[str, Any], output: dict[str, Any], nodes: dict[int, int]
) -> dict[int, int]:
    """Output node → original node for the morph weights of meshes the output moved to a
    node of its own (gltfpack moves a quantized mesh to a new unnamed node, with its
    dequantization transform, and leaves the named node empty): an unmatched output node
    whose mesh has n > 0 targets goes to the one original node with a mesh of n targets
    whose matched output node has no mesh, when there is exactly one."""
    o_nodes, p_nodes = original.get("nodes", []), output.get("nodes", [])
    matched = set(nodes.values())
    found = {}
    for p, node in enumerate(p_nodes):
        count = _target_count(output, node)
        if p in matched or count == 0:
            continue
        candidates = [
            o
            for o, o_node in enumerate(o_nodes)
            if _target_count(original, o_node) == count
            and (o not in nodes or "mesh" not in p_nodes[nodes[o]])
        ]
        if len(candidates) == 1:
            found[p] = candidates[0]
    return found


FLOAT = 5126  # componentType


def _trs_animated(gltf: dict[str, Any]) -> set[int]:
    """Nodes whose translation, rotation or scale some channel animates."""
    return {
        c["target"]["node"]
        for animation in gltf.get("animations", [])
        for c in animation.get("channels", [])
        if c["target"].get("path") != "weights" and "node" in c["target"]
    }


def quantized_leaves(output: dict[str, Any]) -> set[int]:
    """Output nodes whose transform may hold a mesh's dequantization (gltf-transform quantize
    multiplies it into the matrix of a mesh node that has no children and no animated TRS):
    such nodes, with a mesh whose positions are integers. Their transform is geometry, not
    animation: for those the original did not animate either, the original's is kept."""
    animated = _trs_animated(output)
    accessors, found = output.get("accessors", []), set()
    for index, node in enumerate(output.get("nodes", [])):
        if "mesh" not in node or node.get("children") or index in animated:
            continue
        primitives = output["meshes"][node["mesh"]]["primitives"]
        positions = [p["attributes"].get("POSITION") for p in primitives]
        if any(i is not None and accessors[i]["componentType"] != FLOAT for i in positions):
            found.add(index)
    return found


def match_animations(original: dict[str, Any], output: dict[str, Any]) -> dict[int, int]:
    """Original animation → output animation: the k-th of a name to the k-th of that name
    (unnamed ones count as one name)."""
    o_names, p_names = _names(original.get("animations", [])), _names(output.get("animations", []))
    p_by_name: dict[str | None, list[int]] = {}
    for index, name in enumerate(p_names):
        p_by_name.setdefault(name, []).append(index)
    seen: Counter[str | None] = Counter()
    mapping = {}
    for index, name in enumerate(o_names):
        candidates = p_by_name.get(name, [])
        if seen[name] < len(candidates):
            mapping[index] = candidates[seen[name]]
        seen[name] += 1
    return mapping


def _span(asset: Asset, animation: dict[str, Any]) -> tuple[float, float]:
    times = [s.times for s in read_samplers(asset, animation).values()]
    return float(min(t[0] for t in times)), float(max(t[-1] for t in times))


def _posed_rest(
    original: dict[str, Any], output: dict[str, Any], nodes: dict[int, int]
) -> LocalTransforms:
    """The rest transforms the original is posed from: the output's rest values of the
    matched nodes (except a mesh's dequantization: `quantized_leaves`), the original's of
    the others."""
    base, p_rest = rest_transforms(original), rest_transforms(output)
    dequantizing, o_animated = quantized_leaves(output), _trs_animated(original)
    for o, p in nodes.items():
        if p in dequantizing and o not in o_animated:
            continue
        base.translation[0, o] = p_rest.translation[0, p]
        base.rotation[0, o] = p_rest.rotation[0, p]
        base.scale[0, o] = p_rest.scale[0, p]
    return base


def mapped_error(original: Original, output: Asset, notes: list[str]) -> float | None:
    """The animation error of a file whose nodes and animations may be renumbered: the
    original's skeleton and meshes, posed by the output's local transforms of the nodes with
    the same names (output rest values, overridden by the output's animation channels),
    against the original's own animation, at the original's frames and midpoints."""
    o_gltf, p_gltf = original.asset.gltf, output.gltf
    nodes = match_nodes(o_gltf, p_gltf)
    back = {p: o for o, p in nodes.items()}
    morph_back = match_morph_nodes(o_gltf, p_gltf, nodes)
    animations = match_animations(o_gltf, p_gltf)
    base = _posed_rest(o_gltf, p_gltf, nodes)
    o_rest = rest_transforms(o_gltf)
    worst, lost, unmatched, durations = 0.0, [], set(), []
    for index in original.measured:
        o_animation = o_gltf["animations"][index]
        o_chans = channels(o_animation)
        unmatched |= {c.node for c in o_chans if c.node not in nodes}
        if index not in animations:
            lost.append(o_animation.get("name") or f"#{index}")
            continue
        p_animation = p_gltf["animations"][animations[index]]
        p_chans = [
            c
            for c in channels(p_animation)
            if c.node in back or (c.path == "weights" and c.node in morph_back)
        ]
        p_samplers = read_samplers(output, p_animation)
        o_samplers = read_samplers(original.asset, o_animation)
        o_span, p_span = _span(original.asset, o_animation), _span(output, p_animation)
        if max(abs(o_span[0] - p_span[0]), abs(o_span[1] - p_span[1])) > 1e-4:
            durations.append(
                f"{o_span[0]:.4g}-{o_span[1]:.4g} s → {p_span[0]:.4g}-{p_span[1]:.4g} s"
            )
        for t in _chunks(evaluation_times(original.asset, index), original.probes):
            reference, posed = _local(o_rest, t.size), _local(base, t.size)
            for c in o_chans:
                value = sample(o_samplers[c.sampler], t)
                _assign(reference, c.node, c.path, value)
                if c.node not in nodes:  # a node the output lost keeps the original's values
                    _assign(posed, c.node, c.path, value)
            for c in p_chans:
                o = back[c.node] if c.node in back else morph_back[c.node]
                _assign(posed, o, c.path, sample(p_samplers[c.sampler], t))
            a = _positions(original, reference)
            b = _positions(original, posed)
            worst = max(worst, float(np.linalg.norm(a - b, axis=-1).max(initial=0.0)))
    if lost:
        notes.append(f"{len(lost)} animation(s) missing: {', '.join(lost[:3])}")
    if unmatched:
        notes.append(f"{len(unmatched)} animated node(s) not found (error incomplete)")
    if durations:
        shown = "; ".join(sorted(set(durations))[:2])
        notes.append(f"{len(durations)} clip span(s) changed, e.g. {shown}")
    return None if lost or unmatched else worst
