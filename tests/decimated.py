"""What the decimation tests share: every source culled with decimation once per session
(the `decimated` fixture, conftest.py) and the reference's view of its primitives."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from reference import Reference

from gltf_framecull import Report

RATIO = 0.5
KEEP = 0.5  # the animation mode of these runs


@dataclass(frozen=True)
class Run:
    """One source culled with decimation."""

    source: Path
    output: Path
    report: Report


def resolve(source: Path | str, synthetic: Path) -> Path:
    return synthetic / source if isinstance(source, str) else source


def primitives(ref: Reference):
    """(mesh index, primitive index, primitive) of every primitive."""
    for m, mesh in enumerate(ref.gltf.meshes or []):
        for p, primitive in enumerate(mesh.primitives):
            yield m, p, primitive


def triangles_of(ref: Reference, primitive) -> np.ndarray:
    """Triangles [T, 3] of a TRIANGLES primitive, from the reference decoder."""
    if primitive.indices is None:
        count = ref.gltf.accessors[primitive.attributes.POSITION].count
        return np.arange(count - count % 3).reshape(-1, 3)
    return ref.accessor(primitive.indices)[:, 0].astype(np.int64).reshape(-1, 3)


def counted_triangles(path: Path) -> int:
    ref = Reference(path)
    return sum(triangles_of(ref, p).shape[0] for _, _, p in primitives(ref) if (p.mode or 4) == 4)
