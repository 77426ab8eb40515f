"""The compiled loops (gltf_framecull/_kernels.c, _posing.c) against values known without them: a
rotation worked by hand, scipy's rotation matrices, NumPy's products and a brute-force
maximum; and a bad call refused before any memory is read."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from gltf_framecull import kernels


def test_trs_of_a_quarter_turn_by_hand() -> None:
    """90° about z (q = (0, 0, sin 45°, cos 45°)), scale (2, 3, 4), translation (1, 2, 3):
    x → y and y → −x, so M = [[0, −3, 0, 1], [2, 0, 0, 2], [0, 0, 4, 3], [0, 0, 0, 1]]."""
    half = np.sqrt(0.5)
    matrix = kernels.trs(np.array([1.0, 2, 3]), np.array([0, 0, half, half]), np.array([2.0, 3, 4]))
    expected = [[0, -3, 0, 1], [2, 0, 0, 2], [0, 0, 4, 3], [0, 0, 0, 1]]
    np.testing.assert_allclose(matrix, expected, atol=1e-15)


@pytest.mark.parametrize("renormalize", [True, False])
def test_trs_against_scipy(renormalize: bool) -> None:
    """Any quaternion: renormalized, scipy's matrix; used as it is (three.js's compose), the
    unit matrix scaled by |q|² off the identity: R' = (1 − |q|²) I + |q|² R(q/|q|)."""
    rng = np.random.default_rng(7)
    rotation = rng.normal(size=(50, 3, 4))
    translation, scale = rng.normal(size=(50, 3, 3)), rng.uniform(-2, 2, size=(50, 3, 3))
    found = kernels.trs(translation, rotation, scale, renormalize)
    unit = Rotation.from_quat(rotation.reshape(-1, 4)).as_matrix().reshape(50, 3, 3, 3)
    if not renormalize:
        squared = np.sum(rotation**2, axis=-1)[..., None, None]
        unit = (1 - squared) * np.eye(3) + squared * unit
    np.testing.assert_allclose(found[..., :3, :3], unit * scale[..., None, :], atol=1e-12)
    np.testing.assert_array_equal(found[..., :3, 3], translation)
    np.testing.assert_array_equal(found[..., 3, :], np.broadcast_to([0, 0, 0, 1], (50, 3, 4)))


@settings(max_examples=60, deadline=None)
@given(st.integers(min_value=1, max_value=12), st.integers(min_value=1, max_value=5), st.data())
def test_compose_is_the_product_down_each_chain(count: int, frames: int, data) -> None:
    """Any forest listed parent first: each node's matrix becomes the product of its
    ancestors' local matrices and its own (NumPy's @, root first)."""
    parents = np.array([data.draw(st.integers(-1, n - 1)) for n in range(count)], np.int64)
    rng = np.random.default_rng(count * 31 + frames)
    local = rng.normal(size=(frames, count, 4, 4))
    expected = np.empty_like(local)
    for node in range(count):  # parents have smaller indices here: already final
        above = parents[node]
        expected[:, node] = local[:, node] if above < 0 else expected[:, above] @ local[:, node]
    world = local.copy()
    kernels.compose(world, np.flatnonzero(parents >= 0), parents)
    np.testing.assert_allclose(world, expected, rtol=1e-12, atol=1e-12)


def test_squared_reach_is_the_largest_over_the_columns() -> None:
    """The changes D = posed[r] − reference[rows[r]], rows in any order and repeated: the
    largest |D x|² over each bone's columns, as NumPy's products give it; a NaN stays NaN
    in its own bone and row."""
    rng = np.random.default_rng(3)
    posed, columns = rng.normal(size=(9, 4, 3, 4)), rng.normal(size=(4, 4, 8))
    reference = rng.normal(size=(6, 4, 3, 4))
    rows = np.array([5, 0, 0, 3, 2, 1, 4, 5, 2])
    change = posed - reference[rows]
    moved = np.einsum("rbij,bjk->brik", change, columns)  # [B, R, 3, K]
    expected = np.sum(moved**2, axis=2).max(axis=2)
    found = kernels.squared_reach(posed, reference, rows, columns)
    np.testing.assert_allclose(found, expected, rtol=1e-13)
    posed[2, 1, 0, 3] = np.nan
    found = kernels.squared_reach(posed, reference, rows, columns)
    assert np.isnan(found[1, 2]) and np.isfinite(np.delete(found.ravel(), 1 * 9 + 2)).all()


