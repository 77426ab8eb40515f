"""Forward kinematics against hand-computed poses and the independent reference."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from reference import Reference

from gltf_framecull.anim.pose import pose, world_matrices
from gltf_framecull.anim.stack import rest_transforms
from gltf_framecull.gltf.document import Asset, read_asset
from gltf_framecull.gltf.scene import node_parents


def doc_asset(nodes: list[dict]) -> Asset:
    return Asset(Path("fk.gltf"), {"asset": {"version": "2.0"}, "nodes": nodes}, [], Path("."))


def test_chain_by_hand() -> None:
    # Root at (1, 0, 0), turned 90° about Z and scaled 2; child 1 along its x; grandchild
    # given by a matrix translating 1 along its x. Root's x axis points to world +y.
    half = math.radians(90) / 2
    nodes = [
        {
            "translation": [1, 0, 0],
            "rotation": [0, 0, math.sin(half), math.cos(half)],
            "scale": [2, 2, 2],
            "children": [1],
        },
        {"translation": [1, 0, 0], "children": [2]},
        {"matrix": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 1, 0, 0, 1]},
    ]
    asset = doc_asset(nodes)
    world = world_matrices(asset, rest_transforms(asset.gltf), node_parents(asset))
    np.testing.assert_allclose(world[0, :, :3, 3], [[1, 0, 0], [1, 2, 0], [1, 4, 0]], atol=1e-12)


def test_every_animation_agrees_with_the_reference(synthetic: Path) -> None:
    for name in [
        "chain.glb",
        "layouts.gltf",
        "rigid.gltf",
        "multi.glb",
        "quantized.glb",
        "face.glb",
        "spline_zero.glb",
    ]:
        asset, ref = read_asset(synthetic / name), Reference(synthetic / name)
        parents = node_parents(asset)
        for index, animation in enumerate(asset.gltf["animations"]):
            times = np.linspace(-0.1, 2.5, 53)
            ours = pose(asset, animation, times, parents)[..., :3, 3]
            theirs = ref.world_positions(index, times)
            for node, position in theirs.items():
                np.testing.assert_allclose(
                    ours[:, node],
                    position,
                    atol=1e-9,
                    err_msg=f"{name} {animation['name']} node {node}",
                )
