"""Plan one animation: score its frames by the paper's criteria and choose the ones to keep.

Joint world positions by forward kinematics (anim/pose.py) → joint accelerations (eq. 1) →
per frame their sum and their deviation (eq. 2) → frames removed by the thresholds or the
`keep` fraction (the paper), or, in the error-bounded mode, removed in the criteria's order
for as long as the measured error stays within the bound (anim/select.py), as frames shared
by every sampler or as each sampler's own keys (plan/share.py), whichever writes fewer bytes.
"""

from __future__ import annotations

import numpy as np

from ..anim import criteria
from ..anim.pose import joint_positions, pose, tracked_nodes
from ..anim.sample import Sampler, channels, frame_grid, read_samplers
from ..anim.select import (
    removal_rank,
    select_by_thresholds,
    select_fraction,
    select_within_bound,
)
from ..fork import ahead
from ..gltf.document import Asset
from ..measure.evaluator import AnimationEvaluator
from ..measure.metrics import Poser
from ..options import Options
from .hold import held_values
from .share import per_channel_samplers, sampler_bytes, share_search, speculate
from .state import (
    SELECTION_MARGIN,
    AnimationPlan,
    Geometry,
    dense_samplers,
    drop_quantization,
    new_samplers,
    quantizable,
    release_held,
    repair_fit,
)

# Fitted keys (anim/fit.py) lower the largest error by 12–31% on motion capture: the
# frames are removed against this multiple of the bound, and the fit then repaired to meet
# the bound itself at most FIT_REPAIRS times.
FIT_STRETCH, FIT_REPAIRS = 1.6, 8
# Each repair measures the whole animation again: on short clips, where a fit gains a
# frame or two, the keys stay the kept frames' own values.
FIT_MIN_FRAMES = 100
# After a repair, the rows re-measured: those within this many kept keys of a change.
FIT_REACH = 12
# Key times of an animation's samplers from which the per-channel search is begun in a
# forked copy (`fork.ahead`). Measured, alternating runs of the command against never
# beginning it ahead (best of 5): the mocap clips of 38,000–93,000 keys 3–12% less time,
# the 100 × 10,000 clip 26% less. Below this: a run clip of 5,536 keys and the spider of
# 6,518 took 4–6% more (best of 9), and from 2,000 keys quad-creature took 36% more (the
# copy's start and the pages it makes this process copy cost more than the search saves).
AHEAD_MIN_KEYS = 20_000