def test_pose_rows_has_the_bits_of_trs_then_compose() -> None:
    """A forest of 7 nodes, some driven by sampler values, one with a static matrix: the
    world matrices made row by row equal, bit for bit, those of local T/R/S assembled in
    NumPy, `trs` and `compose`; the gathered 3 × 4 rows and the positions are theirs too."""
    rng = np.random.default_rng(5)
    rows, parents = 11, np.array([-1, 0, 1, 0, -1, 4, 5], np.int64)
    rest = (rng.normal(size=(7, 3)), rng.normal(size=(7, 4)), rng.uniform(0.5, 2, (7, 3)))
    rotation, other = rng.normal(size=(rows, 3, 4)), rng.normal(size=(rows, 9))
    sources = np.full((7, 3), -1, np.int64)
    sources[[1, 2, 6], 1] = [2, 0, 1]  # rotations from slots
    sources[[0, 5], 0] = [0, 6]  # translations from columns
    sources[2, 2] = 3  # a scale
    matrices, flags = np.zeros((7, 4, 4)), np.zeros(7, bool)
    matrices[3], flags[3] = rng.normal(size=(4, 4)), True
    translation, turn, scale = (np.repeat(r[None], rows, axis=0) for r in rest)
    for node, (t, q, s) in enumerate(sources):
        if t >= 0:
            translation[:, node] = other[:, t : t + 3]
        if q >= 0:
            turn[:, node] = rotation[:, q]
        if s >= 0:
            scale[:, node] = other[:, s : s + 3]
    for renormalize in (True, False):
        world = kernels.trs(translation, turn, scale, renormalize)
        world[:, 3] = matrices[3]
        order = np.array([1, 3, 5, 2, 6], np.int64)  # parents first
        kernels.compose(world, order, parents)
        gather, points = np.array([6, 2, 2]), np.array([0, 5])
        found = kernels.pose_rows(
            rest, (rotation, other), sources, (matrices, flags), (order, parents),
            renormalize, gather, points, whole=True,
        )
        np.testing.assert_array_equal(found[2], world)
        np.testing.assert_array_equal(found[0], world[:, gather, :3, :])
        np.testing.assert_array_equal(found[1], world[:, points][..., :3, 3])
        alone = kernels.pose_rows(
            rest, (rotation, other), sources, (matrices, flags), (order, parents),
            renormalize, gather, points, whole=False,
        )
        assert alone[2] is None
        np.testing.assert_array_equal(alone[0], found[0])


def test_pose_rows_refuses_sources_out_of_range() -> None:
    """A translation column past the values, a rotation slot past the slots, a gathered
    node past the nodes: ValueError before anything is read."""
    rest = (np.zeros((2, 3)), np.tile([0.0, 0, 0, 1], (2, 1)), np.ones((2, 3)))
    values = (np.zeros((4, 1, 4)), np.zeros((4, 3)))
    fixed, hierarchy = (np.zeros((2, 4, 4)), np.zeros(2, bool)), (np.array([1]), np.array([-1, 0]))
    for node, path, value in ((1, 0, 1), (0, 1, 1), (1, 2, 3)):
        sources = np.full((2, 3), -1, np.int64)
        sources[node, path] = value
        with pytest.raises(ValueError):
            kernels.pose_rows(rest, values, sources, fixed, hierarchy, True,
                              np.array([0]), np.array([1]), False)
    with pytest.raises(ValueError):
        kernels.pose_rows(rest, values, np.full((2, 3), -1, np.int64), fixed, hierarchy, True,
                          np.array([2]), np.array([1]), False)


def test_bad_calls_are_refused() -> None:
    """Sizes that disagree, a node out of range or without a parent, a buffer not writable:
    ValueError (or TypeError), nothing read or written past the arrays."""
    world = np.zeros((2, 3, 4, 4))
    parents = np.array([-1, 0, 1])
    for nodes in ([3], [-1], [0]):  # past the end, negative, a root
        with pytest.raises(ValueError):
            kernels.compose(world, np.array(nodes), parents)
    with pytest.raises(ValueError):
        kernels.compose(world, np.array([2]), np.array([-1, 0, 7]))  # a parent out of range
    with pytest.raises(ValueError):
        kernels.compose(world, np.array([1]), np.array([-1, 0]))  # parents for 2 of 3 nodes
    with pytest.raises(ValueError):
        kernels.compose(world[:, :, :, :3], np.array([1]), parents)  # not contiguous
    with pytest.raises(ValueError):  # 3 × 4 matrices whose bytes would fill 3 rows of 4 × 4
        kernels.compose(np.zeros((4, 3, 3, 4)), np.array([1]), parents)
    with pytest.raises(ValueError):
        kernels.trs(np.zeros((2, 3)), np.zeros((3, 4)), np.ones((2, 3)))
    with pytest.raises(ValueError):
        kernels.squared_reach(np.zeros((2, 3, 3, 4)), np.zeros((2, 3, 3, 4)), np.arange(2),
                              np.zeros((2, 4, 8)))  # 3 bones, 2 sets
    with pytest.raises(ValueError):  # a reference row past the reference
        kernels.squared_reach(np.zeros((2, 3, 3, 4)), np.zeros((2, 3, 3, 4)), np.array([0, 2]),
                              np.zeros((3, 4, 8)))
    with pytest.raises(ValueError):  # a segment past the last interval
        kernels.interpolation_sums(np.zeros((3, 2)), np.array([0, 1, 2]), np.zeros(3), 3)
    with pytest.raises(ValueError):
        kernels.tridiagonal(np.zeros(3), np.ones(3), np.zeros(3), np.zeros((2, 1)))
    frozen = np.zeros((1, 2, 4, 4))
    frozen.flags.writeable = False
    with pytest.raises((ValueError, TypeError, BufferError)):
        kernels.compose(frozen, np.array([1]), np.array([-1, 0]))


