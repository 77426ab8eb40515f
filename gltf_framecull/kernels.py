"""The compiled inner loops (`_kernels.c`, `_posing.c`, `_fitting.c`, built at install):
loops that NumPy ran as many small batched products, temporaries or small calls, and that a
profile of long clips put first.

- `trs`: local matrices T · R(q) · S [F, N, 4, 4] (anim/pose.trs_matrices);
- `compose`: parent · child products down a hierarchy, in place (anim/pose.world_matrices),
  one pass over the nodes in parent-first order, whatever the depth;
- `pose_rows`: the same two, row by row, from stacked sampler values, keeping only what is
  asked of each row (anim/pose.stacked_pose): the same bits as `trs` then `compose`;
- `rebuild_rows`: sampler values at evaluation rows rebuilt from kept frames, slerp and
  lerp (measure/evaluator.AnimationEvaluator.reconstruct: eq. 3 of the paper);
- `slerp_pairs`, `slerp_keys`: slerp of pairs of quaternions (anim/quaternion.slerp; also
  as three.js's `Quaternion.slerpFlat` plays them), and of key sequences at many rows, each
  key normalized and each interval's arc taken once (anim/sample._slerp_keys): the same
  bits either way;
- `curve_errors`: one channel's error where its keys are rebuilt between kept keys
  (plan/perchannel.Curves), the interpolation and the channel's measure in one pass;
- `squared_reach`: the largest |D x|² of each bone over a few columns x (measure/bones.py);
- `interpolation_sums`, `tridiagonal`: the least-squares fit of keys (anim/fit.py): the
  right-hand side of its normal equations in one pass over the frames, and a tridiagonal
  system solved for many right-hand sides at once by the Thomas algorithm.

Each takes and returns float64 arrays with the shapes given; they are made contiguous here,
so the C code reads flat buffers. Every product sums its terms in index order, without fused
multiply-add: the same bits on every machine.
"""

from __future__ import annotations

import numpy as np

from ._kernels import compose as _compose
from ._kernels import curve_errors as _curve_errors
from ._kernels import interpolation_sums as _interpolation_sums
from ._kernels import pose_rows as _pose_rows
from ._kernels import rebuild_rows as _rebuild_rows
from ._kernels import slerp_keys as _slerp_keys
from ._kernels import slerp_pairs as _slerp_pairs
from ._kernels import squared_reach as _squared_reach
from ._kernels import tridiagonal as _tridiagonal
from ._kernels import trs as _trs


def _flat(values: np.ndarray, dtype: type = np.float64) -> np.ndarray:
    return np.ascontiguousarray(values, dtype=dtype)


def trs(
    translation: np.ndarray, rotation: np.ndarray, scale: np.ndarray, renormalize: bool = True
) -> np.ndarray:
    """Matrices [..., 4, 4] T · R · S of translations [..., 3], quaternions (x, y, z, w)
    [..., 4] and scales [..., 3] (the leading shapes equal); with renormalize each
    quaternion is divided by its length first, otherwise used as it is (as three.js's
    `Matrix4.compose`)."""
    shape = rotation.shape[:-1]
    if translation.shape[:-1] != shape or scale.shape[:-1] != shape:
        raise ValueError(
            f"T/R/S shapes differ: {translation.shape}, {rotation.shape}, {scale.shape}"
        )
    out = np.empty((*shape, 4, 4))
    _trs(_flat(translation), _flat(rotation), _flat(scale), out, renormalize)
    return out


def compose(matrices: np.ndarray, nodes: np.ndarray, parents: np.ndarray) -> None:
    """In place over matrices [F, N, 4, 4] (C-contiguous float64): for each node n of
    `nodes` [K] in the order given, which lists a parent before its children,
    M[:, n] = M[:, parents[n]] · M[:, n] (parents [N], every listed node's parent ≥ 0)."""
    if matrices.dtype != np.float64 or not matrices.flags.c_contiguous:
        raise ValueError("compose works in place on a C-contiguous float64 array")
    if matrices.ndim != 4 or matrices.shape[2:] != (4, 4):
        raise ValueError(f"compose takes matrices [F, N, 4, 4], not {matrices.shape}")
    count = matrices.shape[1]
    if parents.size != count:
        raise ValueError(f"{parents.size} parents for {count} nodes")
    _compose(matrices, _flat(nodes, np.int64), _flat(parents, np.int64), count)


