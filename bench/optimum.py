"""The exact optimum of shared kept frames (dynamic programming over frame pairs), against
gltf-framecull's shared-frame selection, on clips of a few hundred frames (target b). Uses the
library's internals (`plan.planner.plan_animation`, `plan.state.Geometry`)."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from inputs import Original

from gltf_framecull import Options
from gltf_framecull.anim.sample import frame_grid, read_samplers
from gltf_framecull.measure.evaluator import AnimationEvaluator
from gltf_framecull.plan import state as plan_state
from gltf_framecull.plan.perchannel import lever_arms
from gltf_framecull.plan.planner import plan_animation


@dataclass
class Optimality:
    """One animation: frames, the shared selection's kept frames, the exact minimum."""

    file: str
    animation: str
    frames: int
    selection: int
    optimum: int
    seconds: float


def shared_plan(original: Original, index: int) -> tuple[int, AnimationEvaluator, float]:
    """gltf-framecull's shared-frame selection for one animation in the default bound, as
    `plan.planner.plan_animation` makes it (before the written file is re-measured and frames
    restored): (kept frames, the evaluator it used, the bound it selected against). With
    the kept frames' own values (`exact_keys`): the problem the DP solves; fitted keys
    (anim/fit.py) meet the bound with fewer frames than this optimum."""
    mode = Options.make(keys="shared", exact_keys=True)
    bound = mode.bound(original.size)
    arms = lever_arms(original.probes, original.rest, original.parents)
    geometry = plan_state.Geometry(original.parents, original.rest, original.probes, arms)
    plan = plan_animation(original.asset, index, mode, geometry, bound)
    evaluator = AnimationEvaluator(  # what the selection measured: held and quantized keys too
        original.asset,
        index,
        original.parents,
        original.probes,
        plan.samplers,
        plan.frames,
        plan.dense,
        plan.quantized,
        plan.held,
    )
    return int(plan.kept.sum()), evaluator, bound * plan_state.SELECTION_MARGIN


def _sampled_error(
    evaluator: AnimationEvaluator, before: np.ndarray, after: np.ndarray, samples: int
) -> np.ndarray:
    """A lower bound of interval_error(before, after): the error at `samples` evaluation rows
    spread over each span's interior rows (the middle one when samples = 1)."""
    if before.size == 0:
        return np.zeros(0)
    parts = evaluator.parts
    interior = parts * (after - before) - 1
    k = np.arange(samples)
    if samples == 1:
        offset = ((interior - 1) // 2)[:, None]
    else:
        offset = (k[None, :] * (interior[:, None] - 1)) // (samples - 1)
    rows = (parts * before + 1)[:, None] + offset
    pairs = np.repeat(np.arange(before.size), offset.shape[1])
    rows = rows.ravel()
    distance = np.empty(rows.size)
    for part in evaluator.slices(rows.size):
        values = evaluator.reconstruct(rows[part], before[pairs[part]], after[pairs[part]])
        distance[part] = evaluator.error_at(rows[part], values)
    return distance.reshape(before.size, -1).max(axis=1)


def optimum(evaluator: AnimationEvaluator, bound: float) -> int:
    """The fewest kept frames (first and last included) such that every span between kept
    neighbours has interval_error ≤ bound: the shortest path from the first to the last
    frame, an edge i → j when removing all frames strictly between them stays within the
    bound (i → i + 1 always, as keeping every frame is always allowed). Pairs are first
    ruled out by the error at a few of their rows (a lower bound, so nothing feasible is
    lost); the rest are decided by interval_error itself."""
    frames = evaluator.frames.size
    if frames < 3:
        return frames
    before, after = np.triu_indices(frames, k=2)
    alive = np.arange(before.size)
    for samples in (1, 4, 16):
        error = _sampled_error(evaluator, before[alive], after[alive], samples)
        alive = alive[error <= bound]
    feasible = np.zeros(before.size, dtype=bool)
    lengths = evaluator.parts * (after[alive] - before[alive]) - 1
    batch = np.cumsum(lengths) // (1 << 21)
    for group in np.unique(batch):
        chosen = alive[batch == group]
        feasible[chosen] = evaluator.interval_error(before[chosen], after[chosen]) <= bound
    best = np.full(frames, np.inf)
    best[0] = 0.0
    sources = [[] for _ in range(frames)]
    for i, j in zip(before[feasible], after[feasible], strict=True):
        sources[j].append(i)
    for j in range(1, frames):
        best[j] = min(best[[j - 1, *sources[j]]]) + 1.0
    return int(best[-1]) + 1


def optimality(original: Original, max_frames: int) -> list[Optimality]:
    """Selection against the optimum for every measured animation of 3..max_frames frames."""
    found = []
    for index in original.measured:
        animation = original.asset.gltf["animations"][index]
        frames = frame_grid([s.times for s in read_samplers(original.asset, animation).values()])
        if not 3 <= frames.size <= max_frames:
            continue
        started = time.perf_counter()
        kept, evaluator, bound = shared_plan(original, index)
        best = optimum(evaluator, bound)
        found.append(
            Optimality(
                original.name,
                animation.get("name") or f"#{index}",
                frames.size,
                kept,
                best,
                time.perf_counter() - started,
            )
        )
    return found
