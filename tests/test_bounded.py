"""The error-bounded mode: the bound holds on the written file, measured independently."""

from __future__ import annotations

import itertools
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import MOCAP_ASSETS, REAL_ASSETS, assert_valid_output
from reference import load_document, vertex_error

from gltf_framecull import cull
from gltf_framecull.anim.sample import frame_grid, read_samplers
from gltf_framecull.anim.select import select_within_bound
from gltf_framecull.gltf.document import read_asset
from gltf_framecull.measure.evaluator import AnimationEvaluator
from gltf_framecull.options import Options
from gltf_framecull.pipeline import steps

SYNTHETIC = [
    "chain.glb",
    "quantized.glb",
    "layouts.gltf",
    "rigid.gltf",
    "multi.glb",
    "spline_zero.glb",
]  # face.glb's default output: test_bench_fixtures.py, every vertex 8 times per interval


def check_bound(
    source: Path, out: Path, worst: int = 3, keys: str = "auto", default_cull=None
) -> None:
    if default_cull is not None:
        out, report = default_cull(source)
    else:
        report = cull(source, out, keys=keys)
    assert report.error_bound == pytest.approx(0.001 * report.model_size)
    assert report.max_vertex_error <= report.error_bound
    if keys != "per-channel":  # forced per-channel keys may cost more input accessors
        assert report.animation_bytes_after <= report.animation_bytes_before
    assert_valid_output(source, out)
    culled = sorted(
        (a for a in report.animations if a.status == "culled"), key=lambda a: -a.max_vertex_error
    )
    for a in culled[:worst]:
        assert a.max_vertex_error <= report.error_bound
        # the probe vertices, by the independent reference's own skinning
        independent = vertex_error(source, out, a.index, report.probe_stride)
        assert independent <= report.error_bound, a.name


@pytest.mark.parametrize("name", SYNTHETIC)
def test_bound_holds_on_synthetic(synthetic: Path, tmp_path: Path, name: str, default_cull) -> None:
    check_bound(synthetic / name, tmp_path / name, default_cull=default_cull)


@pytest.mark.parametrize("keys", ["shared", "per-channel"])
@pytest.mark.parametrize("name", SYNTHETIC)
def test_bound_holds_for_each_key_mode(
    synthetic: Path, tmp_path: Path, name: str, keys: str
) -> None:
    check_bound(synthetic / name, tmp_path / name, keys=keys)


def test_auto_writes_no_more_than_either_mode(synthetic: Path, tmp_path: Path) -> None:
    sizes = {
        k: cull(synthetic / "chain.glb", tmp_path / f"{k}.glb", keys=k).animation_bytes_after
        for k in ("shared", "per-channel", "auto")
    }
    assert sizes["auto"] <= min(sizes["shared"], sizes["per-channel"])
    forced = cull(synthetic / "chain.glb", tmp_path / "p.glb", keys="per-channel")
    assert {a.keys for a in forced.animations if a.status == "culled"} == {"per-channel"}
    # Per-channel keys: samplers of one animation no longer share one set of key times.
    wave = load_document(tmp_path / "p.glb")[0]["animations"][0]
    assert len({s["input"] for s in wave["samplers"]}) > 1
    shared = cull(synthetic / "chain.glb", tmp_path / "s.glb", keys="shared")
    assert {a.keys for a in shared.animations if a.status == "culled"} == {"shared"}


@pytest.mark.parametrize("source", REAL_ASSETS + MOCAP_ASSETS)
def test_bound_holds_on_real_assets(source: Path, tmp_path: Path, default_cull) -> None:
    check_bound(source, tmp_path / source.name, default_cull=default_cull)


def test_selection_removes_in_rank_order_while_the_span_passes() -> None:
    """A straight line with one kink: every frame but the kink's is removable."""
    times = np.arange(11.0)
    x = np.where(times <= 6, times, 6 - (times - 6))

    def span_error(frames: np.ndarray, before: np.ndarray, after: np.ndarray) -> np.ndarray:
        errors = []
        for a, b in zip(before, after, strict=True):
            t = np.linspace(a, b, 41)
            line = np.interp(t, [a, b], [x[a], x[b]])
            errors.append(np.abs(line - np.interp(t, times, x)).max())
        return np.array(errors)

    kept = select_within_bound(np.arange(11), span_error, 1e-9)
    np.testing.assert_array_equal(np.flatnonzero(kept), [0, 6, 10])
    loose = select_within_bound(np.arange(11), span_error, 10.0)
    np.testing.assert_array_equal(np.flatnonzero(loose), [0, 10])


