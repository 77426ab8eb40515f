"""The error of single-matrix probe points from the matrix change (measure/bones.py), checked
against moving every point by both matrices and measuring the distance."""

from __future__ import annotations

import numpy as np
import pytest

from gltf_framecull import kernels
from gltf_framecull.measure import cover
from gltf_framecull.measure.bones import BonePoints, group_points, largest_errors


def _direct(
    bones: np.ndarray, points: np.ndarray, scales: np.ndarray, a: np.ndarray, b: np.ndarray
) -> np.ndarray:
    """[R] max over points of S · |(B_b − A_b) p̃|, each point moved by its bone's matrices."""
    homogeneous = np.c_[points, np.ones(len(points))]
    moved = np.einsum("rpij,pj->rpi", b[:, bones] - a[:, bones], homogeneous)
    return (scales * np.linalg.norm(moved, axis=-1)).max(axis=1)


@pytest.mark.parametrize("offset", [0.0, 1e3])
def test_largest_errors_match_moving_every_point(offset: float) -> None:
    """Random bones, points (also 1000 units from the origin, where the quadratic form would
    cancel without centring) and matrices: the same maxima to float64 rounding."""
    rng = np.random.default_rng(7)
    count, bone_count, rows = 300, 5, 9
    bones = rng.integers(0, bone_count, count)
    points = rng.normal(size=(count, 3)) + offset
    scales = rng.uniform(0.5, 1.0, count)
    a = rng.normal(size=(rows, bone_count, 3, 4))
    b = a + rng.normal(scale=1e-4, size=a.shape)
    grouped = group_points(bones, points, scales)
    every_point = BonePoints(grouped.nodes, grouped.centroids, grouped.forms, count)
    expected = _direct(bones, points, scales, a, b)
    distinct = grouped.nodes
    for measured in (grouped, every_point):  # branch and bound, and every point of every bone
        got = largest_errors(measured, a[:, distinct], b[:, distinct])
        np.testing.assert_allclose(got, expected, rtol=1e-7)


def test_branch_and_bound_is_exact_where_bones_compete() -> None:
    """Bones of very different sizes and changes, so that the worst bone changes from row to
    row and most bones are skipped: the exact maxima still, row by row."""
    rng = np.random.default_rng(5)
    count, bone_count, rows = 600, 12, 50
    bones = rng.integers(0, bone_count, count)
    points = rng.normal(size=(count, 3)) * rng.uniform(0.01, 2.0, (bone_count, 3))[bones]
    scales = rng.uniform(0.2, 1.0, count)
    a = rng.normal(size=(rows, bone_count, 3, 4))
    b = a + rng.normal(scale=1e-3, size=a.shape) * rng.uniform(0, 1, (rows, bone_count, 1, 1))
    grouped = group_points(bones, points, scales)
    expected = _direct(bones, points, scales, a, b)
    got = largest_errors(grouped, a[:, grouped.nodes], b[:, grouped.nodes])
    np.testing.assert_allclose(got, expected, rtol=1e-9)
    worst_bone = np.argmax(
        [[_direct(bones[bones == k], points[bones == k], scales[bones == k], a[r:r + 1],
                  b[r:r + 1])[0] for k in range(bone_count)] for r in range(rows)], axis=1)
    assert np.unique(worst_bone).size > 3  # the maximum moves between bones


@pytest.mark.parametrize("limit", [None, 2e-3])
def test_rows_of_a_longer_reference_are_the_rows_taken_out(limit: float | None) -> None:
    """Comparing with rows of a longer reference in place gives the bits of taking those
    rows out first, for the exact maxima and for the answers against a limit."""
    rng = np.random.default_rng(13)
    count, bone_count, rows = 200, 5, 30
    bones = rng.integers(0, bone_count, count)
    grouped = group_points(bones, rng.normal(size=(count, 3)), rng.uniform(0.5, 1.0, count))
    reference = rng.normal(size=(80, bone_count, 3, 4))[:, grouped.nodes]
    at = rng.integers(0, 80, rows)
    posed = reference[at] + rng.normal(scale=1e-3, size=(rows, *reference.shape[1:]))
    taken = largest_errors(grouped, reference[at], posed, limit)
    np.testing.assert_array_equal(largest_errors(grouped, reference, posed, limit, at), taken)
    assert np.all(taken > 0)


