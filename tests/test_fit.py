"""Fitted key values (anim/fit.py, plan/planner._select_fitted): the least-squares keys
against a hand-computed case and a second implementation, the pinned keys, the repair
rule, and the pipeline's output against the independent reference measure."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from reference import vertex_error

from gltf_framecull import cull
from gltf_framecull.anim.fit import fit_columns, fit_keys, fit_samplers, solve_tridiagonal
from gltf_framecull.anim.quaternion import normalize
from gltf_framecull.measure.evaluator import AnimationEvaluator
from gltf_framecull.plan import planner
from gltf_framecull.plan.state import AnimationPlan, repair_fit


def design(frames: np.ndarray, kept: np.ndarray) -> np.ndarray:
    """[F, K]: row f holds the weights of eq. (3) of frame f on the kept keys, built one
    frame at a time (the second implementation)."""
    keys = list(np.flatnonzero(kept))
    matrix = np.zeros((frames.size, len(keys)))
    for f in range(frames.size):
        j = max(i for i, k in enumerate(keys) if k <= f)
        if keys[j] == f:
            matrix[f, j] = 1.0
            continue
        a, b = keys[j], keys[j + 1]
        u = (frames[f] - frames[a]) / (frames[b] - frames[a])
        matrix[f, j], matrix[f, j + 1] = 1 - u, u
    return matrix


def test_the_fit_of_a_bump_between_two_keys_is_a_third_of_it() -> None:
    """Values 0, 1, 0 at t = 0, 1, 2 with only the ends kept: minimizing 2x² + (x − 1)²
    gives both keys x = 1/3 (by hand), where eq. (3) alone would miss the middle by 1."""
    frames = np.array([0.0, 1.0, 2.0])
    kept = np.array([True, False, True])
    keys = fit_keys(frames, kept, np.zeros(3, bool), np.array([[0.0], [1.0], [0.0]]))
    np.testing.assert_allclose(keys, [[1 / 3], [1 / 3]])


@pytest.mark.parametrize("seed", range(6))
def test_fit_keys_is_the_least_squares_solution(seed: int) -> None:
    """Against numpy's lstsq of the dense design matrix, with pinned keys eliminated from
    the unknowns, on random uneven frames, kept frames and pins; values drawn so that the
    range clip does not bind (a smooth curve plus a little noise, wide ends)."""
    rng = np.random.default_rng(seed)
    count = int(rng.integers(12, 60))
    frames = np.cumsum(rng.uniform(0.01, 0.05, count))
    kept = rng.random(count) < 0.35
    kept[[0, -1]] = True
    pinned = kept & (rng.random(count) < 0.3)
    values = np.stack([np.sin(5 * frames), np.cos(3 * frames) * 2.0], axis=1)
    values += rng.normal(0, 0.01, values.shape)
    values[0], values[-1] = values.max(axis=0) + 1.0, values.min(axis=0) - 1.0
    matrix = design(frames, kept)
    fixed = pinned[np.flatnonzero(kept)]
    known = values[np.flatnonzero(kept)]
    expected = known.copy()
    rhs = values - matrix[:, fixed] @ known[fixed]
    expected[~fixed] = np.linalg.lstsq(matrix[:, ~fixed], rhs, rcond=None)[0]
    expected = np.clip(expected, values.min(axis=0), values.max(axis=0))
    got = fit_keys(frames, kept, pinned, values)
    np.testing.assert_allclose(got, expected, atol=1e-9)
    np.testing.assert_array_equal(got[fixed], known[fixed])  # pinned: exactly as they were


def test_fitted_keys_stay_in_the_original_range() -> None:
    """A step in the values would pull least-squares keys past its ends: they are clipped
    to the range of each component."""
    frames = np.arange(20.0)
    values = np.where(frames < 10, 0.0, 1.0)[:, None]
    kept = np.zeros(20, bool)
    kept[[0, 5, 14, 19]] = True
    keys = fit_keys(frames, kept, np.zeros(20, bool), values)
    assert keys.min() >= 0.0 and keys.max() <= 1.0
    unclipped = np.linalg.lstsq(design(frames, kept), values, rcond=None)[0]
    assert unclipped.min() < 0.0 or unclipped.max() > 1.0  # the clip did something here


def test_fitted_rotations_are_unit_and_follow_the_shorter_way() -> None:
    """Rotation keys are fitted on sign-continuous quaternions and normalized: a curve
    whose stored keys flip sign every frame fits the same keys (up to sign) as the
    continuous one."""
    frames = np.linspace(0.0, 1.0, 11)
    angle = np.linspace(0.0, 1.5, 11)
    smooth = np.stack([np.sin(angle / 2), np.zeros(11), np.zeros(11), np.cos(angle / 2)], 1)
    flipped = smooth * np.where(np.arange(11) % 2, -1.0, 1.0)[:, None]
    kept = np.zeros(11, bool)
    kept[[0, 4, 10]] = True
    pinned = np.zeros(11, bool)
    got = fit_samplers(fit_columns(frames, {3: ("rotation", flipped)}), kept, pinned)[3]
    expected = normalize(fit_keys(frames, kept, pinned, smooth))
    np.testing.assert_allclose(np.linalg.norm(got, axis=1), 1.0)
    np.testing.assert_allclose(np.abs(np.sum(got * expected, axis=1)), 1.0, atol=1e-12)


def plan_of(kept: list[bool]) -> AnimationPlan:
    frames = np.arange(len(kept), dtype=float)
    pinned = np.zeros(len(kept), bool)
    return AnimationPlan(0, {}, frames, np.array(kept), set(), fitted=True, pinned=pinned)


def test_repair_restores_the_removed_frame_nearest_the_worst_time() -> None:
    """Errors at frames and midpoints (2 parts per frame): the span 0..4 exceeds the bound
    at t = 1.5 and worst at t = 3: only frame 3, at its worst time, is restored (the span
    4..6 is within the bound)."""
    plan = plan_of([True, False, False, False, True, False, True])
    per_time = np.zeros(13)
    per_time[[3, 6]] = [1.5, 2.0]  # rows 3 and 6: t = 1.5 and t = 3
    assert repair_fit(plan, per_time, 1.0)
    np.testing.assert_array_equal(plan.kept, [1, 0, 0, 1, 1, 0, 1])
    assert not plan.pinned.any()


def test_repair_pins_two_kept_neighbours_and_then_has_nothing_left() -> None:
    """Over the bound between two kept frames (a fit moved their keys): both are pinned;
    asked again with nothing new to restore or pin, the repair says so."""
    plan = plan_of([True, True, False, True])
    per_time = np.zeros(7)
    per_time[1] = 2.0  # t = 0.5, between the kept frames 0 and 1
    assert repair_fit(plan, per_time, 1.0)
    np.testing.assert_array_equal(plan.pinned, [1, 1, 0, 0])
    np.testing.assert_array_equal(plan.kept, [1, 1, 0, 1])
    assert not repair_fit(plan, per_time, 1.0)


def rotation_keys(path: Path) -> int:
    """Rotation keys of a GLB: the input counts of its rotation samplers."""
    data = path.read_bytes()
    gltf = json.loads(data[20 : 20 + int.from_bytes(data[12:16], "little")])
    return sum(
        gltf["accessors"][s["input"]]["count"]
        for a in gltf["animations"]
        for c, s in ((c, a["samplers"][c["sampler"]]) for c in a["channels"])
        if c["target"]["path"] == "rotation"
    )


def test_fitted_keys_meet_the_bound_with_fewer_keys(dancer: Path, tmp_path: Path) -> None:
    """Default (fitted) against --exact-keys on a long clip: fewer keys, and the error the
    independent reference measures on every vertex, 8 times per frame interval, is within
    the bound and is what the tool reports (to 5%)."""
    fitted, exact = tmp_path / "fitted.glb", tmp_path / "exact.glb"
    report = cull(dancer, fitted, keys="shared")
    plain = cull(dancer, exact, keys="shared", exact_keys=True)
    assert report.error_bound == pytest.approx(plain.error_bound)
    assert rotation_keys(fitted) < 0.95 * rotation_keys(exact)
    strict = vertex_error(dancer, fitted, 0, per_interval=8)
    assert strict <= report.error_bound
    assert report.max_vertex_error >= strict * (1 - 1e-6)
    assert report.max_vertex_error <= 1.05 * strict


def test_remeasuring_near_the_repairs_answers_as_remeasuring_everything(
    dancer: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """After a repair the planner re-measures only the rows within FIT_REACH kept keys of a
    change (planner._rows_near): the written file is byte for byte the one that measuring
    every row after every repair gives, and repairs did happen on this clip."""
    near = tmp_path / "near.glb"
    cull(dancer, near, keys="shared")
    calls = []

    def every_row(plan: AnimationPlan, changed: np.ndarray, parts: int) -> np.ndarray:
        calls.append(int(changed.sum()))
        return np.arange(parts * (plan.frames.size - 1) + 1)

    monkeypatch.setattr(planner, "_rows_near", every_row)
    everywhere = tmp_path / "everywhere.glb"
    cull(dancer, everywhere, keys="shared")
    assert calls and all(calls)
    assert near.read_bytes() == everywhere.read_bytes()


@pytest.mark.parametrize("count", [1, 2, 3, 7, 64, 1000])
def test_solve_tridiagonal_against_a_dense_solve(count: int) -> None:
    """The Thomas solve (the compiled kernels.tridiagonal, then the residual check) against
    numpy's dense solve, on random diagonally dominant systems of every size class (1 row,
    odd, a power of two, large), several columns."""
    rng = np.random.default_rng(count)
    lower, upper = rng.uniform(-1, 1, count), rng.uniform(-1, 1, count)
    diagonal = np.abs(lower) + np.abs(upper) + rng.uniform(0.1, 1.0, count)
    rhs = rng.normal(size=(count, 3))
    dense = np.diag(diagonal) + np.diag(lower[1:], -1) + np.diag(upper[:-1], 1)
    np.testing.assert_allclose(
        solve_tridiagonal(lower, diagonal, upper, rhs), np.linalg.solve(dense, rhs), atol=1e-10
    )


def test_solve_tridiagonal_falls_back_where_elimination_breaks_down() -> None:
    """[[0, 1], [1, 0]] x = r needs pivoting: the elimination divides by the zero diagonal,
    its residual is not finite, and the banded solve (which pivots) gives x = (r1, r0)."""
    with np.errstate(all="ignore"):
        x = solve_tridiagonal(
            np.array([0.0, 1.0]), np.zeros(2), np.array([1.0, 0.0]), np.array([[2.0], [5.0]])
        )
    np.testing.assert_allclose(x, [[5.0], [2.0]])


def test_the_final_measure_repairs_fitted_keys_the_planner_did_not(
    dancer: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With the planner's own measure of the fitted keys blinded (it sees no error, so it
    keeps the frames chosen against 1.6 × the limit), the written file's final measure
    still repairs them (steps.measure_and_repair, repair_fit): the independent reference
    finds the output within the bound, and no warning says otherwise."""

    def blind(self, samplers, limit=None, rows=None):
        return np.zeros(self.times.size if rows is None else rows.size)

    monkeypatch.setattr(AnimationEvaluator, "errors_of", blind)
    out = tmp_path / "repaired.glb"
    report = cull(dancer, out, keys="shared")
    assert not report.warnings
    assert vertex_error(dancer, out, 0, per_interval=8) <= report.error_bound