def test_screened_selection_measures_each_removal_whole_and_fewer_spans() -> None:
    """With a screen (the error at the candidate's own frame), the whole span is measured
    only for candidates the round would remove: every span between the kept frames is within
    the bound (checked here independently, over every frame and midpoint), about as many
    frames are kept as without the screen, and far fewer span rows are measured."""
    rng = np.random.default_rng(5)
    times = np.arange(400.0)
    x = np.cumsum(np.cumsum(rng.normal(0, 0.02, times.size)))  # a smooth random walk
    grid = np.arange(0, times.size - 0.5, 0.5)  # frames and midpoints
    curve = np.interp(grid, times, x)
    measured = {"rows": 0}

    def errors_at(rows: np.ndarray, before: np.ndarray, after: np.ndarray) -> np.ndarray:
        measured["rows"] += rows.size
        t = grid[rows]
        u = (t - before) / (after - before)
        return np.abs(x[before] + (x[after] - x[before]) * u - curve[rows])

    def spans(frames, before, after, skip_own):
        error = np.zeros(frames.size)
        for k, (f, a, b) in enumerate(zip(frames, before, after, strict=True)):
            rows = np.arange(2 * a + 1, 2 * b)
            rows = rows[rows != 2 * f] if skip_own else rows
            error[k] = errors_at(rows, np.full(rows.size, a), np.full(rows.size, b)).max()
        return error

    rank = np.argsort(np.argsort(rng.permutation(times.size)))
    bound = 0.05
    plain = select_within_bound(rank, lambda f, a, b: spans(f, a, b, False), bound)
    plain_rows, measured["rows"] = measured["rows"], 0
    screened = select_within_bound(
        rank,
        lambda f, a, b: spans(f, a, b, True),
        bound,
        screen=lambda f, a, b: errors_at(2 * f, a, b),
    )
    kept = np.flatnonzero(screened)
    for a, b in itertools.pairwise(kept):
        rows = np.arange(2 * a, 2 * b + 1)
        line = np.interp(grid[rows], [a, b], [x[a], x[b]])
        assert np.abs(line - curve[rows]).max() <= bound
    assert abs(int(screened.sum()) - int(plain.sum())) <= 0.02 * plain.sum()
    assert plain.sum() < 0.5 * times.size  # the bound removes frames
    assert measured["rows"] < 0.8 * plain_rows


@pytest.mark.parametrize("name", ["chain.glb", "multi.glb"])
def test_span_error_answers_pass_or_fail_as_the_whole_span_does(synthetic: Path, name: str) -> None:
    """The selection's span_error measures a candidate at its own frame first and over its
    span only when that passes: for random candidates and neighbours, the same answer to
    "within the limit?" as the largest error over every row of the span, a value above the
    limit for each that fails and one at least the exact error for each that passes."""
    asset = read_asset(synthetic / name)
    run = steps.Run(asset, Options(), {}, "", time.perf_counter())
    steps.prepare(run)
    samplers = read_samplers(asset, asset.gltf["animations"][0])
    frames = frame_grid([s.times for s in samplers.values()])
    evaluator = AnimationEvaluator(
        asset, 0, run.geometry.parents, run.geometry.probes, samplers, frames, set(samplers)
    )
    rng = np.random.default_rng(2)
    candidates = rng.integers(1, frames.size - 1, 200)
    before = np.array([rng.integers(0, c) for c in candidates])
    after = np.array([rng.integers(c + 1, frames.size) for c in candidates])
    exact = evaluator.interval_error(before, after)
    evaluator.limit = float(np.quantile(exact, 0.4))
    answered = evaluator.span_error(candidates, before, after)
    fails = exact > evaluator.limit
    assert fails.any() and (~fails).any()
    np.testing.assert_array_equal(answered > evaluator.limit, fails)
    assert np.all(answered[~fails] >= exact[~fails] * (1 - 1e-9))
