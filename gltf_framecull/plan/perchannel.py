"""Per-channel keys: every sampler keeps its own subset of its keys.

The shared mode (select.select_within_bound) keeps one set of frames for the whole animation
and checks every removal on the skinned result. Here each sampler is simplified alone, on its
own curve, against its own share of the error bound, converted from probe displacement to the
channel's units by the geometry the channel moves (its lever arm), as ACL does:

- a rotation error of angle δ at node n moves a probe at distance r from n by at most r·δ,
  so r_n is the largest rest-pose distance from n to any probe point n moves (bounded from
  above along the hierarchy, `lever_arms`);
- a translation error δt moves everything below by |δt| times the parent's world scale;
- a relative scale error δs/s moves it by r_n · max |δs / s|;
- a morph weight error δw moves a vertex by Σ |δw_m| · max |delta_m| (world-scaled).

The bound is split along the hierarchy: the errors of the channels on one root-to-leaf chain
add up, so a channel on node n gets bound / D(n), D(n) the largest number of animated channels
on any chain through n. The result is re-measured on the skinned probes (metrics), and the
shares are halved until it holds.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .. import kernels
from ..anim.quaternion import angle_between, normalize
from ..anim.sample import Channel, Sampler, interpolate
from ..anim.select import select_within_bound, span_rows
from ..gltf.scene import chain_maxima, depth_levels
from ..measure.probes import Probes, probe_positions


def probe_anchor_pairs(probes: Probes) -> tuple[np.ndarray, np.ndarray]:
    """(probe index [A], node [A]): every node whose transform moves a probe directly (its
    joints of weight > 0, its mesh node, its virtual point's node), probes numbered in the
    order of `probe_positions`. The pairs of `probe_anchors`' [P, N] matrix, in O(A)."""
    rows, nodes, start = [], [], 0
    statics, morphed = probes.static_meshes(), probes.morphed_meshes()
    for mesh in statics:
        start = _mesh_pairs(probes, mesh, start, rows, nodes)
    for node in probes.virtual_nodes.tolist():
        rows.append(np.arange(start, start + 4))
        nodes.append(np.full(4, node, dtype=np.int64))
        start += 4
    for mesh in morphed:
        start = _mesh_pairs(probes, mesh, start, rows, nodes)
    if not rows:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(rows).astype(np.int64), np.concatenate(nodes).astype(np.int64)


def _mesh_pairs(probes: Probes, mesh: Any, start: int, rows: list, nodes: list) -> int:
    """Append the (probe, node) pairs of one mesh's points, numbered from `start`."""
    size = mesh.positions.shape[0]
    if mesh.skin is None:
        rows.append(np.arange(start, start + size))
        nodes.append(np.full(size, mesh.node, dtype=np.int64))
    else:
        used = mesh.weights > 0
        points = np.broadcast_to(np.arange(start, start + size)[:, None], used.shape)
        rows.append(points[used])
        nodes.append(probes.skin_joints[mesh.skin][mesh.joints[used]])
    return start + size


def lever_arms(probes: Probes, rest_world: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """R(n) [N]: an upper bound of the largest rest-pose distance from node n's origin o_n to
    a probe point that n moves (one anchored at n or at a node below n), in O(N + P) with
    no [P, N] or [N, N] matrix: the smaller of two bounds, each taken in one pass from the
    deepest level of the hierarchy up (as measure/cover.reach_below does):

    - along the chain: C(n) = max(|p − o_n| over the probes p anchored at n, and over the
      children c of n with a probe at or below them, |o_c − o_n| + C(c));
    - the box: the distance from o_n to the farthest corner of the axis-aligned box of the
      probes at or below n.

    It is conservative: for a probe p anchored at d below n, |p − o_n| ≤ |p − o_d| plus the
    rest lengths of the edges from d up to n (the triangle inequality), and p lies in the
    box, so R(n) is at least the exact largest distance (larger where the chain bends or
    the probes do not fill their box). A larger arm only gives a channel a smaller share of
    the bound, and every per-channel result is re-measured on the skinned probes anyway
    (metrics), so the bound still holds; the output may keep a few more keys.
    """
    origins = rest_world[:, :3, 3]
    count = rest_world.shape[0]
    arms = np.full(count, -np.inf)  # −∞: no probe at or below the node
    low, high = np.full((count, 3), np.inf), np.full((count, 3), -np.inf)
    if probes.count:
        points = probe_positions(probes, rest_world[None], {})[0]
        probe, node = probe_anchor_pairs(probes)
        np.maximum.at(arms, node, np.linalg.norm(points[probe] - origins[node], axis=-1))
        np.minimum.at(low, node, points[probe])
        np.maximum.at(high, node, points[probe])
    for level in reversed(depth_levels(parents)):
        children = level[parents[level] >= 0]
        if children.size:
            up = parents[children]
            step = np.linalg.norm(origins[children] - origins[up], axis=-1) + arms[children]
            np.maximum.at(arms, up, step)
            np.minimum.at(low, up, low[children])
            np.maximum.at(high, up, high[children])
    corner = np.linalg.norm(np.maximum(np.abs(low - origins), np.abs(high - origins)), axis=-1)
    return np.maximum(np.minimum(arms, corner), 0.0)


def chain_depths(gltf: dict[str, Any], chans: list[Channel]) -> np.ndarray:
    """D(n) [N]: the most animated channels on any root-to-leaf chain through node n."""
    nodes = gltf.get("nodes", [])
    own = np.zeros(len(nodes), dtype=np.int64)
    for channel in chans:
        own[channel.node] += 1
    return chain_maxima(nodes, own)


def displacement_scales(
    chans: list[Channel],
    probes: Probes,
    arms: np.ndarray,
    rest_world: np.ndarray,
    parents: np.ndarray,
) -> np.ndarray:
    """Probe displacement per unit of channel error [len(chans)] (see the module
    docstring): the lever arm for rotations and scales, the parent's world scale (its
    largest singular value at rest) for translations, the largest morph delta times the
    node's world scale for weights."""
    nodes = np.array([c.node for c in chans], dtype=np.int64)
    paths = np.array([c.path for c in chans])
    scales = np.zeros(nodes.size)
    turning = (paths == "rotation") | (paths == "scale")
    scales[turning] = arms[nodes[turning]]
    moving = np.flatnonzero(paths == "translation")
    parent = parents[nodes[moving]]
    scales[moving] = 1.0
    framed = parent >= 0
    scales[moving[framed]] = _spectral_norms(rest_world[parent[framed], :3, :3])
    morphing = np.flatnonzero(paths == "weights")
    if morphing.size:
        largest: dict[int, float] = {}
        for mesh in probes.meshes:
            if mesh.morph_deltas is not None:
                extent = float(np.linalg.norm(mesh.morph_deltas, axis=-1).max(initial=0.0))
                largest[mesh.node] = max(largest.get(mesh.node, 0.0), extent)
        extents = np.array([largest.get(int(n), 0.0) for n in nodes[morphing]])
        scales[morphing] = extents * _spectral_norms(rest_world[nodes[morphing], :3, :3])
    return scales


def _spectral_norms(matrices: np.ndarray) -> np.ndarray:
    """The largest singular value of each matrix [M, 3, 3] → [M]."""
    if not matrices.shape[0]:
        return np.zeros(0)
    return np.linalg.norm(matrices, ord=2, axis=(1, 2))


def channel_error(
    path: str, rebuilt: np.ndarray, original: np.ndarray, unit: bool = False
) -> np.ndarray:
    """Error [R] of rebuilt values [R, C] against the original's [R, C] in channel units:
    radians for rotations (unit: both are unit quaternions), scene units for translations,
    relative for scales, summed absolute weight for morph weights."""
    if path == "rotation":
        return angle_between(rebuilt, original, unit)
    if path == "translation":
        return np.linalg.norm(rebuilt - original, axis=-1)
    if path == "scale":
        return np.max(np.abs(rebuilt - original) / np.maximum(np.abs(original), 1e-12), axis=-1)
    return np.sum(np.abs(rebuilt - original), axis=-1)


class Curves:
    """LINEAR samplers of one path laid end to end, to be simplified against any tolerances
    (`kept`): the original at every key and midpoint, and the removal order, computed once.

    Rows: curve i's keys and midpoints (2 K_i − 1 rows) and one unused row after it, so
    key g of the joined keys is row 2g and the midpoint after it row 2g + 1.
    """

    def __init__(self, samplers: list[Sampler], ranks: list[np.ndarray]) -> None:
        self.path = samplers[0].path if samplers else ""
        sizes = np.array([s.times.size for s in samplers], np.int64)
        self.starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
        self.sizes = sizes
        self.times = np.concatenate([s.times for s in samplers]) if samplers else np.zeros(0)
        values = np.concatenate([s.values for s in samplers]) if samplers else np.zeros((0, 1))
        self.unit = self.path == "rotation"  # keys normalized once, their slerps unit
        self.values = normalize(values) if self.unit else values
        keys = self.times.size
        inside = np.ones(max(keys - 1, 0), dtype=bool)  # key g and g + 1 on the same curve
        inside[(self.starts + sizes - 1)[:-1]] = False
        pairs = np.flatnonzero(inside)
        self.evaluation = np.full(max(2 * keys - 1, 0), np.nan)
        self.evaluation[0::2] = self.times
        self.evaluation[2 * pairs + 1] = (self.times[pairs] + self.times[pairs + 1]) / 2
        self.original = np.full((self.evaluation.size, self.values.shape[1]), np.nan)
        self.original[0::2] = self.values
        self.original[2 * pairs + 1] = self._rebuilt(2 * pairs + 1, pairs, pairs + 1)
        self.fixed = np.zeros(keys, dtype=bool)
        self.fixed[self.starts] = self.fixed[self.starts + sizes - 1] = True
        curves = len(samplers)
        self.order = (
            np.concatenate(ranks).astype(np.int64) * curves + np.repeat(np.arange(curves), sizes)
            if samplers
            else np.zeros(0, np.int64)
        )

    def _rebuilt(self, rows: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Values [R, C] at evaluation rows [R] interpolated between keys a [R] and b [R]."""
        times = self.times
        u = (self.evaluation[rows] - times[a]) / (times[b] - times[a])
        return interpolate(self.path, self.values[a], self.values[b], u, unit=self.unit)

    def kept(self, tolerances: np.ndarray | list[float]) -> list[np.ndarray]:
        """Kept keys ([K_i] bool each), each curve within its own tolerance (channel units),
        keys removed in the order of its rank; checked at every key and midpoint."""
        if not self.sizes.size:
            return []
        limit = np.repeat(np.asarray(tolerances, dtype=float), self.sizes)

        def row_errors(rows: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
            """Error [R] at evaluation rows [R] rebuilt between keys a [R] and b [R]
            (`channel_error` of `_rebuilt`, in one compiled pass: kernels.curve_errors)."""
            return kernels.curve_errors(
                self.path, self.times, self.evaluation, self.values, self.original, rows, a, b
            )

        def key_error(frames: np.ndarray, before: np.ndarray, after: np.ndarray) -> np.ndarray:
            # at the removed key first (key k is row 2k): most removals that fail, fail there
            return row_errors(2 * frames, before, after)

        def rest_error(frames: np.ndarray, before: np.ndarray, after: np.ndarray) -> np.ndarray:
            rows, owner, offsets = span_rows(before, after)
            others = np.flatnonzero(rows != 2 * frames[owner])
            error = np.zeros(rows.size)
            error[others] = row_errors(rows[others], before[owner[others]], after[owner[others]])
            return np.maximum.reduceat(error, offsets)

        kept = select_within_bound(self.order, rest_error, limit, self.fixed, screen=key_error)
        return np.split(kept, self.starts[1:])


def simplify(samplers: list[Sampler], ranks: list[np.ndarray], tolerances: list[float]) -> list:
    """Kept keys ([K_i] bool each) of LINEAR samplers of one path, each within its own
    tolerance (channel units), removing keys in the order of its rank [K_i]; the error is
    checked at every key and every midpoint between keys.

    The curves are laid end to end and simplified in one `select_within_bound` run, their
    first and last keys fixed, so every round is vectorized over all of them; each curve's
    result is the one it would get alone.
    """
    return Curves(samplers, ranks).kept(tolerances)
