"""Eq. (1) and eq. (2) of the paper, and the selection rule, against hand computation."""

from __future__ import annotations

import numpy as np
import pytest

from gltf_framecull.anim.criteria import (
    acceleration_deviations,
    acceleration_sums,
    joint_accelerations,
)
from gltf_framecull.anim.select import kept_count, select_by_thresholds, select_fraction


def test_eq1_on_uniform_frames_by_hand() -> None:
    # one joint moving along x: 0, 1, 4, 9 → v = (1 − 0) − (4 − 1) = −2, (4 − 1) − (9 − 4) = −2
    p = np.array([[[0.0, 0, 0]], [[1.0, 0, 0]], [[4.0, 0, 0]], [[9.0, 0, 0]]])
    acc = joint_accelerations(p, np.arange(4.0))
    assert np.isnan(acc[0, 0]) and np.isnan(acc[3, 0])
    np.testing.assert_allclose(acc[1:3, 0], [2.0, 2.0])


def test_eq1_is_the_per_axis_vector_length() -> None:
    p = np.array([[[0.0, 0, 0]], [[1.0, 1, 0]], [[0.0, 0, 0]]])  # v = (1, 1, 0) − (−1, −1, 0)
    acc = joint_accelerations(p, np.array([0.0, 1.0, 2.0]))
    assert acc[1, 0] == pytest.approx(np.sqrt(8.0))


def test_eq1_generalization_equals_eq1_on_uniform_spacing() -> None:
    rng = np.random.default_rng(7)
    p = rng.normal(size=(30, 5, 3))
    acc = joint_accelerations(p, np.linspace(0.0, 1.0, 30))
    literal = np.linalg.norm((p[1:-1] - p[:-2]) - (p[2:] - p[1:-1]), axis=-1)
    np.testing.assert_allclose(acc[1:-1], literal, rtol=1e-12)


def test_eq1_on_uneven_frames_is_twice_the_distance_to_the_neighbours_lerp() -> None:
    # times 0, 1, 3; p = 0, 2, 3: the lerp of the neighbours at t = 1 is 1, so |v| = 2·(2 − 1)
    p = np.array([[[0.0, 0, 0]], [[2.0, 0, 0]], [[3.0, 0, 0]]])
    assert joint_accelerations(p, np.array([0.0, 1.0, 3.0]))[1, 0] == pytest.approx(2.0)
    straight = np.array([[[0.0, 0, 0]], [[1.0, 0, 0]], [[3.0, 0, 0]]])
    assert joint_accelerations(straight, np.array([0.0, 1.0, 3.0]))[1, 0] == pytest.approx(0.0)


def test_eq2_mean_absolute_deviation_by_hand() -> None:
    acc = np.array([[1.0, 2.0, 3.0, 6.0]])  # mean 3: (2 + 1 + 0 + 3) / 4
    assert acceleration_deviations(acc)[0] == pytest.approx(1.5)
    assert acceleration_sums(acc)[0] == pytest.approx(12.0)


SUMS = np.array([np.nan, 1.0, 5.0, 2.0, 8.0, 3.0, np.nan])
DEVS = np.array([np.nan, 0.5, 0.1, 0.9, 0.2, 0.05, np.nan])


def test_paper_rule_by_hand() -> None:
    # T_a = 2.5 removes frames 1 (sum 1) and 3 (sum 2); among 2, 4, 5, T_d = 0.15 removes
    # 2 (σ 0.1) and 5 (σ 0.05). Frame 3's σ = 0.9 does not matter: it is already gone.
    sel = select_by_thresholds(SUMS, DEVS, 2.5, 0.15)
    np.testing.assert_array_equal(np.flatnonzero(sel.kept), [0, 4, 6])
    assert (sel.removed_by_sum, sel.removed_by_deviation) == (2, 2)


def test_criteria_alone() -> None:
    np.testing.assert_array_equal(
        np.flatnonzero(select_by_thresholds(SUMS, DEVS, 2.5, None).kept), [0, 2, 4, 5, 6]
    )
    np.testing.assert_array_equal(
        np.flatnonzero(select_by_thresholds(SUMS, DEVS, None, 0.15).kept), [0, 1, 3, 4, 6]
    )


def test_fraction_picks_thresholds_that_reproduce_the_rule() -> None:
    sel = select_fraction(SUMS, DEVS, 3 / 7)
    assert (sel.ta, sel.td) == pytest.approx((2.5, 0.15))
    np.testing.assert_array_equal(np.flatnonzero(sel.kept), [0, 4, 6])
    again = select_by_thresholds(SUMS, DEVS, sel.ta, sel.td)
    np.testing.assert_array_equal(again.kept, sel.kept)


def test_fraction_on_random_scores_keeps_the_count_and_matches_the_rule() -> None:
    rng = np.random.default_rng(3)
    for frames in (3, 10, 121, 500):
        acc = rng.random((frames, 8))
        acc[[0, -1]] = np.nan
        sums, devs = acceleration_sums(acc), acceleration_deviations(acc)
        for keep in (0.3, 0.5, 0.7, 1.0):
            sel = select_fraction(sums, devs, keep)
            assert sel.kept.sum() == kept_count(frames, keep)
            assert sel.kept[0] and sel.kept[-1]
            rule = select_by_thresholds(sums, devs, sel.ta, sel.td)
            np.testing.assert_array_equal(rule.kept, sel.kept)


def test_fraction_with_tied_scores_still_keeps_the_count() -> None:
    sums = np.array([np.nan, *([0.0] * 8), np.nan])
    sel = select_fraction(sums, sums.copy(), 0.5)
    assert sel.kept.sum() == 5


def test_kept_count_rounds_and_keeps_the_ends() -> None:
    assert [kept_count(n, 0.5) for n in (1, 2, 3, 4, 120)] == [1, 2, 2, 2, 60]
    assert kept_count(120, 87 / 120) == 87
