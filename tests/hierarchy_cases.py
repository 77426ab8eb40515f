"""Hand-built node hierarchies for the lever-arm tests: any parent array as a GLB with one
animated node and a triangle mesh below it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gltf_framecull.gltf.document import glb_bytes

TRIANGLE = [(0.0, 0.0, 0.0), (0.01, 0.0, 0.0), (0.0, 0.01, 0.0)]


def hierarchy_glb(
    path: Path, parents: np.ndarray, animated: int, mesh_node: int, step: float = 0.01
) -> Path:
    """A GLB whose nodes have the given parents ([N], -1 for roots), each translated by
    (step, 0, 0) from its parent; node `animated` turns about z through 5 keys (0°, 10°,
    20°, 30°, 20°) and node `mesh_node` draws one small triangle."""
    count = parents.size
    children: list[list[int]] = [[] for _ in range(count)]
    for child in np.flatnonzero(parents >= 0).tolist():
        children[int(parents[child])].append(child)
    nodes = []
    for index in range(count):
        node: dict = {"translation": [step, 0.0, 0.0]}
        if children[index]:
            node["children"] = children[index]
        nodes.append(node)
    nodes[mesh_node]["mesh"] = 0
    angles = np.radians([0.0, 10.0, 20.0, 30.0, 20.0])
    times = np.arange(5, dtype=np.float32) / 4
    quats = np.stack(
        [np.zeros(5), np.zeros(5), np.sin(angles / 2), np.cos(angles / 2)], axis=1
    ).astype(np.float32)
    positions = np.array(TRIANGLE, dtype=np.float32)
    binary = positions.tobytes() + times.tobytes() + quats.tobytes()
    accessors = [
        {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
         "min": [0.0, 0.0, 0.0], "max": [0.01, 0.01, 0.0]},
        {"bufferView": 1, "componentType": 5126, "count": 5, "type": "SCALAR",
         "min": [0.0], "max": [1.0]},
        {"bufferView": 2, "componentType": 5126, "count": 5, "type": "VEC4"},
    ]  # fmt: skip
    doc = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": np.flatnonzero(parents < 0).tolist()}],
        "nodes": nodes,
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "buffers": [{"byteLength": len(binary)}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 36},
            {"buffer": 0, "byteOffset": 36, "byteLength": 20},
            {"buffer": 0, "byteOffset": 56, "byteLength": 80},
        ],
        "accessors": accessors,
        "animations": [
            {
                "samplers": [{"input": 1, "output": 2}],
                "channels": [{"sampler": 0, "target": {"node": animated, "path": "rotation"}}],
            }
        ],
    }
    path.write_bytes(glb_bytes(doc, binary))
    return path


def tree_parents(count: int, fan_out: int) -> np.ndarray:
    """A complete tree of `count` nodes, node i's parent (i − 1) // fan_out."""
    parents = (np.arange(count) - 1) // fan_out
    parents[0] = -1
    return parents


def chain_parents(count: int) -> np.ndarray:
    """A chain: node i's parent i − 1."""
    return np.arange(-1, count - 1)
