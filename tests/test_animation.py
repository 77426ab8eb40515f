"""Sampler values against hand-computed ones from glTF 2.0 Appendix C."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gltf_framecull.anim.quaternion import slerp
from gltf_framecull.anim.sample import Sampler, distinct, frame_grid, midpoints, sample


def z_rotation(degrees: float) -> list[float]:
    half = math.radians(degrees) / 2
    return [0.0, 0.0, math.sin(half), math.cos(half)]


def test_linear_translation_lerps_and_clamps() -> None:
    s = Sampler(
        np.array([0.0, 1.0, 3.0]),
        np.array([[0, 0, 0], [2, 4, 6], [2, 0, 0.0]]),
        "LINEAR",
        "translation",
    )
    got = sample(s, np.array([-1.0, 0.5, 2.0, 3.0, 5.0]))
    want = [[0, 0, 0], [1, 2, 3], [2, 2, 3], [2, 0, 0], [2, 0, 0]]
    np.testing.assert_allclose(got, want, atol=1e-15)


def test_linear_rotation_is_slerp_with_constant_angular_speed() -> None:
    s = Sampler(
        np.array([0.0, 1.0]), np.array([z_rotation(0), z_rotation(90)]), "LINEAR", "rotation"
    )
    got = sample(s, np.array([0.5, 1 / 3]))
    np.testing.assert_allclose(got, [z_rotation(45), z_rotation(30)], atol=1e-12)


def test_slerp_takes_the_shortest_path() -> None:
    """q and −q are one rotation: the spec's s = sign(dot) flips the second key."""
    far = -np.array([z_rotation(90)])
    got = slerp(np.array([z_rotation(0)]), far, np.array([0.5]))
    np.testing.assert_allclose(got, [z_rotation(45)], atol=1e-12)


def test_slerp_of_nearly_equal_rotations_stays_unit_and_between() -> None:
    q0, q1 = np.array([z_rotation(10)]), np.array([z_rotation(10 + 1e-7)])
    got = slerp(q0, q1, np.array([0.5]))
    assert np.linalg.norm(got) == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_allclose(got, q0, atol=1e-8)


def test_step_holds_the_previous_key() -> None:
    s = Sampler(np.array([0.0, 1.0, 2.0]), np.array([[1.0], [2.0], [3.0]]), "STEP", "weights")
    got = sample(s, np.array([-1.0, 0.0, 0.99, 1.0, 1.5, 2.0, 9.0]))[:, 0]
    np.testing.assert_array_equal(got, [1, 1, 1, 2, 2, 3, 3])


def test_cubicspline_is_the_spec_hermite_with_tangents_scaled_by_the_interval() -> None:
    # keys t = 0, 2; v0 = 1, out-tangent b0 = 2; v1 = 3, in-tangent a1 = -1.
    # At t = 1: s = 0.5, t_d = 2: p = 0.5·1 + 2·0.125·2 + 0.5·3 + 2·(−0.125)·(−1) = 2.75
    values = np.array([[[9.0], [1.0], [2.0]], [[-1.0], [3.0], [9.0]]])
    s = Sampler(np.array([0.0, 2.0]), values, "CUBICSPLINE", "weights")
    got = sample(s, np.array([0.0, 1.0, 2.0, 3.0]))[:, 0]
    np.testing.assert_allclose(got, [1.0, 2.75, 3.0, 3.0], atol=1e-15)


def test_cubicspline_rotation_is_normalized() -> None:
    zero = [0.0, 0.0, 0.0, 0.0]
    values = np.array([[zero, z_rotation(0), [0, 0, 1.0, 0]], [zero, z_rotation(90), zero]])
    s = Sampler(np.array([0.0, 1.0]), values, "CUBICSPLINE", "rotation")
    got = sample(s, np.linspace(0, 1, 7))
    np.testing.assert_allclose(np.linalg.norm(got, axis=1), 1.0, atol=1e-12)


def test_single_key_is_constant() -> None:
    s = Sampler(np.array([0.5]), np.array([[1.0, 2.0, 3.0]]), "LINEAR", "scale")
    np.testing.assert_array_equal(sample(s, np.array([0.0, 0.5, 7.0])), [[1, 2, 3]] * 3)


