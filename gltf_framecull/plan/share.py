"""Per-channel keys within the bound: the search for the share of the bound that the
per-channel tolerances (plan/perchannel.py) are given.

The per-channel tolerances are only a model of how errors add up along the hierarchy, so
the share is searched: it starts at SHARE_START × the bound. The re-measured error grows
about in proportion to the share, so each next share aims the error at SHARE_AIM of the
bound (share × SHARE_AIM / (error / bound)), moving by at most SHARE_STEP at a time: up while
the error stays below 1/SHARE_STEP of the bound, down until it meets the bound; one last
attempt halfway (geometrically) between the largest passing and the smallest failing share.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from ..anim.quaternion import sign_continuous
from ..anim.rewrite import NewSampler
from ..anim.sample import Sampler, channels
from ..gltf.accessors import COMPONENT_DTYPES
from ..gltf.document import Asset
from ..measure.evaluator import AnimationEvaluator
from . import perchannel
from .state import (
    SELECTION_MARGIN,
    AnimationPlan,
    Geometry,
    length_matters,
    new_samplers,
    stored_as,
)

SHARE_START, SHARE_STEP, SHARE_ATTEMPTS, SHARE_AIM = 4.0, 4.0, 5, 0.85


def sampler_bytes(new: dict[int, NewSampler]) -> int:
    """Accessor bytes these samplers take (shared input times counted once)."""
    times = {n.times.astype(np.float32).tobytes() for n in new.values()}
    outputs = sum(
        n.output_values.size * COMPONENT_DTYPES[n.component_type].itemsize for n in new.values()
    )
    return sum(len(t) for t in times) + outputs


@dataclass(eq=False)
class ChannelCurves:
    """The LINEAR samplers of one path and width, laid end to end (perchannel.Curves), and
    each one's tolerance per unit of share [S] (1 / (chain depth × displacement scale))."""

    indices: list[int]
    curves: perchannel.Curves
    per_share: np.ndarray


def channel_curves(
    asset: Asset, plan: AnimationPlan, geometry: Geometry, rank: np.ndarray, lossless: dict
) -> list[ChannelCurves]:
    """Every LINEAR sampler that per-channel keys simplify (not constant, ≥ 3 keys), grouped
    by path and width, with its key ranks and tolerance factor; computed once per animation,
    since only the share changes from one attempt to the next."""
    chans = channels(asset.gltf["animations"][plan.index])
    depths = perchannel.chain_depths(asset.gltf, chans)
    groups: dict[tuple[str, int], list[tuple[int, np.ndarray, float]]] = {}
    chans = [
        channel
        for channel in chans
        if (sampler := plan.samplers[channel.sampler]).interpolation == "LINEAR"
        and not lossless[channel.sampler].constant
        and sampler.times.size >= 3
        and not length_matters(sampler)
    ]
    scales = perchannel.displacement_scales(
        chans, geometry.probes, geometry.arms, geometry.rest, geometry.parents
    )
    for channel, scale in zip(chans, scales.tolist(), strict=True):
        sampler = plan.samplers[channel.sampler]
        key_rank = rank[
            np.clip(np.searchsorted(plan.frames, sampler.times), 0, plan.frames.size - 1)
        ]
        width = sampler.values.shape[1]
        groups.setdefault((sampler.path, width), []).append(
            (channel.sampler, key_rank, 1.0 / depths[channel.node] / max(scale, 1e-12))
        )
    return [
        ChannelCurves(
            [index for index, _, _ in members],
            perchannel.Curves(
                [plan.samplers[index] for index, _, _ in members],
                [key_rank for _, key_rank, _ in members],
            ),
            np.array([factor for _, _, factor in members]),
        )
        for members in groups.values()
    ]


def _attempt_samplers(
    plan: AnimationPlan,
    groups: list[ChannelCurves],
    share: float,
    lossless: dict[int, NewSampler],
) -> dict[int, NewSampler]:
    """Every LINEAR sampler simplified on its own tolerance: `share` of the bound (scene
    units) split along its chain and divided by how far its values move the probes."""
    new = dict(lossless)
    for group in groups:
        kept_keys = group.curves.kept(share * group.per_share)
        for index, kept in zip(group.indices, kept_keys, strict=True):
            sampler = plan.samplers[index]
            values = sampler.values[kept]
            if sampler.path == "rotation":
                values = sign_continuous(values)
            new[index] = replace(new[index], times=sampler.times[kept], values=values)
    return new


Attempt = tuple[dict[int, NewSampler], float]  # an attempt's samplers and measured error


