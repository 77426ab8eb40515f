"""A mesh primitive's triangles and skin influences (glTF 2.0 §3.7.2).

The one reading of both for the project: decimation, measurement and the report take a
primitive's triangles and its skin influences from here.

Skin influences follow one rule: the sets JOINTS_0/WEIGHTS_0 … JOINTS_{n-1}/WEIGHTS_{n-1}, up
to the first missing pair. The spec requires indexed attribute semantics to start at 0 and
be consecutive, and runtimes read the sets in that order, so a set after a gap is not skin.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .accessors import read_accessor
from .document import Asset

TRIANGLES, TRIANGLE_STRIP, TRIANGLE_FAN = 4, 5, 6


def primitive_triangles(gltf: dict[str, Any], primitive: dict[str, Any]) -> int:
    """Triangles a primitive draws (TRIANGLES, TRIANGLE_STRIP, TRIANGLE_FAN; else 0)."""
    accessors = gltf.get("accessors", [])
    if "indices" in primitive:
        count = accessors[primitive["indices"]]["count"]
    elif "POSITION" in primitive.get("attributes", {}):
        count = accessors[primitive["attributes"]["POSITION"]]["count"]
    else:
        return 0
    mode = primitive.get("mode", TRIANGLES)
    if mode == TRIANGLES:
        return count // 3
    return max(count - 2, 0) if mode in (TRIANGLE_STRIP, TRIANGLE_FAN) else 0


def triangle_count(gltf: dict[str, Any]) -> int:
    """Triangles of every primitive of every mesh (each mesh counted once)."""
    return sum(
        primitive_triangles(gltf, p)
        for mesh in gltf.get("meshes", [])
        for p in mesh.get("primitives", [])
    )


def read_indices(asset: Asset, primitive: dict[str, Any], count: int) -> np.ndarray:
    """The vertex indices [I] (int64) a primitive of `count` vertices draws: its index
    accessor, or 0 … count-1 without one. Not range-checked."""
    if "indices" in primitive:
        return read_accessor(asset, primitive["indices"], raw=True).ravel().astype(np.int64)
    return np.arange(count, dtype=np.int64)


def triangle_list(indices: np.ndarray, mode: int) -> np.ndarray:
    """Triangles [T, 3] of indices [I] drawn in `mode` (TRIANGLES, TRIANGLE_STRIP or
    TRIANGLE_FAN; none for points and lines). A trailing partial triangle is dropped."""
    if mode == TRIANGLES:
        return indices[: indices.size - indices.size % 3].reshape(-1, 3)
    if mode in (TRIANGLE_STRIP, TRIANGLE_FAN) and indices.size >= 3:
        i = np.arange(indices.size - 2)
        first = indices[i] if mode == TRIANGLE_STRIP else np.full(i.size, indices[0])
        return np.stack([first, indices[i + 1], indices[i + 2]], axis=1)
    return np.zeros((0, 3), np.int64)


def read_triangles(asset: Asset, primitive: dict[str, Any], count: int) -> np.ndarray:
    """Triangles [T, 3] a primitive of `count` vertices draws, in any triangle mode; those
    with an index past its vertices are left out."""
    indices = read_indices(asset, primitive, count)
    triangles = triangle_list(indices, primitive.get("mode", TRIANGLES))
    return triangles[(triangles < count).all(axis=1)]


def influence_sets(attributes: Mapping[str, Any]) -> list[tuple[str, str]]:
    """The skin influence sets of a primitive's attributes (names → anything): the pairs
    (JOINTS_n, WEIGHTS_n) for n = 0, 1, … up to the first missing pair (module docstring)."""
    sets, n = [], 0
    while f"JOINTS_{n}" in attributes and f"WEIGHTS_{n}" in attributes:
        sets.append((f"JOINTS_{n}", f"WEIGHTS_{n}"))
        n += 1
    return sets


def read_influences(asset: Asset, attributes: dict[str, int]) -> tuple[np.ndarray, np.ndarray]:
    """A primitive's skin influences (`influence_sets`): joint indices [V, K] (int64, into
    its skin's joints) and weights [V, K] (decoded, as stored: not renormalized)."""
    sets = influence_sets(attributes)
    joints = [read_accessor(asset, attributes[j], raw=True).astype(np.int64) for j, _ in sets]
    weights = [read_accessor(asset, attributes[w]) for _, w in sets]
    return np.concatenate(joints, axis=1), np.concatenate(weights, axis=1)
