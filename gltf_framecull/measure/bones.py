"""The error of the probe points that one matrix moves alone, from that matrix's change.

Every static probe point (a hull point of one joint's vertices, a hull point of a rigid
mesh, a virtual point; measure/cover.py) moves with one matrix: the joint matrix
J = world(joint) · inverseBind of a skin joint, or the world matrix of a node, times the
weight sum S of the vertices it stands for. The inverse bind matrix is folded into the
point once (`bone_points` keeps q = inverseBind · p, the point in the joint's frame), so
every point follows the world matrix W_b of one node, its bone. Between the original (W_b)
and another pose (W'_b) such a point moves by

    e(q) = S · |D_b q̃|,   D_b = W'_b − W_b  (the top 3 × 4 rows),  q̃ = (q, 1),

and |D_b q̃|² = q̃ᵀ (D_bᵀ D_b) q̃ is a quadratic form: ten monomials of q (`monomials`)
against ten coefficients of D_bᵀ D_b (`form_coefficients`). So the largest error of a
bone's n_b points at R times is one [n_b, 10] × [10, R] product, and no skinned position is
computed. The points are centred on their bone's centroid c_b first (the translation column
of D_b becomes D_b c̃_b), so the form's terms are of the size of the error, not of the
model's offset from its origin: the product is exact to float64 rounding of the error itself.

Each bone is first bounded on the 8 corners of its points' oriented box (`oriented_box`),
moved by D_b directly: the box holds every point and |D q̃| is convex, so the largest corner
value bounds every point's. When only "is the error within a limit?" is asked (the
selection), a bone whose corners are within the limit needs no more; with `pass_fail`, a
bone whose bounding sphere is (S (|D_b c̃_b| + ‖D_b‖_F ρ_b), ρ_b its points' largest
distance from their centroid c_b) is not evaluated at its corners either. When the largest error
itself is asked (the final measure), the same bound is a branch and bound: the 6 points of a
bone that lie furthest along its box axes (`oriented_box` too, real points of the set) give
each row a value that some point reaches, and only the bones whose corners exceed that
value are evaluated point by point; the others cannot hold the row's maximum. Both answers
are the same as point by point; in the first, values at or below the limit may be larger.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import kernels
from ..anim.pose import runs


@dataclass(frozen=True, eq=False)
class BonePoints:
    """Static probe points (in their bone's frame) grouped by the one node matrix that
    moves each.

    nodes [B]: the node whose world matrix a bone follows; centroids [B, 3]; forms: per bone
    [n_b, 10] the monomials of its points (centred) times S²; count: the points in all;
    corners: [B, 4, 8] each bone's box corners (homogeneous, columns) times its largest S;
    extremes: [B, 4, 6] each bone's extreme points (`oriented_box`; homogeneous, columns)
    times their S; spheres: [B, 5] each bone's centroid, the largest distance of its points
    from it and its largest S (`largest_errors` with pass_fail)."""

    nodes: np.ndarray
    centroids: np.ndarray
    forms: list[np.ndarray]
    count: int
    corners: np.ndarray | None = None
    extremes: np.ndarray | None = None
    spheres: np.ndarray | None = None

    @property
    def size(self) -> int:
        return self.nodes.size


def monomials(points: np.ndarray) -> np.ndarray:
    """[P, 10] the monomials (x², y², z², xy, xz, yz, x, y, z, 1) of points [P, 3]."""
    x, y, z = points.T
    ones = np.ones_like(x)
    return np.stack([x * x, y * y, z * z, x * y, x * z, y * z, x, y, z, ones], axis=1)


def _principal_axes(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(axes [3, 3] as rows, the points' coordinates along them [P, 3]), about the mean."""
    centred = points - points.mean(axis=0)
    _, _, axes = np.linalg.svd(centred, full_matrices=False)
    axes = np.vstack([axes, np.zeros((3 - axes.shape[0], 3))]) if axes.shape[0] < 3 else axes
    return axes, centred @ axes.T


_CORNERS = np.array([[(k >> i) & 1 for i in range(3)] for k in range(8)], dtype=bool)


def oriented_box(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(the corners [8, 3] of a box that holds points [P, 3], along their principal axes;
    [6] indices of the points lowest and highest along each of those axes, which touch the
    box, repeated when fewer), from one decomposition of the points."""
    axes, along = _principal_axes(points)
    low, high = along.min(axis=0), along.max(axis=0)
    corners = points.mean(axis=0) + np.where(_CORNERS, high, low) @ axes
    return corners, np.concatenate([along.argmin(axis=0), along.argmax(axis=0)])


def group_points(bones: np.ndarray, points: np.ndarray, scales: np.ndarray) -> BonePoints:
    """Points [P, 3] on bone ids [P] (any integers) with weight sums S [P] → `BonePoints`:
    the distinct bones [B], each bone's centroid [B, 3], its forms [n_b, 10] (monomials ×
    S²), its box corners [B, 4, 8] (homogeneous columns × the bone's largest S) and its
    extreme points [B, 4, 6] (homogeneous columns × their S)."""
    order = np.argsort(bones, kind="stable")
    bones, points, scales = bones[order], points[order], scales[order]
    distinct, starts = np.unique(bones, return_index=True)
    ends = np.append(starts[1:], bones.size)
    centroids = np.array(
        [points[a:b].mean(axis=0) for a, b in zip(starts, ends, strict=True)]
    ).reshape(-1, 3)
    forms = [
        monomials(points[a:b] - centroids[k]) * (scales[a:b, None] ** 2)
        for k, (a, b) in enumerate(zip(starts, ends, strict=True))
    ]
    corners, extremes, spheres = [], [], []
    for k, (a, b) in enumerate(zip(starts, ends, strict=True)):
        box, extreme = oriented_box(points[a:b])
        corners.append(np.c_[box, np.ones(8)].T * scales[a:b].max())
        picked = a + extreme
        extremes.append(np.c_[points[picked], np.ones(6)].T * scales[picked])
        radius = np.linalg.norm(points[a:b] - centroids[k], axis=1).max()
        spheres.append([*centroids[k], radius, scales[a:b].max()])
    corners = np.array(corners).reshape(-1, 4, 8)
    extremes = np.array(extremes).reshape(-1, 4, 6)
    spheres = np.array(spheres).reshape(-1, 5)
    return BonePoints(distinct, centroids, forms, points.shape[0], corners, extremes, spheres)


def form_coefficients(change: np.ndarray, centroids: np.ndarray) -> np.ndarray:
    """[..., 10] the coefficients of |D q̃|² in the monomials of q = p − c, for matrix
    changes D [..., 3, 4] and centroids c [..., 3] (broadcast, e.g. [R, B, 3, 4] with
    [B, 3]); in the order of `monomials`."""
    linear = change[..., :3]
    offset = change[..., 3] + np.einsum("...ij,...j->...i", linear, centroids)
    gram = np.swapaxes(linear, -1, -2) @ linear  # [..., 3, 3]
    cross = np.einsum("...ki,...k->...i", linear, offset)  # [..., 3]
    return np.concatenate(
        [
            gram[..., [0, 1, 2], [0, 1, 2]],
            2.0 * gram[..., [0, 0, 1], [1, 2, 2]],
            2.0 * cross,
            np.sum(offset * offset, axis=-1, keepdims=True),
        ],
        axis=-1,
    )


def largest_errors(
    bones: BonePoints,
    reference: np.ndarray,
    posed: np.ndarray,
    limit: float | None = None,
    rows: np.ndarray | None = None,
    pass_fail: bool = False,
) -> np.ndarray:
    """[R] the largest S · |D_b q̃| over every point of every bone, between bone matrices
    `reference` and `posed` [R, B, 3, 4] (scene units); with `rows` [R], reference [T, B, 3,
    4] holds more rows and row r of `posed` is compared with its row rows[r]. With `limit`, a
    row whose every bone's box corners are within it may report their bound instead
    (≤ limit); with `pass_fail` too, a bone whose bounding sphere is within it may report
    that bound (≤ limit, cheaper and looser: for callers that only ask whether each row is
    within the limit)."""
    count = posed.shape[0]
    if bones.size == 0:
        return np.zeros(count)
    rows = np.arange(count) if rows is None else rows
    if bones.corners is None or bones.extremes is None:
        change = posed - reference[rows]  # [R, B, 3, 4]
        coefficients = form_coefficients(change, bones.centroids)  # [R, B, 10]
        worst = np.stack(
            [(form @ coefficients[:, b].T).max(axis=0) for b, form in enumerate(bones.forms)]
        )
        return np.sqrt(np.maximum(worst.max(axis=0), 0.0))
    if limit is None:
        upper = kernels.squared_reach(posed, reference, rows, bones.corners)  # ≥ every point's
        worst = kernels.squared_reach(posed, reference, rows, bones.extremes)  # real points
        need = upper > worst.max(axis=0)
    else:
        spheres = bones.spheres if pass_fail else None
        worst = kernels.squared_reach(posed, reference, rows, bones.corners, spheres, limit)
        need = worst > limit * limit
    _exact_where(bones, (posed, reference, rows), need, worst)
    return np.sqrt(np.maximum(worst.max(axis=0), 0.0))


def _exact_where(
    bones: BonePoints,
    poses: tuple[np.ndarray, np.ndarray, np.ndarray],
    need: np.ndarray,
    worst: np.ndarray,
) -> None:
    """Set worst[b, r] [B, R] to the exact largest squared error of bone b's points at row r
    wherever need[b, r], for poses (posed [R, B, 3, 4], reference [T, B, 3, 4], rows [R] of
    reference): one coefficient computation for all those pairs, one product per bone."""
    bone_of, row_of = np.nonzero(need)  # bone-major
    if bone_of.size == 0:
        return
    posed, reference, rows = poses
    change = posed[row_of, bone_of] - reference[rows[row_of], bone_of]
    coefficients = form_coefficients(change, bones.centroids[bone_of])
    for start, end in runs(bone_of):
        bone = int(bone_of[start])
        values = bones.forms[bone] @ coefficients[start:end].T  # [n_b, pairs]
        worst[bone, row_of[start:end]] = values.max(axis=0)