@dataclass(eq=False)
class ShareSearch:
    """One animation's share search: its plan, what it is measured with, the bound, how its
    fixed part is made (`fixed`: the lossless samplers and the curves, made at the first
    attempt made here: a search whose every attempt was made ahead never makes them);
    `known(factor)`: the attempt at that factor when it was made ahead (by `speculate`, in
    another process), else None; `record(factor, attempt)`: called with every attempt
    measured here."""

    plan: AnimationPlan
    evaluator: AnimationEvaluator
    target: float  # the bound × SELECTION_MARGIN (scene units)
    beat_bytes: int | None
    fixed: Callable[[], tuple[dict[int, NewSampler], list[ChannelCurves]]]
    known: Callable[[float], Attempt | None] | None = None
    record: Callable[[float, Attempt], None] | None = None
    _parts: tuple[dict[int, NewSampler], list[ChannelCurves]] | None = None

    @property
    def parts(self) -> tuple[dict[int, NewSampler], list[ChannelCurves]]:
        """(the lossless samplers, the curves), made once."""
        if self._parts is None:
            self._parts = self.fixed()
        return self._parts

    def attempt(
        self, factor: float, bytes_first: bool
    ) -> tuple[dict[int, NewSampler], float, bool]:
        """The samplers at `factor` × target, their re-measured error (exact above target /
        SHARE_STEP, a bound at most that below it), and whether they
        write at least `beat_bytes` bytes (`loses`). When they do
        not beat `beat_bytes`: with `bytes_first` not measured (NaN); otherwise measured
        only as far as `target / SHARE_STEP` (above it a larger share is not tried, so no
        share up to this one can win: the search ends, `per_channel_samplers`). An attempt
        made ahead was measured as far as target: the same value where the search reads
        it (up to target / SHARE_STEP, the same rows; above it, only that it is above)."""
        known = self.known(factor) if self.known is not None else None
        if known is not None:
            new, error = known
            loses = self.loses(new)
            return new, (np.nan if bytes_first and loses else error), loses
        lossless, groups = self.parts
        new = _attempt_samplers(self.plan, groups, self.target * factor, lossless)
        new = stored_as(new, self.plan.quantized)
        loses = self.loses(new)
        if bytes_first and loses:
            return new, np.nan, loses
        evaluator = self.evaluator
        rebuilt = {i: Sampler(n.times, n.values, n.interpolation, n.path) for i, n in new.items()}
        values = evaluator.stack.sample(rebuilt, evaluator.times)
        stop = self.target / SHARE_STEP if loses else self.target
        # the search compares the error with target and target / SHARE_STEP only
        error = evaluator.error_of(values, stop_above=stop, limit=self.target / SHARE_STEP)
        if self.record is not None:
            self.record(factor, (new, error))
        return new, error, loses

    def loses(self, new: dict[int, NewSampler]) -> bool:
        """These samplers write at least `beat_bytes` bytes."""
        return self.beat_bytes is not None and sampler_bytes(new) >= self.beat_bytes


def share_search(
    asset: Asset,
    plan: AnimationPlan,
    geometry: Geometry,
    rank: np.ndarray,
    evaluator: AnimationEvaluator,
    bound: float,
) -> ShareSearch:
    """One animation's share search, measured against the bound × SELECTION_MARGIN; its
    fixed part (the lossless samplers and the curves, which depend on neither the shared
    frames nor the share) made when first needed; `beat_bytes` and `known` are set when
    they are known. Measured on the 100 × 10,000 clip, whose copy makes every attempt
    ahead: 270-460 ms less before its shared frames are selected."""

    def fixed() -> tuple[dict[int, NewSampler], list[ChannelCurves]]:
        lossless = new_samplers(asset, plan, bounded=True, lossless_all=True)
        return lossless, channel_curves(asset, plan, geometry, rank, lossless)

    return ShareSearch(plan, evaluator, bound * SELECTION_MARGIN, None, fixed)


def speculate(search: ShareSearch, record: Callable[[float, Attempt], None]) -> None:
    """The search as it goes before `beat_bytes` is known (no attempt loses), `record`ing
    every attempt: run in a forked copy while the shared frames are selected, so that
    `per_channel_samplers` then finds the attempts its search makes made already (the same
    ones, up to where the byte count first ends it). It sets `record` on its own copy."""
    search.record = record
    per_channel_samplers(search)


def per_channel_samplers(search: ShareSearch) -> dict[int, NewSampler] | None:
    """Per-channel keys within the bound, re-measured on the probes (None: none found, or
    none that writes fewer than `beat_bytes` bytes). See the module docstring; going down,
    and halfway, an attempt that does not beat `beat_bytes` is not measured: going down it
    ends the search (smaller shares only keep more keys) but for the attempt halfway up to
    the failing share. An attempt that does not beat it and is not far enough within the
    bound to try a larger share ends the search too. Attempts `known` (made ahead by
    `speculate`) are taken instead of made again."""
    target = search.target
    factor, best = SHARE_START, None
    low, high = 0.0, np.inf  # largest share that passed or cannot win; smallest that failed
    for _ in range(SHARE_ATTEMPTS):
        new, error, loses = search.attempt(factor, bytes_first=high < np.inf)
        if np.isnan(error):  # too many bytes here: only a share above this one can win
            low = factor
            break
        if error > target / SHARE_STEP and loses:
            return best  # neither this share nor a smaller one writes fewer bytes
        aimed = SHARE_AIM * target / max(error, 1e-300)  # the next share's factor of this one
        if error <= target:
            best, low = new, factor
            if high < np.inf or error > target / SHARE_STEP:
                break
            factor *= min(aimed, SHARE_STEP)
        else:
            high = factor
            if best is not None:
                break
            factor *= max(aimed, 1.0 / SHARE_STEP)
    if low > 0 and high < np.inf:
        new, error, _ = search.attempt(float(np.sqrt(low * high)), bytes_first=True)
        if error <= target:
            best = new
    return best
