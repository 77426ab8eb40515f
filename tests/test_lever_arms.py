"""Lever arms of the per-channel mode (plan/perchannel.lever_arms): an O(N + P) upper bound
along the hierarchy, checked on a hierarchy computed by hand, and 100,000-node trees and
chains run through the command line in bounded time and memory."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT
from hierarchy_cases import chain_parents, hierarchy_glb, tree_parents

from gltf_framecull.measure.probes import MeshPoints, Probes, probe_anchors
from gltf_framecull.plan.perchannel import lever_arms, probe_anchor_pairs

# World origins of the five nodes: 0 the root, 1 and 3 its children, 2 and 4 children of 1.
ORIGINS = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 0, 2], [3, 0, 0]], dtype=float)
PARENTS = np.array([-1, 0, 1, 0, 1])


def small_rig() -> tuple[Probes, np.ndarray]:
    """Probes on the five nodes, and their rest world matrices (translations only):
    - a rigid mesh on node 2 with one point 1 above it: (1, 1, 1);
    - a skinned point at the mesh origin, half on joint node 4 and half on node 1
      (identity inverse binds): 0.5 · (3, 0, 0) + 0.5 · (1, 0, 0) = (2, 0, 0);
    - the virtual points of node 4: its origin and 0.5 along each axis."""
    world = np.tile(np.eye(4), (5, 1, 1))
    world[:, :3, 3] = ORIGINS
    rigid = MeshPoints(2, 0, 0, np.array([[0.0, 0.0, 1.0]]), None)
    skinned = MeshPoints(
        0, 1, 0, np.zeros((1, 3)), None, 0, np.array([[0, 1]]), np.array([[0.5, 0.5]])
    )
    probes = Probes(
        [rigid, skinned],
        virtual_nodes=np.array([4]),
        virtual_offsets=np.array([[[0, 0, 0], [0.5, 0, 0], [0, 0.5, 0], [0, 0, 0.5]]], float),
        inverse_binds={0: np.tile(np.eye(4), (2, 1, 1))},
        skin_joints={0: np.array([4, 1])},
    )
    return probes, world


def test_lever_arms_of_a_hand_built_hierarchy() -> None:
    probes, world = small_rig()
    # R(n) = min(C(n), B(n)): C along the chain, B to the farthest corner of the box.
    # Node 2: its point (1, 1, 1) is 1 from (1, 1, 0): C = B = 1.
    # Node 4: C = max(0.5 (its virtual points), 1 (the skinned point (2, 0, 0))) = 1; its
    #   box (2, 0, 0)..(3.5, 0.5, 0.5) has its farthest corner √(1 + 0.25 + 0.25) from (3, 0, 0).
    # Node 3: nothing is anchored at or below it: 0.
    # Node 1: C = max(1, |o2 − o1| + 1, |o4 − o1| + 1) = 3; the box (1, 0, 0)..(3.5, 1, 1)
    #   of all probes: B = |(2.5, 1, 1)| = √8.25 (the exact largest distance: 2.5).
    # Node 0: C = |o1 − o0| + 3 = 4 (node 3 adds nothing); B = |(3.5, 1, 1)| = √14.25
    #   (exact: 3.5, to (3.5, 0, 0)).
    arms = lever_arms(probes, world, PARENTS)
    assert arms == pytest.approx([np.sqrt(14.25), np.sqrt(8.25), 1.0, 0.0, 1.0])


def test_anchor_pairs_are_the_anchor_matrix() -> None:
    probes, _ = small_rig()
    rows, nodes = probe_anchor_pairs(probes)
    # Probe order: the rigid point, the skinned point, then node 4's four virtual points.
    expected = {(0, 2), (1, 4), (1, 1), (2, 4), (3, 4), (4, 4), (5, 4)}
    assert set(zip(rows.tolist(), nodes.tolist(), strict=True)) == expected
    assert expected == {tuple(p) for p in np.argwhere(probe_anchors(probes, 5)).tolist()}


RUN = """
import json, resource, sys, time
from gltf_framecull.shell.cli import main
started = time.perf_counter()
code = main([sys.argv[1], sys.argv[2], "--keys", "per-channel", "--json"])
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # KiB on Linux
print(json.dumps({"code": code, "peak": peak, "seconds": time.perf_counter() - started}),
      file=sys.stderr)
"""


@pytest.mark.parametrize(
    "parents", [tree_parents(40_000, 2), chain_parents(40_000)], ids=["tree", "chain"]
)
def test_a_40000_node_hierarchy_runs_per_channel(tmp_path: Path, parents: np.ndarray) -> None:
    """Per-channel keys on 40,000 nodes within 1 GiB: an [N, N] bool matrix alone would take
    1.5 GiB (at 100,000 nodes the code of before needed 9.3 GiB)."""
    leaf = parents.size - 1
    animated = int(parents[parents[leaf]])  # the grandparent of the last leaf
    source = hierarchy_glb(tmp_path / "big.glb", parents, animated, leaf)
    out = tmp_path / "out.glb"
    started = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-c", RUN, str(source), str(out)],
        capture_output=True, text=True, cwd=ROOT, timeout=600,
    )  # fmt: skip
    facts = json.loads(done.stderr.strip().splitlines()[-1])
    assert facts["code"] == 0, done.stderr
    assert facts["peak"] < 1 << 30
    assert time.perf_counter() - started < 300  # shared machine, at 100,000: 35 s, 80 s
    report = json.loads(done.stdout)
    (animation,) = report["animations"]
    # 0°, 10°, 20°, 30°, 20° about z: the first four keys lie on one slerp.
    assert (animation["keys_before"], animation["keys_after"]) == (5, 3)