def frame_scores(
    asset: Asset,
    index: int,
    samplers: dict[int, Sampler],
    frames: np.ndarray,
    parents: np.ndarray,
    positions: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The paper's scores of every frame [F]: the sum of the joint accelerations (eq. 1)
    and their deviation (eq. 2), in scene units; NaN at the two ends. `positions`: the
    tracked joints' world positions [F, J, 3] when the caller has them (else posed here)."""
    animation = asset.gltf["animations"][index]
    if positions is None:
        world = pose(asset, animation, frames, parents, samplers)
        positions = joint_positions(world, tracked_nodes(asset.gltf, channels(animation)))
    accelerations = criteria.joint_accelerations(positions, frames)  # eq. (1)
    sums = criteria.acceleration_sums(accelerations)
    deviations = criteria.acceleration_deviations(accelerations)  # eq. (2)
    return sums, deviations


def plan_animation(
    asset: Asset, index: int, options: Options, geometry: Geometry, bound: float | None
) -> AnimationPlan:
    """Score the frames of one animation (eq. 1, eq. 2) and choose the ones to keep."""
    animation = asset.gltf["animations"][index]
    samplers = read_samplers(asset, animation)
    frames = frame_grid([s.times for s in samplers.values()])
    positions = None
    if bound is not None:  # the original posed once at every evaluation time, for both
        positions = Poser(asset, index, geometry.parents, geometry.probes).frame_joints(frames)
    sums, deviations = frame_scores(asset, index, samplers, frames, geometry.parents, positions)
    if bound is None:
        selection = (
            select_by_thresholds(sums, deviations, options.ta, options.td)
            if options.keep is None
            else select_fraction(sums, deviations, options.keep)
        )
        return AnimationPlan(
            index,
            samplers,
            frames,
            selection.kept,
            set(samplers),
            selection,
            sums=sums,
            deviations=deviations,
        )
    plan = AnimationPlan(
        index, samplers, frames, np.ones(frames.size, bool), set(), sums=sums, deviations=deviations
    )
    _plan_within_bound(asset, plan, options, geometry, bound)
    plan.fit_columns = None  # large, and derived: not carried back from a forked copy
    return plan


def _evaluator(asset: Asset, plan: AnimationPlan, geometry: Geometry) -> AnimationEvaluator:
    """The error oracle of a plan's dense and quantized samplers."""
    return AnimationEvaluator(
        asset, plan.index, geometry.parents, geometry.probes, plan.samplers, plan.frames,
        plan.dense, plan.quantized, plan.held,
    )


def _select(rank: np.ndarray, evaluator: AnimationEvaluator) -> np.ndarray:
    """Shared frames within `evaluator.limit`, removed in the order of `rank`: candidates
    screened at their own frame, measured whole when they would be removed."""
    return select_within_bound(
        rank, evaluator.rest_error, evaluator.limit, screen=evaluator.frame_error
    )


def _select_shared(
    asset: Asset,
    plan: AnimationPlan,
    evaluator: AnimationEvaluator,
    rank: np.ndarray,
    limit: float,
    exact_keys: bool,
) -> None:
    """The shared frames within `limit`: with fitted keys on clips of FIT_MIN_FRAMES or
    more (unless `exact_keys`), else with the kept frames' own values; every frame but the
    ends when no sampler is rebuilt from them."""
    if not plan.dense:
        plan.kept = np.zeros(plan.frames.size, bool)
        plan.kept[[0, -1]] = True
        return
    if not exact_keys and plan.frames.size >= FIT_MIN_FRAMES:
        _select_fitted(asset, plan, evaluator, rank, limit)
    if not plan.fitted:
        evaluator.limit = limit
        plan.kept = _select(rank, evaluator)


def _select_fitted(
    asset: Asset, plan: AnimationPlan, evaluator: AnimationEvaluator, rank: np.ndarray, limit: float
) -> None:
    """Shared frames with fitted keys (anim/fit.py): frames removed against FIT_STRETCH ×
    the limit, the keys fitted, and then, until the fitted keys meet the limit at every
    evaluation time, the frames next to where they do not restored and the kept keys there
    pinned (state.repair_fit), at most FIT_REPAIRS times; `plan.fitted` stays False when
    that does not reach the limit (the caller then selects without fitting)."""
    evaluator.limit = limit * FIT_STRETCH
    plan.kept = _select(rank, evaluator)
    plan.fitted, plan.pinned = True, np.zeros(plan.frames.size, bool)
    errors, rows = None, None  # measured at every row first, then near each repair
    for _ in range(FIT_REPAIRS):
        new = new_samplers(asset, plan, True)
        rebuilt = {i: Sampler(n.times, n.values, n.interpolation, n.path) for i, n in new.items()}
        if errors is None:
            errors = evaluator.errors_of(rebuilt, limit)
        else:
            errors[rows] = evaluator.errors_of(rebuilt, limit, rows)
        if errors.max(initial=0.0) <= limit:
            return
        kept, pinned = plan.kept.copy(), plan.pinned.copy()
        if not repair_fit(plan, errors, limit):
            break
        rows = _rows_near(plan, (plan.kept != kept) | (plan.pinned != pinned), evaluator.parts)
    plan.fitted, plan.pinned = False, None


def _rows_near(plan: AnimationPlan, changed: np.ndarray, parts: int) -> np.ndarray:
    """The evaluation rows within FIT_REACH kept keys of the changed frames [F] bool: where
    refitting after a repair moves the keys by more than 2^−FIT_REACH of the change (the
    fit's influence decays by about 0.27 per key, 0.5 at worst; the written file is
    measured whole anyway)."""
    keys = np.flatnonzero(plan.kept)
    at = np.searchsorted(keys, np.flatnonzero(changed))
    first = keys[np.clip(at - FIT_REACH, 0, keys.size - 1)] * parts
    last = keys[np.clip(at + FIT_REACH, 0, keys.size - 1)] * parts
    cover = np.zeros(parts * (plan.frames.size - 1) + 2, np.int64)  # +1 from first, −1 after last
    np.add.at(cover, first, 1)
    np.add.at(cover, last + 1, -1)
    return np.flatnonzero(np.cumsum(cover)[:-1] > 0)


def _plan_within_bound(
    asset: Asset, plan: AnimationPlan, options: Options, geometry: Geometry, bound: float
) -> None:
    """Fill `plan` (all frames kept) in the error-bounded mode: its dense samplers, its
    kept frames and, unless `keys` is "shared", its own keys per sampler when they win."""
    samplers = plan.samplers
    limit = bound * SELECTION_MARGIN
    plan.held = held_values(asset, plan, geometry, limit)
    plan.dense = dense_samplers(samplers, plan.frames) - plan.held.keys()
    if not options.no_quantize:
        plan.quantized = quantizable(asset, plan)
    evaluator = _evaluator(asset, plan, geometry)
    splines = {i for i in plan.dense if samplers[i].interpolation == "CUBICSPLINE"}
    if (splines or plan.quantized or plan.held) and evaluator.all_frames_error(limit) > limit:
        # LINEAR keys cannot follow these curves within the bound: keep them CUBICSPLINE;
        # or the bound is too tight for held channels or 16-bit rotations: keep them as
        # they are, or floats.
        over = True
        if splines:
            plan.dense -= splines
            plan.quantized = {i: k for i, k in plan.quantized.items() if i not in splines}
            evaluator = _evaluator(asset, plan, geometry)
            over = evaluator.all_frames_error(limit) > limit
        if over and release_held(plan):
            evaluator = _evaluator(asset, plan, geometry)
            over = evaluator.all_frames_error(limit) > limit
        if over and drop_quantization(plan):
            evaluator = _evaluator(asset, plan, geometry)
    rank = removal_rank(plan.sums, plan.deviations)
    keys = options.keys
    # with keys "auto", the per-channel search begins on another core while the shared
    # frames are selected (it needs their bytes only to end early)
    search = None
    if keys != "shared":
        search = share_search(asset, plan, geometry, rank, evaluator, bound)
    keyed = sum(s.times.size for s in samplers.values())
    pays = keys == "auto" and keyed >= AHEAD_MIN_KEYS
    with ahead(lambda record: speculate(search, record), pays) as made:
        if keys != "per-channel":
            _select_shared(asset, plan, evaluator, rank, limit, options.exact_keys)
        if search is not None:
            if keys != "per-channel":
                search.beat_bytes = sampler_bytes(new_samplers(asset, plan, True))
            search.known = made.get
            own = per_channel_samplers(search)
            beat = search.beat_bytes
            if own is not None and (beat is None or sampler_bytes(own) < beat):
                plan.per_channel = own