def pose_rows(
    rest: tuple[np.ndarray, np.ndarray, np.ndarray],
    values: tuple[np.ndarray, np.ndarray],
    sources: np.ndarray,
    fixed: tuple[np.ndarray, np.ndarray],
    hierarchy: tuple[np.ndarray, np.ndarray],
    renormalize: bool,
    gather: np.ndarray,
    points: np.ndarray,
    whole: bool,
    out: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Row by row, the world matrices that `trs` then `compose` give (the same bits), from
    local T/R/S that are the rest values `rest` (translation [N, 3], rotation [N, 4], scale
    [N, 3]) except where sampler values `values` (rotation [R, S, 4], other [R, W]) drive
    them: node n's translation from columns sources[n, 0] to + 3 of `other`, its rotation
    from slot sources[n, 1], its scale from columns sources[n, 2] to + 3 (sources [N, 3],
    −1: the rest value); the nodes with `fixed` (matrices [N, 4, 4], flags [N] bool) take
    that matrix; `hierarchy` = (the nodes below the roots in parent-first order [K],
    parents [N]). Returns the top 3 × 4 rows of the `gather` nodes' matrices [R, B, 3, 4],
    the world positions of the `points` nodes [R, J, 3], and every matrix [R, N, 4, 4]
    when `whole` (else None); `out`: C-contiguous float64 arrays of the first two shapes to
    write them into (e.g. rows of larger arrays), instead of new ones."""
    rotation, other = values
    rows, slots, nodes = other.shape[0], rotation.shape[1], sources.shape[0]
    if rotation.shape != (rows, slots, 4) or other.ndim != 2 or sources.shape != (nodes, 3):
        raise ValueError(f"pose_rows: {rotation.shape}, {other.shape}, {sources.shape}")
    shapes = ((rows, gather.size, 3, 4), (rows, points.size, 3))
    if out is None:
        gathered, positions = (np.empty(shape) for shape in shapes)
    else:
        gathered, positions = out
        for array, shape in zip(out, shapes, strict=True):
            if array.shape != shape or array.dtype != np.float64 or not array.flags.c_contiguous:
                raise ValueError(f"pose_rows writes into C-contiguous float64 {shape}")
    world = np.empty((rows, nodes, 4, 4) if whole else 0)
    matrices, flags = fixed
    order, parents = hierarchy
    _pose_rows(
        *(_flat(r) for r in rest), _flat(rotation), _flat(other), _flat(sources, np.int64),
        _flat(matrices), _flat(flags, np.int64), _flat(order, np.int64),
        _flat(parents, np.int64), renormalize, _flat(gather, np.int64), gathered,
        _flat(points, np.int64), positions, world, nodes, rows, slots, other.shape[1],
    )
    return gathered, positions, world if whole else None


def squared_reach(
    posed: np.ndarray,
    reference: np.ndarray,
    rows: np.ndarray,
    columns: np.ndarray,
    spheres: np.ndarray | None = None,
    limit: float = np.inf,
) -> np.ndarray:
    """[B, R] the largest |D_b x|² over the homogeneous columns x [B, 4, K] of each bone, for
    the matrix changes D = posed[r] − reference[rows[r]] (posed [R, B, 3, 4], reference
    [T, B, 3, 4], rows [R] in [0, T)); NaN where a value is NaN. With `spheres` [B, 5]
    (each bone's centre c, radius ρ and scale S: every point it stands for within ρ of c,
    times at most S), a pair whose bound S (|D c̃| + ‖D‖_F ρ), inflated by 1e-12 for its
    rounding, is within `limit` reports that bound's square instead of its columns'."""
    if posed.ndim != 4 or posed.shape[2:] != (3, 4) or columns.ndim != 3:
        raise ValueError(f"squared_reach takes [R, B, 3, 4] and [B, 4, K], not {posed.shape}")
    count, bones = posed.shape[:2]
    if reference.ndim != 4 or reference.shape[1:] != posed.shape[1:] or rows.shape != (count,):
        raise ValueError(f"reference {reference.shape} and rows {rows.shape} for {posed.shape}")
    if columns.shape[:2] != (bones, 4):
        raise ValueError(f"columns {columns.shape} for {bones} bones")
    if spheres is not None and spheres.shape != (bones, 5):
        raise ValueError(f"spheres {spheres.shape} for {bones} bones")
    width = columns.shape[2]
    out = np.empty((bones, count))
    if out.size:
        _squared_reach(
            _flat(posed), _flat(reference), _flat(rows, np.int64), _flat(columns),
            np.empty(0) if spheres is None else _flat(spheres), float(limit), out,
            count, bones, width, reference.shape[0],
        )
    return out


PAIRS_AS_GIVEN, PAIRS_NORMALIZED, PAIRS_AS_THREEJS = 0, 1, 2  # slerp_pairs' modes (_kernels.c)


def slerp_pairs(
    q0: np.ndarray, q1: np.ndarray, u: np.ndarray, normalize: bool, threejs: bool = False
) -> np.ndarray:
    """[M, 4] slerp of quaternions q0, q1 [M, 4] at fractions u [M] along the shorter arc,
    each quaternion divided by its length first when `normalize` (zero stays zero); below
    an arc sine of 1e-6 the normalized lerp. `threejs`: as three.js's `slerpFlat` plays
    them instead (anim/quaternion.slerp_as_threejs; `normalize` is then not read)."""
    out = np.empty((q0.shape[0], 4))
    mode = PAIRS_AS_THREEJS if threejs else PAIRS_NORMALIZED if normalize else PAIRS_AS_GIVEN
    _slerp_pairs(_flat(q0), _flat(q1), _flat(u), out, mode)
    return out


def rebuild_rows(
    base: tuple[np.ndarray, np.ndarray],
    keys: tuple[np.ndarray, np.ndarray],
    slots: np.ndarray,
    columns: np.ndarray,
    rows: np.ndarray,
    spans: tuple[np.ndarray, np.ndarray],
    u: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(rotation [R, S, 4], other [R, W]): the rows `rows` [R] of the base values (rotation
    [T, S, 4], other [T, W]) with rotation slots[d] [D] the slerp (as `slerp_pairs` of unit
    quaternions) at u [R] between the unit keys (rotation [F, D, 4], other [F, V]) of frames
    spans = (before [R], after [R]), and columns[v] [V] of other their lerp."""
    rotation, other = base
    key_rotation, key_other = keys
    before, after = spans
    count = rows.size
    out = (np.empty((count, *rotation.shape[1:])), np.empty((count, other.shape[1])))
    _rebuild_rows(
        _flat(rotation), _flat(other), _flat(key_rotation), _flat(key_other),
        _flat(slots, np.int64), _flat(columns, np.int64), _flat(rows, np.int64),
        _flat(before, np.int64), _flat(after, np.int64), _flat(u), *out,
        rotation.shape[0], rotation.shape[1], other.shape[1], key_rotation.shape[0],
        slots.size, columns.size,
    )
    return out


def slerp_keys(keys: np.ndarray, interval: np.ndarray, u: np.ndarray) -> np.ndarray:
    """[F, S, 4] S sequences of quaternion keys [K, S, 4] (K ≥ 2) at F rows, row f at the
    fraction u[f] of the interval interval[f] (0 ≤ interval < K − 1): the same bits as
    `slerp_pairs(keys[interval], keys[interval + 1], u, normalize=True)`, with each key
    normalized and each interval's arc taken once."""
    if keys.ndim != 3 or keys.shape[2] != 4:
        raise ValueError(f"slerp_keys takes keys [K, S, 4], not {keys.shape}")
    count, width = keys.shape[:2]
    out = np.empty((interval.size, width, 4))
    _slerp_keys(_flat(keys), _flat(interval, np.int64), _flat(u), out, count, width)
    return out


CURVE_KINDS = {"rotation": 0, "translation": 1, "scale": 2}  # any other path: kind 3


def curve_errors(
    path: str,
    times: np.ndarray,
    evaluation: np.ndarray,
    values: np.ndarray,
    original: np.ndarray,
    rows: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
) -> np.ndarray:
    """[R] the error at evaluation times evaluation[rows] [R] (s) of a curve with keys at
    times [K] and values [K, C], rebuilt between keys a [R] and b [R], against the original
    values there (original [E, C]), in channel units: for rotations (unit quaternions, C =
    4) the angle in radians of the slerp (as `slerp_pairs`) to the original; for
    translations the distance of the lerp; for scales the largest relative difference (to
    |original| ≥ 1e-12); otherwise the sum of absolute differences (morph weights)."""
    count, width = values.shape
    out = np.empty(rows.size)
    if rows.size:
        _curve_errors(
            CURVE_KINDS.get(path, 3), _flat(times), _flat(evaluation), _flat(values),
            _flat(original), _flat(rows, np.int64), _flat(a, np.int64), _flat(b, np.int64),
            out, count, evaluation.size, width,
        )
    return out


def tridiagonal(
    lower: np.ndarray, diagonal: np.ndarray, upper: np.ndarray, rhs: np.ndarray
) -> np.ndarray:
    """x [K, C] with lower[k] x[k − 1] + diagonal[k] x[k] + upper[k] x[k + 1] = rhs[k] for
    every column (lower[0] and upper[K − 1] not read; K ≥ 1), by the Thomas algorithm:
    elimination without pivoting, stable for symmetric positive definite or diagonally
    dominant systems; a zero pivot elsewhere gives inf or NaN."""
    count = diagonal.size
    if lower.shape != (count,) or upper.shape != (count,) or rhs.ndim != 2 or not count:
        raise ValueError(f"tridiagonal takes [K] × 3 and [K, C], not {diagonal.shape}, {rhs.shape}")
    if rhs.shape[0] != count:
        raise ValueError(f"rhs {rhs.shape} for {count} rows")
    out = np.empty(rhs.shape)
    _tridiagonal(_flat(lower), _flat(diagonal), _flat(upper), _flat(rhs), out, count, rhs.shape[1])
    return out


def interpolation_sums(
    values: np.ndarray, segment: np.ndarray, u: np.ndarray, count: int
) -> np.ndarray:
    """[K, C] for values [F, C] at frames in segments segment [F] (0 ≤ segment ≤ K − 2) at
    fractions u [F]: row k = Σ (1 − u_f) v_f over the frames of segment k + Σ u_f v_f over
    those of segment k − 1, each sum in frame order (the products rounded, then added)."""
    frames, width = values.shape
    if segment.shape != (frames,) or u.shape != (frames,) or count < 2:
        raise ValueError(f"interpolation_sums: {values.shape}, {segment.shape}, {u.shape}")
    out = np.empty((count, width))
    _interpolation_sums(
        _flat(values), _flat(segment, np.int64), _flat(u), out, frames, width, count
    )
    return out