def test_frame_grid_is_the_sorted_union_and_midpoints_interleave() -> None:
    grid = frame_grid([np.array([0.0, 1.0, 2.0]), np.array([0.5, 1.0, 2.0 + 1e-8])])
    np.testing.assert_array_equal(grid, [0.0, 0.5, 1.0, 2.0])
    np.testing.assert_array_equal(midpoints(grid), [0, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0])


def test_many_times_between_few_keys_are_the_bits_of_each_pair() -> None:
    """A LINEAR rotation sampler read at more times than it has intervals (each key
    normalized and each arc taken once) gives the same bits as slerp of each time's two
    keys (`interpolate`), on keys that are not of unit length (quantized keys)."""
    from gltf_framecull.anim.sample import interpolate

    rng = np.random.default_rng(9)
    keys = rng.normal(size=(12, 8))  # two quaternions per key, side by side
    times = np.cumsum(rng.uniform(0.1, 0.5, 12))
    sampler = Sampler(times, keys, "LINEAR", "rotation")
    t = np.sort(rng.uniform(times[0], times[-1], 200))
    k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, times.size - 2)
    u = (t - times[k]) / (times[k + 1] - times[k])
    pairs = interpolate("rotation", keys[k], keys[k + 1], u)
    np.testing.assert_array_equal(sample(sampler, t), pairs)


def test_stacked_samplers_are_each_sampler_in_its_slot_or_columns() -> None:
    """Samplers sampled together (same key times) or alone land in their own slot or
    columns, with the values `sample` gives each alone, as `pack` lays them out; a sampler
    of the layout missing is an error, not columns left unset."""
    from gltf_framecull.anim.sample import Channel
    from gltf_framecull.anim.stack import ChannelStack

    times, other_times = np.array([0.0, 1.0, 2.0]), np.array([0.0, 2.0])
    samplers = {
        0: Sampler(times, np.array([z_rotation(0), z_rotation(90), z_rotation(180)]),
                   "LINEAR", "rotation"),
        1: Sampler(times, np.array([[0.0, 0, 0], [1, 2, 3], [2, 4, 6]]), "LINEAR", "translation"),
        2: Sampler(times, np.array([z_rotation(10), z_rotation(20), z_rotation(40)]),
                   "LINEAR", "rotation"),
        3: Sampler(other_times, np.array([[1.0, 1, 1], [3, 3, 3]]), "LINEAR", "scale"),
        4: Sampler(times, np.array([[0.0, 1], [1, 0], [0.5, 0.5]]), "STEP", "weights"),
    }
    nodes = {0: 0, 1: 0, 2: 1, 3: 1, 4: 2}
    chans = [Channel(i, nodes[i], s.path) for i, s in samplers.items()]
    gltf = {"nodes": [{}, {}, {"mesh": 0}], "meshes": [{"primitives": [], "weights": [0, 0]}]}
    stack = ChannelStack.of(gltf, samplers, chans)
    t = np.array([0.0, 0.25, 0.5, 1.5, 2.0])
    stacked = stack.sample(samplers, t)
    for index, sampler in samplers.items():
        if index in stack.slot:
            found = stacked.rotation[:, stack.slot[index]]
        else:
            found = stacked.other[:, stack.columns[index]]
        np.testing.assert_array_equal(found, sample(sampler, t))
    laid = stack.pack({i: sample(s, t) for i, s in samplers.items()}, t.size)
    np.testing.assert_array_equal(laid.rotation, stacked.rotation)
    np.testing.assert_array_equal(laid.other, stacked.other)
    with pytest.raises(KeyError):
        stack.sample({i: s for i, s in samplers.items() if i != 3}, t)


def test_distinct_is_np_unique() -> None:
    """`distinct` gives np.unique's sorted distinct values (ints, floats, 2-D, 1 and 0
    elements); the measure uses it because np.unique imports numpy.ma at its first call."""
    rng = np.random.default_rng(8)
    for values in (rng.integers(0, 9, 50), rng.normal(size=(6, 7)).round(1), [3], []):
        expected = np.unique(values)
        got = distinct(values)
        assert got.dtype == expected.dtype
        np.testing.assert_array_equal(got, expected)
