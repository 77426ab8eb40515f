"""Channels that barely move, held at one value.

Exporters write a track for every bone and every path, and many of them move by float noise
only (a scale of 1 ± 1e-6, a translation that wobbles in its 7th digit), or hold a value a
noise away from the node's own. Bit-for-bit constant tracks are already written as one key
(anim/rewrite.py); a track whose every key lies within a tiny distance of one value is held
at that value too: at the node's rest value when that is within reach (its channel is then
dropped, `drop_redundant_channels`; constant tracks are held only so), else at the middle
of its keys' range. It no longer asks for frames (it is not dense) and costs one key or
none.

What holding a channel may cost is estimated, per channel, as in plan/perchannel.py: its
largest distance from the held value in the channel's units (`perchannel.channel_error`,
over its keys: LINEAR and STEP values between keys lie between the keys', and a geodesic
ball of rotations below π/2 is convex, so the largest distance is at a key) times how far
one unit of it moves the probes (`perchannel.displacement_scales`). The estimates of the
channels held in one animation add up to at most HOLD_SHARE of the selection's limit
(the triangle inequality: errors along a chain add at most), cheapest first. The held
values are part of what the selection measures (the evaluator's written values), and the
written file is measured whole, so the bound never rests on the estimate.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from ..anim.quaternion import normalize
from ..anim.rewrite import rest_value
from ..anim.sample import channels
from ..gltf.accessors import FLOAT
from ..gltf.document import Asset
from .perchannel import channel_error, displacement_scales
from .state import LENGTH_TOLERANCE, AnimationPlan, Geometry, repeated_targets

HOLD_SHARE = 0.05  # of the selection's limit, for all held channels of one animation


def held_values(
    asset: Asset, plan: AnimationPlan, geometry: Geometry, limit: float
) -> dict[int, np.ndarray]:
    """{sampler: value [C]} the samplers of `plan` to hold at one value (float32-exact),
    within HOLD_SHARE of `limit` (scene units) by the estimate of the module docstring:
    LINEAR or STEP float samplers that drive one channel, of a target no other channel
    drives (`drop_redundant_channels` keeps one of the repeats, the evaluator plays
    another), their keys unit quaternions where they are rotations; constant ones only at
    the rest value."""
    animation = asset.gltf["animations"][plan.index]
    chans = channels(animation)
    users = Counter(channel.sampler for channel in chans)
    repeated = set(repeated_targets(animation))  # a repeat is written once: not held
    accessors, specs = asset.gltf["accessors"], animation["samplers"]
    chans = [
        channel
        for channel in chans
        if users[channel.sampler] == 1
        and (channel.node, channel.path) not in repeated
        and plan.samplers[channel.sampler].interpolation != "CUBICSPLINE"
        and accessors[specs[channel.sampler]["output"]].get("componentType", FLOAT) == FLOAT
    ]
    if not chans:
        return {}
    scales = displacement_scales(
        chans, geometry.probes, geometry.arms, geometry.rest, geometry.parents
    )
    nodes = asset.gltf.get("nodes", [])
    groups: dict[tuple[str, int], list[int]] = {}
    for k, channel in enumerate(chans):
        width = plan.samplers[channel.sampler].values.shape[-1]
        groups.setdefault((channel.path, width), []).append(k)
    options = []
    for (path, width), members in groups.items():
        keys = [plan.samplers[chans[k].sampler].key_values for k in members]
        rests = [rest_value(nodes[chans[k].node], path) for k in members]
        rest = np.array([np.full(width, np.nan) if r is None else r for r in rests])
        middle, constant, cost, rest_cost = _group_costs(path, keys, rest)
        cost, rest_cost = cost * scales[members], rest_cost * scales[members]
        cost[constant] = np.inf  # already one key: held only at the rest value
        for j, k in enumerate(members):
            if rest_cost[j] > 0.0 and min(cost[j], rest_cost[j]) < np.inf:
                options.append((min(cost[j], rest_cost[j]), cost[j], rest_cost[j], k,
                                middle[j], rest[j]))  # fmt: skip
    budget, held = HOLD_SHARE * limit, {}
    for _, cost, rest_cost, k, middle, rest in sorted(options, key=lambda o: o[0]):
        if rest_cost <= budget:
            held[chans[k].sampler], budget = rest, budget - rest_cost
        elif cost <= budget:
            held[chans[k].sampler], budget = middle, budget - cost
    return {i: v.astype(np.float32).astype(float) for i, v in held.items()}


def _group_costs(
    path: str, keys: list[np.ndarray], rest: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """For S samplers of one path and width C (keys [K_s, C] each; their rest values [S, C],
    NaN where none): the value each is held at [S, C] (the middle of its keys' range per
    component, or for rotations the normalized mean of its keys turned to the first's
    hemisphere), whether it is constant [S], and the largest distance of its keys from the
    middle and from the rest value [S] (channel units; infinite where not finite, and for
    rotations whose keys are not unit, `state.length_matters`)."""
    sizes = np.array([k.shape[0] for k in keys])
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    stacked = np.concatenate(keys)
    low, high = np.minimum.reduceat(stacked, starts), np.maximum.reduceat(stacked, starts)
    constant = np.all(low == high, axis=1)
    spoiled = np.zeros(sizes.size, bool)
    if path == "rotation":
        lengths = np.sqrt(np.einsum("ij,ij->i", stacked, stacked))
        spoiled = np.maximum.reduceat(np.abs(lengths - 1.0), starts) > LENGTH_TOLERANCE
        unit = normalize(stacked)
        first = np.repeat(unit[starts], sizes, axis=0)
        turned = unit * np.where(np.einsum("ij,ij->i", unit, first) < 0.0, -1.0, 1.0)[:, None]
        middle = normalize(np.add.reduceat(turned, starts))
    else:
        middle = (low + high) / 2.0

    def largest_distance(values: np.ndarray) -> np.ndarray:
        held = np.repeat(values.astype(np.float32).astype(float), sizes, axis=0)
        distance = np.maximum.reduceat(channel_error(path, held, stacked), starts)
        return np.where(np.isfinite(distance) & ~spoiled, distance, np.inf)

    return middle, constant, largest_distance(middle), largest_distance(rest)
