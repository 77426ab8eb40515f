"""Choose the frames to keep from the paper's scores.

`select_within_bound` is the error-bounded selection (the default mode): the paper's scores
give the order in which frames are tried (`removal_rank`), an error oracle decides each.

`select_by_thresholds` is the paper's rule as written: criterion 1 removes the frames whose
sum of joint accelerations is below T_a; criterion 2 removes, among the frames that remain,
those whose deviation of accelerations (eq. 2) is below T_d. The first and last frame are
always kept. Scores come from the original frames only (criteria.py), as in the paper.

`select_fraction` picks T_a and T_d so that a given fraction of the frames stays: the frames
to remove are shared evenly between the two criteria (criterion 1 takes the odd one), the
lowest sums first, then the lowest deviations among the rest. Each threshold is set halfway
between the last removed and the first kept score, so `select_by_thresholds` with the
returned thresholds removes the same frames whenever the scores do not tie at a threshold;
ties are broken by the other score, then by frame order.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Selection:
    """Kept frames of one animation.

    kept: [F] bool. ta, td: the thresholds in scene units (None: criterion not used).
    removed_by_sum / removed_by_deviation: frames each criterion removed.
    """

    kept: np.ndarray
    ta: float | None
    td: float | None
    removed_by_sum: int
    removed_by_deviation: int


def _interior(count: int) -> np.ndarray:
    return np.arange(1, count - 1) if count > 2 else np.zeros(0, dtype=np.int64)


def select_by_thresholds(
    sums: np.ndarray, deviations: np.ndarray, ta: float | None, td: float | None
) -> Selection:
    """The paper's rule: drop sum < T_a, then among the rest drop deviation < T_d. [F] → [F]."""
    kept = np.ones(sums.size, dtype=bool)
    interior = _interior(sums.size)
    by_sum = interior[sums[interior] < ta] if ta is not None else interior[:0]
    kept[by_sum] = False
    remaining = interior[kept[interior]]
    by_deviation = remaining[deviations[remaining] < td] if td is not None else remaining[:0]
    kept[by_deviation] = False
    return Selection(kept, ta, td, int(by_sum.size), int(by_deviation.size))


def _threshold(sorted_scores: np.ndarray, removed: int) -> float:
    """A value with exactly `removed` of the ascending scores strictly below it (no ties)."""
    if sorted_scores.size == 0:
        return 0.0
    if removed == 0:
        return float(sorted_scores[0])
    if removed == sorted_scores.size:
        return float(np.nextafter(sorted_scores[-1], np.inf))
    return float(0.5 * (sorted_scores[removed - 1] + sorted_scores[removed]))


def kept_count(frames: int, keep: float) -> int:
    """How many of `frames` frames `--keep keep` keeps: round(keep · F), at least the ends."""
    return int(min(frames, max(min(frames, 2), round(keep * frames))))


