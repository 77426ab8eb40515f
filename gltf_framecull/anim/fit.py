"""Fitted key values on the kept frames: eq. (3) with keys chosen to rebuild every frame.

The paper rebuilds a removed frame by linear interpolation between the kept frames' own
values (eq. 3), so the error is zero at a kept frame and largest between. Letting the kept
keys move off the curve spreads that error to both sides of it: the keys x_k [K, C] are the
least-squares fit of the piecewise-linear curve they span to the original values v_f
[F, C] at every frame,

    minimize Σ_f |(1 − u_f) x_a(f) + u_f x_b(f) − v_f|²,

a and b the kept frames around frame f and u_f its fraction of the way (eq. 3). The normal
equations are tridiagonal: one solve of [K, K] (`solve_tridiagonal`, the Thomas algorithm)
for every column of every sampler at once, since the samplers of an animation
share the kept frames. The fit lowers the largest error by 12–31% on
motion capture, so the selection may remove frames against a larger limit and the fitted
keys still meet the bound (plan/planner.py; the bound itself is always re-measured on the
fitted keys, and restored frames or `pinned` keys repair it where it does not hold).

`pinned` kept frames keep their original values exactly (the curve then passes through
them, as in eq. 3). Rotations are fitted on sign-continuous quaternions and normalized
after; every fitted component stays within the original's range of that component.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import kernels
from .quaternion import normalize, sign_continuous


@dataclass(frozen=True, eq=False)
class FitColumns:
    """What fitting the samplers {index: (path, values [F, C] at `frames`)} reads, prepared
    once for every fit of them (`fit_columns`; the planner refits after each repair): the
    rotations made sign-continuous, every column side by side [F, C], each column's range."""

    frames: np.ndarray
    samplers: dict[int, tuple[str, np.ndarray]]
    columns: np.ndarray
    low: np.ndarray
    high: np.ndarray


def fit_columns(frames: np.ndarray, values: dict[int, tuple[str, np.ndarray]]) -> FitColumns:
    """The FitColumns of samplers {index: (path, values [F, C] at frames [F])}."""
    parts = [sign_continuous(v) if path == "rotation" else v for path, v in values.values()]
    columns = np.concatenate(parts, axis=1) if parts else np.zeros((frames.size, 0))
    return FitColumns(frames, values, columns, columns.min(axis=0), columns.max(axis=0))


def fit_samplers(fit: FitColumns, kept: np.ndarray, pinned: np.ndarray) -> dict[int, np.ndarray]:
    """Fitted keys [K, C] of every sampler of `fit` on the kept frames, in one solve
    (`fit_keys`): rotations fitted sign-continuous and normalized after."""
    if not fit.samplers:
        return {}
    widths = np.cumsum([v.shape[1] for _, v in fit.samplers.values()])[:-1]
    fitted = fit_keys(fit.frames, kept, pinned, fit.columns, (fit.low, fit.high))
    result = {}
    parts = np.split(fitted, widths, 1)
    for (index, (path, original)), keys in zip(fit.samplers.items(), parts, strict=True):
        if path == "rotation":
            keys = normalize(keys)
            degenerate = ~np.any(keys, axis=1)  # a fit through zero: the key as it was
            keys[degenerate] = original[kept][degenerate]
        result[index] = keys
    return result


def fit_keys(
    frames: np.ndarray,
    kept: np.ndarray,
    pinned: np.ndarray,
    values: np.ndarray,
    ranges: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Key values [K, C] at the kept frames (kept [F] bool, the first and last among them)
    whose linear interpolation is the least-squares fit of `values` [F, C] at `frames`
    [F] (s); keys at `pinned` [F] bool frames are the original values. Each key is clipped
    to its column's range: `ranges` (low, high) [C], when known, or that of `values`."""
    keys = np.flatnonzero(kept)
    count = keys.size
    if count < 2:
        return values[keys].copy()
    rows = np.arange(frames.size)
    segment = np.clip(np.searchsorted(keys, rows, side="right") - 1, 0, count - 2)
    a, b = keys[segment], keys[segment + 1]
    u = (frames - frames[a]) / (frames[b] - frames[a])
    fixed = pinned[keys]
    diagonal = np.bincount(segment, (1 - u) ** 2, count) + np.bincount(segment + 1, u**2, count)
    upper = np.bincount(segment, u * (1 - u), count)[:-1]
    # right-hand side [K, C]: Σ_f (1 − u_f) v_f on key a(f), Σ_f u_f v_f on key b(f), in
    # one compiled pass over the frames
    rhs = kernels.interpolation_sums(values, segment, u, count)
    # A pinned key is not an unknown: its row says x_k = v_k, and its known value moves
    # to the right-hand side of its neighbours' rows.
    known = values[keys]
    below, above = np.concatenate([[0.0], upper]), np.concatenate([upper, [0.0]])
    rhs[1:] -= np.where(fixed[:-1, None], upper[:, None] * known[:-1], 0.0)
    rhs[:-1] -= np.where(fixed[1:, None], upper[:, None] * known[1:], 0.0)
    rhs[fixed] = known[fixed]
    diagonal[fixed] = 1.0
    above[fixed] = 0.0  # row k's coupling to k + 1
    below[fixed] = 0.0  # row k's coupling to k − 1
    above[np.flatnonzero(fixed) - 1] = 0.0  # row k − 1's coupling to a pinned k
    below[np.minimum(np.flatnonzero(fixed) + 1, count - 1)] = 0.0
    fitted = solve_tridiagonal(below, diagonal, above, rhs)
    low, high = ranges if ranges is not None else (values.min(axis=0), values.max(axis=0))
    return np.clip(fitted, low, high)


def solve_tridiagonal(
    lower: np.ndarray, diagonal: np.ndarray, upper: np.ndarray, rhs: np.ndarray
) -> np.ndarray:
    """x [K, C] with lower[k] x[k − 1] + diagonal[k] x[k] + upper[k] x[k + 1] = rhs[k] [K, C]
    (lower[0] and upper[K − 1] unused), by the Thomas algorithm for every column at once
    (compiled: kernels.tridiagonal), stable without pivoting on the fit's normal equations,
    which are symmetric positive definite. Checked by its residual; where that is not small
    (a system far from diagonally dominant), solved again by LAPACK's banded solver
    (scipy), which pivots."""
    x = kernels.tridiagonal(
        np.asarray(lower, float), np.asarray(diagonal, float), np.asarray(upper, float),
        np.asarray(rhs, float),
    )  # fmt: skip
    count = diagonal.size
    residual = diagonal[:, None] * x - rhs
    residual[1:] += lower[1:, None] * x[:-1]
    residual[:-1] += upper[:-1, None] * x[1:]
    scale = np.abs(rhs).max(initial=0.0) + np.abs(diagonal).max(initial=0.0) * np.abs(x).max(
        initial=0.0
    )
    if np.isfinite(residual).all() and np.abs(residual).max(initial=0.0) <= 1e-10 * scale:
        return x
    from scipy.linalg import solve_banded  # rare: imported only here (0.2 s)

    banded = np.zeros((3, count))
    banded[0, 1:] = upper[:-1]  # banded[0, j]: row j − 1, column j
    banded[1] = diagonal
    banded[2, :-1] = lower[1:]  # banded[2, j]: row j + 1, column j
    return solve_banded((1, 1), banded, rhs)