def test_slerp_pairs_against_scipy_and_at_tiny_arcs() -> None:
    """Random pairs at random fractions, given at any length: scipy's Slerp (up to the sign
    of q). Pairs 1e-8 apart: the normalized lerp. A zero quaternion: stays zero once
    normalized, and the pair's lerp at u = ½ against its negative cancels to zero."""
    from scipy.spatial.transform import Slerp

    rng = np.random.default_rng(11)
    q0 = Rotation.random(40, random_state=1).as_quat()
    q1 = Rotation.random(40, random_state=2).as_quat()
    u = rng.random(40)
    lengths = rng.uniform(0.5, 2.0, (2, 40, 1))
    found = kernels.slerp_pairs(q0 * lengths[0], q1 * lengths[1], u, normalize=True)
    unit_given = kernels.slerp_pairs(q0, q1, u, normalize=False)
    np.testing.assert_allclose(found, unit_given, atol=1e-15)
    for k in range(40):
        pair = Rotation.from_quat([q0[k], q1[k]])
        expected = Slerp([0.0, 1.0], pair)([u[k]]).as_quat()[0]
        assert min(np.abs(found[k] - expected).max(), np.abs(found[k] + expected).max()) < 1e-12
    near = q0 + 1e-8 * rng.normal(size=q0.shape)
    near /= np.linalg.norm(near, axis=1)[:, None]
    lerped = kernels.slerp_pairs(q0, near, u, normalize=False)
    mixed = (1 - u)[:, None] * q0 + u[:, None] * near
    np.testing.assert_allclose(lerped, mixed / np.linalg.norm(mixed, axis=1)[:, None], atol=1e-15)
    zero = kernels.slerp_pairs(np.zeros((1, 4)), np.zeros((1, 4)), np.array([0.3]), True)
    np.testing.assert_array_equal(zero, np.zeros((1, 4)))
    opposite = kernels.slerp_pairs(q0[:1], -q0[:1], np.array([0.5]), normalize=False)
    assert np.abs(np.abs(opposite) - np.abs(q0[:1])).max() < 1e-15  # the same rotation


def test_slerp_keys_indexes_the_intervals() -> None:
    """Rows at fractions of intervals of 3 sequences side by side, keys not of unit length:
    scipy's Slerp of each sequence at the row's time, and the same bits as slerp_pairs of
    each row's two keys; an interval past the last one, or K < 2, refused."""
    from scipy.spatial.transform import Slerp

    rng = np.random.default_rng(5)
    keys = np.stack([Rotation.random(6, random_state=s).as_quat() for s in range(3)], axis=1)
    keys *= rng.uniform(0.9, 1.1, (6, 3, 1))
    interval, u = rng.integers(0, 5, size=25), rng.random(25)
    found = kernels.slerp_keys(keys, interval, u)
    for sequence in range(3):
        expected = Slerp(np.arange(6.0), Rotation.from_quat(keys[:, sequence]))(interval + u)
        rotations = Rotation.from_quat(found[:, sequence])
        assert ((rotations * expected.inv()).magnitude() < 1e-9).all()
        pairs = kernels.slerp_pairs(keys[interval, sequence], keys[interval + 1, sequence], u,
                                    normalize=True)  # fmt: skip
        np.testing.assert_array_equal(found[:, sequence], pairs)
    with pytest.raises(ValueError):
        kernels.slerp_keys(keys, np.array([5]), np.array([0.5]))
    with pytest.raises(ValueError):
        kernels.slerp_keys(keys[:1], np.array([0]), np.array([0.5]))