def select_fraction(sums: np.ndarray, deviations: np.ndarray, keep: float) -> Selection:
    """Keep `kept_count(F, keep)` frames, thresholds chosen as the module docstring says."""
    frames = sums.size
    interior = _interior(frames)
    remove = frames - kept_count(frames, keep)
    by_sum_count = remove - remove // 2
    order = interior[np.lexsort((interior, deviations[interior], sums[interior]))]
    by_sum = order[:by_sum_count]
    ta = _threshold(sums[order], by_sum_count)
    remaining = order[by_sum_count:]
    order = remaining[np.lexsort((remaining, sums[remaining], deviations[remaining]))]
    by_deviation = order[: remove // 2]
    td = _threshold(deviations[order], remove // 2)
    kept = np.ones(frames, dtype=bool)
    kept[by_sum] = False
    kept[by_deviation] = False
    return Selection(kept, ta, td, int(by_sum.size), int(by_deviation.size))


SpanError = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


def span_rows(
    before: np.ndarray, after: np.ndarray, parts: int = 2
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The evaluation rows strictly inside each span (before[i], after[i]) of frames, where
    frame f is row parts · f and the rows after it up to the next frame lie between them
    (parts = 2: frames and midpoints).

    Returns rows [R], owner [R] (the span each row belongs to) and offsets [S] (where each
    span's rows start), so `np.maximum.reduceat(error, offsets)` gives each span's maximum.
    """
    starts, lengths = parts * before + 1, parts * (after - before) - 1
    owner = np.repeat(np.arange(before.size), lengths)
    offsets = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    return starts[owner] + np.arange(owner.size) - offsets[owner], owner, offsets


def removal_rank(sums: np.ndarray, deviations: np.ndarray) -> np.ndarray:
    """Rank [F] of every frame as a removal candidate: the paper's criteria as an order.

    Lowest sum of accelerations first (criterion 1), then lowest deviation (criterion 2),
    then the bit-reversed frame number (`spread_order`). The ends (NaN scores) rank last;
    they are never removed anyway.

    Ties are common: a held pose, a constant spin or a constant walk cycle's frames all
    score alike. In frame order their ranks would rise along the clip, and
    `select_within_bound`, which removes the candidates that rank lower than both
    neighbours, would remove one frame of such a run per round: N rounds for N frames.
    Spread out, about every other frame of a tied run is a local minimum, and the run takes
    about log N rounds.
    """
    frames = np.arange(sums.size)
    order = np.lexsort(
        (
            spread_order(sums.size),
            np.nan_to_num(deviations, nan=np.inf),
            np.nan_to_num(sums, nan=np.inf),
        )
    )
    rank = np.empty(sums.size, dtype=np.int64)
    rank[order] = frames
    return rank


def spread_order(count: int) -> np.ndarray:
    """[count] each index with its bits reversed (a permutation when count is a power of
    two, distinct values always): 0, 4, 2, 6, 1, 5, 3, 7 for 8, so that neighbours are far
    apart in the order."""
    bits = max(1, (count - 1).bit_length())
    index = np.arange(count, dtype=np.int64)
    reversed_bits = np.zeros(count, dtype=np.int64)
    for bit in range(bits):
        reversed_bits |= ((index >> bit) & 1) << (bits - 1 - bit)
    return reversed_bits


def select_within_bound(
    rank: np.ndarray,
    span_error: SpanError,
    bound: float | np.ndarray,
    fixed: np.ndarray | None = None,
    screen: SpanError | None = None,
) -> np.ndarray:
    """Remove as many frames as the bound allows, in the order of `rank`. Returns kept [F].

    `span_error(frames, before, after)` gives, for each candidate frame, the largest error
    over the times between its kept neighbours `before` and `after` when it is removed
    (everything else as it is). Each round removes the passing candidates that rank lower
    than their passing neighbours, so no two neighbours go in the same round and every
    check stays valid. Rounds repeat until no candidate passes.

    Without `screen`, every candidate whose neighbours changed is measured by `span_error`
    (vectorized over them). With `screen`, a cheaper measure at part of each span (e.g. the
    candidate's own frame, where most failing removals fail), those candidates are screened
    first: one over the bound there fails; one within it passes provisionally, and
    `span_error` (which may then skip what `screen` measured: the candidate's error is the
    larger of the two) is asked only of the provisional candidates that the round would
    remove, again until every one the round removes is measured whole. A removal is thus
    always checked over its whole span, but a candidate that a lower-ranking neighbour's
    removal changes again is not measured whole first.

    `bound` may be one value or one per frame [F]; `fixed` [F] bool marks frames that are
    never removed besides the first and last (several curves laid end to end).
    """
    frames = rank.size
    kept = np.ones(frames, dtype=bool)
    if frames < 3:
        return kept
    # equal ranks (keys merged within the frame tolerance) broken by position: with unique
    # ranks the lowest passing candidate is always picked, so every round removes a frame
    rank = np.argsort(np.argsort(rank, kind="stable"), kind="stable")
    error = np.full(frames, np.inf)
    whole = np.ones(frames, dtype=bool)  # error[f] is over f's whole span (not a screen)
    movable = np.ones(frames, dtype=bool) if fixed is None else ~fixed
    movable[[0, frames - 1]] = False
    limit = np.broadcast_to(np.asarray(bound, dtype=float), (frames,))
    dirty = movable.copy()
    while True:
        positions = np.flatnonzero(kept)
        inner = positions[1:-1]
        before, after = positions[:-2], positions[2:]
        check = np.flatnonzero(dirty[inner])
        if check.size:
            measure = span_error if screen is None else screen
            error[inner[check]] = measure(inner[check], before[check], after[check])
            whole[inner[check]] = screen is None
            dirty[inner[check]] = False
        picked = _pick(rank, inner, before, after, error, whole, limit, span_error)
        if not picked.any():
            return kept
        removed = inner[picked]
        kept[removed] = False
        neighbours = np.concatenate([before[picked], after[picked]])
        dirty[neighbours] = movable[neighbours]
        error[removed] = np.inf


def _pick(
    rank: np.ndarray,
    inner: np.ndarray,
    before: np.ndarray,
    after: np.ndarray,
    error: np.ndarray,
    whole: np.ndarray,
    limit: np.ndarray,
    span_error: SpanError,
) -> np.ndarray:
    """[C] the candidates `inner` a round removes: passing ones that rank lower than their
    passing neighbours, each measured over its whole span first (`error` and `whole` [F]
    updated for those that were only screened; one that fails is not picked, and the
    round picks again)."""
    last = np.iinfo(np.int64).max
    while True:
        passing = error[inner] <= limit[inner]
        key = np.where(passing, rank[inner], last)
        left = np.concatenate([[last], key[:-1]])
        right = np.concatenate([key[1:], [last]])
        picked = passing & (key < left) & (key < right)
        unmeasured = np.flatnonzero(picked & ~whole[inner])
        if not unmeasured.size:
            return picked
        candidates = inner[unmeasured]
        span = span_error(candidates, before[unmeasured], after[unmeasured])
        error[candidates] = np.maximum(error[candidates], span)
        whole[candidates] = True