def test_hulls_and_distinct_points_give_the_same_bound(monkeypatch: pytest.MonkeyPatch) -> None:
    """Hulling a joint's vertices drops only points inside the hull: the largest error over
    the kept points is the same with and without hulls (and duplicates are dropped)."""
    rng = np.random.default_rng(3)
    vertices, joint_count = 500, 4
    positions = np.concatenate([rng.normal(size=(vertices - 50, 3)), np.zeros((50, 3))])
    joints = rng.integers(0, joint_count, (vertices, 2))
    weights = rng.dirichlet(np.ones(2), size=vertices)
    plain = cover.joint_hull_sets(joints, weights, positions, joint_count)
    monkeypatch.setattr(cover, "HULL_FROM_POINTS", 0)
    hulled = cover.joint_hull_sets(joints, weights, positions, joint_count)
    assert [k for k, _, _ in plain] == [k for k, _, _ in hulled]
    for (_, every, s), (_, hull, t) in zip(plain, hulled, strict=True):
        assert s == t and len(hull) < len(every) <= vertices - 49
        change = rng.normal(size=(3, 4))
        reach = [
            np.linalg.norm(change @ np.c_[p, np.ones(len(p))].T, axis=0).max()
            for p in (every, hull)
        ]
        assert reach[1] == pytest.approx(reach[0], rel=1e-12)


def test_with_a_limit_the_pass_or_fail_answer_is_exact() -> None:
    """With a limit, rows above it report their exact error, rows within it a value between
    the exact error and the limit (the box corners' bound): the same pass/fail answers."""
    rng = np.random.default_rng(11)
    count, bone_count, rows = 400, 6, 200
    bones = rng.integers(0, bone_count, count)
    points = rng.normal(size=(count, 3)) * [3.0, 1.0, 0.2]
    scales = np.ones(count)
    a = rng.normal(size=(rows, bone_count, 3, 4))
    b = a + rng.normal(scale=1e-3, size=a.shape) * rng.uniform(0, 1, (rows, 1, 1, 1))
    grouped = group_points(bones, points, scales)
    distinct = grouped.nodes
    exact = _direct(bones, points, scales, a, b)
    limit = float(np.median(exact))
    got = largest_errors(grouped, a[:, distinct], b[:, distinct], limit)
    above = exact > limit
    assert above.any() and (~above).any()
    np.testing.assert_allclose(got[above], exact[above], rtol=1e-7)
    assert np.all(got[~above] <= limit) and np.all(got[~above] >= exact[~above] * (1 - 1e-9))
    assert np.any(got[~above] > exact[~above] * 1.01)  # the corners' bound was used
    # pass or fail only: the bounding spheres where they are within the limit, looser still
    loose = largest_errors(grouped, a[:, distinct], b[:, distinct], limit, pass_fail=True)
    np.testing.assert_array_equal(loose[above], got[above])
    assert np.all(loose[~above] <= limit) and np.all(loose[~above] >= got[~above] * (1 - 1e-9))
    assert np.any(loose[~above] > got[~above] * 1.01)  # the spheres' bound was used


def test_sphere_bounds_hold_every_point() -> None:
    """A bone's sphere bound S (|D c̃| + ‖D‖_F ρ) is at least every point's S · |D q̃|, for
    random bones and changes; where it is within the limit the kernel reports its square,
    elsewhere the corners'."""
    rng = np.random.default_rng(29)
    count, bone_count, rows = 300, 4, 40
    bones = rng.integers(0, bone_count, count)
    points = rng.normal(size=(count, 3)) * [2.0, 0.5, 0.1] + 3.0
    scales = rng.uniform(0.3, 1.0, count)
    grouped = group_points(bones, points, scales)
    a = rng.normal(size=(rows, bone_count, 3, 4))
    b = a + rng.normal(scale=1e-3, size=a.shape) * rng.uniform(0, 1, (rows, 1, 1, 1))
    at = np.arange(rows)
    spheres = kernels.squared_reach(b, a, at, grouped.corners, grouped.spheres, np.inf)
    corners = kernels.squared_reach(b, a, at, grouped.corners)
    for k, bone in enumerate(grouped.nodes):
        mine = bones == bone
        direct = _direct(bones[mine], points[mine], scales[mine], a, b) ** 2
        assert np.all(spheres[k] >= direct) and np.all(corners[k] >= direct * (1 - 1e-9))
    limit = float(np.median(np.sqrt(spheres)))
    mixed = kernels.squared_reach(b, a, at, grouped.corners, grouped.spheres, limit)
    within = spheres <= limit * limit
    assert within.any() and (~within).any()
    np.testing.assert_array_equal(mixed[within], spheres[within])
    np.testing.assert_array_equal(mixed[~within], corners[~within])
