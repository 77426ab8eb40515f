"""What an input holds: its keys, animation bytes (as stored) and file bytes, which of its
animations can be measured, and `Original`: an input with the geometry its error is measured on (the
library's probe points and model size)."""

from __future__ import annotations

import urllib.parse
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gltf_framecull import read_asset
from gltf_framecull.anim.pose import world_matrices
from gltf_framecull.anim.sample import frame_grid, read_samplers
from gltf_framecull.anim.stack import rest_transforms
from gltf_framecull.gltf.document import Asset
from gltf_framecull.gltf.prune import animation_bytes
from gltf_framecull.gltf.scene import node_parents
from gltf_framecull.measure.probes import Probes, build_probes, model_size
from gltf_framecull.plan import state as plan_state


def key_count(gltf: dict[str, Any]) -> int:
    """Keys: the input accessor counts summed over every sampler of every animation."""
    accessors = gltf.get("accessors", [])
    return sum(
        accessors[s["input"]]["count"]
        for animation in gltf.get("animations", [])
        for s in animation.get("samplers", [])
    )


def file_bytes(asset: Asset) -> int:
    """The file plus the external buffer files it references."""
    total = asset.path.stat().st_size
    for buffer in asset.gltf.get("buffers", []):
        uri = buffer.get("uri")
        if uri and not uri.startswith("data:"):
            total += (asset.path.parent / urllib.parse.unquote(uri)).stat().st_size
    return total


def measurable(asset: Asset, index: int) -> str:
    """'' when the animation's error can be measured, otherwise why not."""
    animation = asset.gltf["animations"][index]
    reason = plan_state.unprocessable(asset, animation)
    if not reason:
        try:
            read_samplers(asset, animation)
        except Exception as exc:  # any decoding problem makes it unmeasurable
            reason = f"cannot be read ({exc})"
    return reason


@dataclass
class Original:
    """An input and the geometry its error is measured on."""

    group: str
    name: str
    path: Path
    asset: Asset
    parents: np.ndarray
    rest: np.ndarray
    probes: Probes
    size: float
    keys: int
    animation_bytes: int
    file_bytes: int
    measured: list[int]
    skipped: dict[int, str]
    frames: int
    strict_step: int = 1  # the strict error on every strict_step-th frame interval

    @classmethod
    def load(cls, group: str, name: str, path: Path) -> Original:
        asset = read_asset(path)
        parents = node_parents(asset)
        rest = world_matrices(asset, rest_transforms(asset.gltf), parents)[0]
        size = model_size(asset, rest)
        probes = build_probes(asset, rest, size)
        animations = asset.gltf.get("animations", [])
        reasons = {i: measurable(asset, i) for i in range(len(animations))}
        measured = [i for i, r in reasons.items() if not r]
        frames = sum(
            frame_grid([s.times for s in read_samplers(asset, animations[i]).values()]).size
            for i in measured
        )
        return cls(
            group,
            name,
            path,
            asset,
            parents,
            rest,
            probes,
            size,
            key_count(asset.gltf),
            animation_bytes(asset.gltf),
            file_bytes(asset),
            measured,
            {i: r for i, r in reasons.items() if r},
            frames,
        )
