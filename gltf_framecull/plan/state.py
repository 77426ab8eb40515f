"""One animation on its way through the pipeline (`AnimationPlan`), what its error is
measured on (`Geometry`), and the samplers a plan writes (eq. 3: LINEAR keys at the kept
frames, which a runtime interpolates back).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..anim.fit import fit_samplers
from ..anim.quantize import SHORT, stored_values, weight_component
from ..anim.quaternion import are_unit
from ..anim.rewrite import NewSampler, is_constant, rewrite_sampler, values_at
from ..anim.sample import Sampler
from ..anim.select import Selection
from ..gltf.accessors import FLOAT, is_normalized
from ..gltf.document import Asset
from ..measure.probes import Probes

SELECTION_MARGIN = 0.995  # select against 99.5% of the bound: float32 storage costs a little


@dataclass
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
    sums: np.ndarray | None = None  # [F] the paper's scores: sum of accelerations (eq. 1)
    deviations: np.ndarray | None = None  # [F] deviation of the accelerations (eq. 2)


@dataclass(frozen=True)
class Geometry:
    """What the error bound is measured on: probes, rest pose [N, 4, 4], lever arms [N]."""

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
    repeated = [k for k, n in Counter((t["node"], t.get("path")) for t in targets).items() if n > 1]
    if repeated:
        node, path = repeated[0]
        return (
            f"animates the same target more than once ({len(repeated)} targets, e.g. node {node} "
            f"{path}), which glTF forbids"
        )
    nodes = asset.gltf.get("nodes", [])
    for t in targets:
        if not 0 <= t["node"] < len(nodes):
            return f"targets node {t['node']}, which does not exist"
    return ""


def new_samplers(
    asset: Asset, plan: AnimationPlan, bounded: bool, lossless_all: bool = False
) -> dict[int, NewSampler]:
    """The samplers the plan's kept frames give (eq. 3), by sampler index: each sampler
    resampled at the kept frames, or with its own keys (lossless: only constant values and
    STEP keys that change nothing dropped) when `lossless_all` or, bounded, when it is not
    dense (the measure does not cover a sparse sampler's frames)."""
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
    if plan.fitted and not lossless_all:
        _fit(plan, new, kept_times)
    return stored_as(new, plan.quantized)


def _fit(plan: AnimationPlan, new: dict[int, NewSampler], kept_times: np.ndarray) -> None:
    """Replace the values of the samplers rebuilt from the kept frames (LINEAR keys at
    every kept frame) by the fitted ones (anim/fit.py)."""
    rebuilt = {
        i: (plan.samplers[i].path, values_at(plan.samplers[i], plan.frames))
        for i in sorted(plan.dense)
        if new[i].interpolation == "LINEAR"
        and not new[i].constant
        and new[i].times.size == kept_times.size
        and np.array_equal(new[i].times, kept_times)
    }
    for index, keys in fit_samplers(plan.frames, plan.kept, plan.pinned, rebuilt).items():
        new[index] = replace(new[index], values=keys)


# Rotation keys whose length is not 1 to this (glTF requires unit quaternions) are written
# as they are: three.js plays their length as stored (it does not renormalize), so removing
# keys, fitting them (normalized) or quantizing them (clipped at ±1) would change its pose.
LENGTH_TOLERANCE = 1e-3


def length_matters(sampler: Sampler) -> bool:
    """A rotation sampler whose keys are not unit to LENGTH_TOLERANCE: kept as it is."""
    return sampler.path == "rotation" and not are_unit(sampler.key_values, LENGTH_TOLERANCE)


def quantizable(asset: Asset, plan: AnimationPlan) -> dict[int, int]:
    """The samplers that can be written as normalized 16-bit integers, with the component
    type: rotations (SHORT) and morph weights in [0, 1] or [−1, 1] (UNSIGNED_SHORT, SHORT)
    stored as float, not constant (a constant keeps its exact value, maybe the rest value),
    and written as LINEAR or STEP keys (CUBICSPLINE tangents are not values)."""
    animation = asset.gltf["animations"][plan.index]
    found = {}
    for index, sampler in plan.samplers.items():
        output = asset.gltf["accessors"][animation["samplers"][index]["output"]]
        if (
            output.get("componentType", FLOAT) != FLOAT
            or is_constant(sampler)
            or (sampler.interpolation == "CUBICSPLINE" and index not in plan.dense)
        ):
            continue
        if sampler.path == "rotation" and not length_matters(sampler):
            found[index] = SHORT
        elif sampler.path == "weights" and (kind := weight_component(sampler.key_values)):
            found[index] = kind
    return found


def stored_as(new: dict[int, NewSampler], quantized: dict[int, int]) -> dict[int, NewSampler]:
    """The samplers with those in `quantized` as normalized integers of their component
    type, their values as they decode (the writer encodes them back to the same codes)."""
    result = dict(new)
    for index in quantized.keys() & new.keys():
        sampler, kind = new[index], quantized[index]
        if not sampler.constant and sampler.interpolation != "CUBICSPLINE":
            values = stored_values(sampler.path, sampler.values, kind)
            result[index] = replace(sampler, values=values, component_type=kind, normalized=True)
    return result


def _parts(plan: AnimationPlan, per_time: np.ndarray) -> int:
    """Evaluation times per frame interval of errors at [(F − 1) · parts + 1] times."""
    return max(1, (per_time.size - 1) // max(plan.frames.size - 1, 1))


def frames_to_restore(plan: AnimationPlan, per_time: np.ndarray, bound: float) -> np.ndarray:
    """Removed frames next to the evaluation times [(F − 1) · parts + 1] whose error exceeds
    the bound."""
    parts = _parts(plan, per_time)
    rows = np.flatnonzero(per_time > bound)
    frames = np.unique(np.concatenate([rows // parts, -(-rows // parts)]))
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
    restore = np.unique(restore[~both_kept])
    pin = np.unique(np.concatenate([before[both_kept], after[both_kept]]))
    pin = pin[~plan.pinned[pin]]
    plan.kept[restore] = True
    plan.pinned[pin] = True
    return bool(restore.size or pin.size)
