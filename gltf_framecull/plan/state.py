"""One animation on its way through the pipeline (`AnimationPlan`), what its error is
measured on (`Geometry`), and the samplers a plan writes (eq. 3: LINEAR keys at the kept
frames, which a runtime interpolates back).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..anim.fit import FitColumns, fit_columns, fit_samplers
from ..anim.quantize import SHORT, stored_values_of, weight_component
from ..anim.quaternion import are_unit
from ..anim.rewrite import (
    NewSampler,
    at_rest,
    is_constant,
    is_dense,
    rewrite_sampler,
    values_at,
)
from ..anim.sample import Sampler, channels, distinct, read_samplers
from ..anim.select import Selection
from ..gltf.accessors import FLOAT, is_normalized
from ..gltf.document import Asset
from ..gltf.problems import AssetError
from ..gltf.scene import animation_targets
from ..measure.probes import Probes

SELECTION_MARGIN = 0.995  # select against 99.5% of the bound: float32 storage costs a little


@dataclass(eq=False)
class AnimationPlan:
    """One animation on its way through the pipeline: frames [F] (s), kept [F] bool."""

    index: int
    samplers: dict[int, Sampler]
    frames: np.ndarray
    kept: np.ndarray
    dense: set[int]
    selection: Selection | None = None
    per_channel: dict[int, NewSampler] | None = None  # own keys per sampler, when chosen
    fitted: bool = False  # kept keys' values fitted to every frame (anim/fit.py)
    pinned: np.ndarray | None = None  # [F] bool, set when fitted: keys kept as they were
    quantized: dict[int, int] = field(default_factory=dict)  # sampler → normalized type
    held: dict[int, np.ndarray] = field(default_factory=dict)  # sampler → its one value (hold.py)
    sums: np.ndarray | None = None  # [F] the paper's scores: sum of accelerations (eq. 1)
    deviations: np.ndarray | None = None  # [F] deviation of the accelerations (eq. 2)
    # what every refit of the same samplers reads (derived from samplers and frames, kept
    # between the refits of the selection's repairs; None: prepared at the next fit)
    fit_columns: FitColumns | None = None
    # the last `new_samplers` made and what they were made of (`_made_of`): the build
    # writes the samplers the plan measured last without making them again
    made: tuple[tuple, dict[int, NewSampler]] | None = None


@dataclass(frozen=True, eq=False)
class Geometry:
    """What the error bound is measured on: probes, rest pose [N, 4, 4], lever arms [N]
    (perchannel.lever_arms; needed in the error-bounded mode, None otherwise)."""

    parents: np.ndarray
    rest: np.ndarray
    probes: Probes
    arms: np.ndarray | None


def unprocessable(asset: Asset, animation: dict[str, Any]) -> str:
    """Why an animation must be left as it is ('' when it can be processed)."""
    targets = [c.get("target", {}) for c in animation.get("channels", [])]
    if not targets:
        return "has no channels"
    if any("node" not in t for t in targets):
        return "has channels without a node target (e.g. KHR_animation_pointer)"
    nodes = asset.gltf.get("nodes", [])
    for t in targets:
        if not 0 <= t["node"] < len(nodes):
            return f"targets node {t['node']}, which does not exist"
    repeated = repeated_targets(animation)
    agree = _repeats_agree(asset, animation) if repeated else True
    if not agree:
        node, path = repeated[0]
        keys = "different keys" if agree is False else "keys that cannot be read"
        return (
            f"animates the same target more than once with {keys} ({len(repeated)} "
            f"targets, e.g. node {node} {path}), which glTF forbids"
        )
    return ""


def repeated_targets(animation: dict[str, Any]) -> list[tuple[int, str]]:
    """The (node, path) targets that more than one channel of `animation` drives."""
    targets = [c.get("target", {}) for c in animation.get("channels", [])]
    counts = Counter((t.get("node"), t.get("path")) for t in targets)
    return [target for target, count in counts.items() if count > 1]


def _repeats_agree(asset: Asset, animation: dict[str, Any]) -> bool | None:
    """Every repeated target's channels play the same keys (times, values, interpolation):
    then every reading of the repeat (the first, the last, or three.js's average of them)
    is the same motion, and the repeats can be dropped (`drop_redundant_channels`). None
    when the keys cannot be read (the animation is then left as it is)."""
    try:
        samplers = read_samplers(asset, animation)
    except AssetError:
        return None
    first: dict[tuple[int, str], Sampler] = {}
    for channel in channels(animation):
        sampler = samplers[channel.sampler]
        seen = first.setdefault((channel.node, channel.path), sampler)
        if seen is not sampler and not (
            seen.interpolation == sampler.interpolation
            and np.array_equal(seen.times, sampler.times)
            and np.array_equal(seen.values, sampler.values)
        ):
            return False
    return True


def new_samplers(
    asset: Asset, plan: AnimationPlan, bounded: bool, lossless_all: bool = False
) -> dict[int, NewSampler]:
    """The samplers the plan's kept frames give (eq. 3), by sampler index: each sampler
    resampled at the kept frames, or with its own keys (lossless: only constant values and
    STEP keys that change nothing dropped) when `lossless_all` or, bounded, when it is not
    dense (the measure does not cover a sparse sampler's frames); the `held` ones as one
    constant key of their held value. Made once per state of the plan (`_made_of`): the
    samplers are the same values, their arrays read-only."""
    key = _made_of(plan, bounded, lossless_all)
    if plan.made is not None and plan.made[0] == key:
        return dict(plan.made[1])
    animation = asset.gltf["animations"][plan.index]
    kept_times = plan.frames[plan.kept]
    new = {}
    for sampler_index, sampler in plan.samplers.items():
        output = asset.gltf["accessors"][animation["samplers"][sampler_index]["output"]]
        new[sampler_index] = rewrite_sampler(
            sampler,
            kept_times,
            output.get("componentType", FLOAT),
            is_normalized(output),
            lossless=lossless_all or (bounded and sampler_index not in plan.dense),
        )
        if sampler_index in plan.held:
            new[sampler_index] = replace(
                new[sampler_index],
                times=kept_times[:1],
                values=plan.held[sampler_index][None],
                interpolation="LINEAR",
                constant=True,
            )
    if plan.fitted and not lossless_all:
        _fit(plan, new, kept_times)
    new = stored_as(new, plan.quantized)
    for sampler in new.values():
        sampler.times.setflags(write=False)
        sampler.values.setflags(write=False)
    if not lossless_all:  # those are the share search's (plan/share.py), made once anyway
        plan.made = (key, new)
    return dict(new)


def _made_of(plan: AnimationPlan, bounded: bool, lossless_all: bool) -> tuple:
    """Everything of a plan that `new_samplers` reads besides its samplers and frames
    (which a plan never changes)."""
    return (
        bounded,
        lossless_all,
        plan.kept.tobytes(),
        plan.fitted,
        None if plan.pinned is None else plan.pinned.tobytes(),
        tuple(sorted(plan.dense)),
        tuple(sorted(plan.quantized.items())),
        tuple((i, v.tobytes()) for i, v in sorted(plan.held.items())),
    )


def _fit(plan: AnimationPlan, new: dict[int, NewSampler], kept_times: np.ndarray) -> None:
    """Replace the values of the samplers rebuilt from the kept frames (LINEAR keys at
    every kept frame) by the fitted ones (anim/fit.py)."""
    rebuilt = [
        i
        for i in sorted(plan.dense)
        if new[i].interpolation == "LINEAR"
        and not new[i].constant
        and new[i].times.size == kept_times.size
        and np.array_equal(new[i].times, kept_times)
    ]
    if plan.fit_columns is None or list(plan.fit_columns.samplers) != rebuilt:
        at = {i: (plan.samplers[i].path, values_at(plan.samplers[i], plan.frames)) for i in rebuilt}
        plan.fit_columns = fit_columns(plan.frames, at)
    for index, keys in fit_samplers(plan.fit_columns, plan.kept, plan.pinned).items():
        new[index] = replace(new[index], values=keys)


# Rotation keys whose length is not 1 to this (glTF requires unit quaternions) are written
# as they are: three.js plays their length as stored (it does not renormalize), so removing
# keys, fitting them (normalized) or quantizing them (clipped at ±1) would change its pose.
LENGTH_TOLERANCE = 1e-3


def length_matters(sampler: Sampler) -> bool:
    """A rotation sampler whose keys are not unit to LENGTH_TOLERANCE: kept as it is."""
    return sampler.path == "rotation" and not are_unit(sampler.key_values, LENGTH_TOLERANCE)


def dense_samplers(samplers: dict[int, Sampler], frames: np.ndarray) -> set[int]:
    """The samplers rebuilt from the kept frames [F]: LINEAR or CUBICSPLINE, not constant,
    with keys on more than half of the frames (`is_dense`), and not rotations whose length
    matters (`length_matters`)."""
    return {i for i, s in samplers.items() if is_dense(s, frames.size) and not length_matters(s)}


def release_held(plan: AnimationPlan) -> bool:
    """Write the held samplers as they are again (rebuilt from the kept frames where dense);
    False when none was held."""
    if not plan.held:
        return False
    held = {i: plan.samplers[i] for i in plan.held}
    plan.dense |= dense_samplers(held, plan.frames)
    plan.held = {}
    return True


def drop_quantization(plan: AnimationPlan) -> bool:
    """Keep every sampler's values as floats; False when none was quantized."""
    if not plan.quantized:
        return False
    plan.quantized = {}
    return True


def quantizable(asset: Asset, plan: AnimationPlan) -> dict[int, int]:
    """The samplers that can be written as normalized 16-bit integers, with the component
    type: rotations (SHORT) and morph weights in [0, 1] or [−1, 1] (UNSIGNED_SHORT, SHORT)
    stored as float, not held, not a constant whose channel will be dropped (it keeps
    its exact value, the node's rest value), and written as LINEAR or STEP keys
    (CUBICSPLINE tangents are not values)."""
    animation = asset.gltf["animations"][plan.index]
    at_rest = _constant_at_rest(asset, animation, plan.samplers)
    found = {}
    for index, sampler in plan.samplers.items():
        output = asset.gltf["accessors"][animation["samplers"][index]["output"]]
        if (
            output.get("componentType", FLOAT) != FLOAT
            or index in at_rest
            or index in plan.held
            or (sampler.interpolation == "CUBICSPLINE" and index not in plan.dense)
        ):
            continue
        if sampler.path == "rotation" and not length_matters(sampler):
            found[index] = SHORT
        elif sampler.path == "weights" and (kind := weight_component(sampler.key_values)):
            found[index] = kind
    return found


def _constant_at_rest(
    asset: Asset, animation: dict[str, Any], samplers: dict[int, Sampler]
) -> set[int]:
    """The constant samplers whose channel `drop_redundant_channels` will drop: their value
    is their node's rest value (`at_rest`) and no other animation drives that property."""
    nodes = asset.gltf.get("nodes", [])
    drivers = asset.decoded.get("drivers")  # animations per target, once per asset
    if drivers is None:
        every = asset.gltf.get("animations", [])
        drivers = Counter(t for other in every for t in animation_targets(other))
        asset.decoded["drivers"] = drivers
    found = set()
    for channel in channels(animation):
        sampler = samplers[channel.sampler]
        if (
            drivers[(channel.node, channel.path)] == 1
            and is_constant(sampler)
            and at_rest(nodes[channel.node], channel.path, sampler.key_values[0])
        ):
            found.add(channel.sampler)
    return found


def stored_as(new: dict[int, NewSampler], quantized: dict[int, int]) -> dict[int, NewSampler]:
    """The samplers with those in `quantized` as normalized integers of their component
    type, their values as they decode (the writer encodes them back to the same codes)."""
    result = dict(new)
    chosen = [i for i in quantized.keys() & new.keys() if new[i].interpolation != "CUBICSPLINE"]
    stored = stored_values_of({i: (new[i].path, new[i].values, quantized[i]) for i in chosen})
    for index, values in stored.items():
        kind = quantized[index]
        result[index] = replace(new[index], values=values, component_type=kind, normalized=True)
    return result


def _parts(plan: AnimationPlan, per_time: np.ndarray) -> int:
    """Evaluation times per frame interval of errors at [(F − 1) · parts + 1] times."""
    return max(1, (per_time.size - 1) // max(plan.frames.size - 1, 1))


def frames_to_restore(plan: AnimationPlan, per_time: np.ndarray, bound: float) -> np.ndarray:
    """Removed frames next to the evaluation times [(F − 1) · parts + 1] whose error exceeds
    the bound."""
    parts = _parts(plan, per_time)
    rows = np.flatnonzero(per_time > bound)
    frames = distinct(np.concatenate([rows // parts, -(-rows // parts)]))
    return frames[~plan.kept[frames]]


def repair_fit(plan: AnimationPlan, per_time: np.ndarray, bound: float) -> bool:
    """Where fitted keys exceed the bound (errors at the evaluation times `per_time`), in
    each span between kept frames that does: restore the removed frame nearest its worst
    time, or where both frames next to that time are kept, pin them to their original
    values (anim/fit.py). False when there was nothing left to restore or pin."""
    parts = _parts(plan, per_time)
    rows = np.flatnonzero(per_time > bound)
    span = np.searchsorted(np.flatnonzero(plan.kept), rows // parts, side="right")
    order = np.lexsort((-per_time[rows], span))  # by span, the worst time first
    worst = rows[order][np.concatenate([[True], np.diff(span[order]) > 0])] if rows.size else rows
    before, after = worst // parts, -(-worst // parts)
    nearest = np.where(worst - before * parts <= after * parts - worst, before, after)
    other = np.where(nearest == before, after, before)
    restore = np.where(plan.kept[nearest], other, nearest)
    both_kept = plan.kept[restore]
    restore = distinct(restore[~both_kept])
    pin = distinct(np.concatenate([before[both_kept], after[both_kept]]))
    pin = pin[~plan.pinned[pin]]
    plan.kept[restore] = True
    plan.pinned[pin] = True
    return bool(restore.size or pin.size)