def test_interpolation_sums_by_hand_and_against_a_loop() -> None:
    """Frames 0..3 in segments (0, 0, 1, 1) at fractions (0, 0.5, 0, 1), one column v = (1,
    2, 3, 4): row 0 = 1·1 + 0.5·2 = 2, row 1 = (1·3 + 0·4) + (0·1 + 0.5·2) = 4, row 2 =
    0·3 + 1·4 = 4. Then random data against a plain Python loop over the frames."""
    got = kernels.interpolation_sums(
        np.array([[1.0], [2.0], [3.0], [4.0]]), np.array([0, 0, 1, 1]),
        np.array([0.0, 0.5, 0.0, 1.0]), 3,
    )  # fmt: skip
    np.testing.assert_array_equal(got, [[2.0], [4.0], [4.0]])
    rng = np.random.default_rng(4)
    values, u = rng.normal(size=(40, 3)), rng.uniform(size=40)
    segment = np.sort(rng.integers(0, 6, size=40))
    expected = np.zeros((7, 3))
    for f in range(40):
        expected[segment[f]] += (1 - u[f]) * values[f]
        expected[segment[f] + 1] += u[f] * values[f]
    np.testing.assert_allclose(kernels.interpolation_sums(values, segment, u, 7), expected)


@pytest.mark.parametrize("path", ["rotation", "translation", "scale", "weights"])
def test_curve_errors_are_the_channel_error_of_the_rebuilt_values(path: str) -> None:
    """Random curves and spans: the compiled errors equal, to rounding, the channel error
    (plan/perchannel.channel_error) of the values interpolated between the span's keys
    (anim/sample.interpolate: slerp of unit keys, lerp otherwise)."""
    from gltf_framecull.anim.quaternion import normalize
    from gltf_framecull.anim.sample import interpolate
    from gltf_framecull.plan.perchannel import channel_error

    rng = np.random.default_rng(17)
    width = {"rotation": 4, "translation": 3, "scale": 3, "weights": 5}[path]
    times = np.cumsum(rng.uniform(0.01, 0.1, 40))
    values = rng.normal(size=(40, width))
    values = normalize(values) if path == "rotation" else values
    evaluation = np.sort(rng.uniform(times[0], times[-1], 90))
    original = rng.normal(size=(90, width))
    original = normalize(original) if path == "rotation" else original
    rows = rng.integers(0, 90, 200)
    a = np.searchsorted(times, evaluation[rows], side="right") - 1 - rng.integers(0, 3, 200)
    a = np.clip(a, 0, 38)
    b = np.minimum(a + 1 + rng.integers(0, 4, 200), 39)
    u = (evaluation[rows] - times[a]) / (times[b] - times[a])
    rebuilt = interpolate(path, values[a], values[b], u, unit=path == "rotation")
    expected = channel_error(path, rebuilt, original[rows], unit=path == "rotation")
    found = kernels.curve_errors(path, times, evaluation, values, original, rows, a, b)
    np.testing.assert_allclose(found, expected, rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError):  # a key past the curve
        kernels.curve_errors(path, times, evaluation, values, original, rows, a, b + 1)


def test_rebuild_rows_are_the_slerp_and_lerp_between_kept_frames() -> None:
    """Base rows with some slots and columns rebuilt between two frames' keys, rows of one
    span next to each other (their arcs taken once) and spans in any order: the bits of
    slerp_pairs of the unit keys and of a + (b − a) u, the other slots and columns the
    base's."""
    from gltf_framecull.anim.quaternion import normalize

    rng = np.random.default_rng(23)
    base = (normalize(rng.normal(size=(30, 5, 4))), rng.normal(size=(30, 7)))
    keys = (normalize(rng.normal(size=(12, 3, 4))), rng.normal(size=(12, 4)))
    slots, columns = np.array([4, 0, 2]), np.array([6, 1, 2, 3])
    before = np.repeat(rng.integers(0, 9, 8), 3)
    after = before + rng.integers(1, 3, before.size)
    rows, u = rng.integers(0, 30, before.size), rng.random(before.size)
    rotation, other = kernels.rebuild_rows(base, keys, slots, columns, rows, (before, after), u)
    expected_rotation, expected_other = base[0][rows], base[1][rows]
    for d, slot in enumerate(slots):
        expected_rotation[:, slot] = kernels.slerp_pairs(
            keys[0][before, d], keys[0][after, d], u, normalize=False
        )
    a, b = keys[1][before], keys[1][after]
    expected_other[:, columns] = a + (b - a) * u[:, None]
    np.testing.assert_array_equal(rotation, expected_rotation)
    np.testing.assert_array_equal(other, expected_other)
    with pytest.raises(ValueError):  # a frame past the keys
        kernels.rebuild_rows(base, keys, slots, columns, rows, (before, after + 12), u)
