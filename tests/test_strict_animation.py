"""Issue 12, animation content and bounded time: keys the tool cannot read as glTF
defines them (refused with the place, or left as they are with --keep-invalid), keys it
writes as they are, and inputs whose size or shape would make a step quadratic or deep.
On inputs made here from the synthetic fixtures (strict_cases.py); the contract as in
test_strict.py."""

from __future__ import annotations

import time

import numpy as np
import pytest
from reference import vertex_error
from strict_cases import assert_refused, edited, edited_floats, glb_parts, run, set_path, write_glb

from gltf_framecull.anim.select import removal_rank, select_within_bound, spread_order
from gltf_framecull.gltf.scene import depth_levels
from gltf_framecull.shell import cli

# --- animation content -----------------------------------------------------------------

ANIMATION = [
    ("times-decreasing", 6, {5: 0.01}, "/animations/0/samplers/0/input: key times are negative"),
    ("times-negative", 6, {0: -1.0}, "/animations/0/samplers/0/input: key times are negative"),
    ("times-nan", 6, {3: float("nan")}, "/animations/0/samplers/0/input: key times are empty"),
    ("value-inf", 11, {4: float("inf")}, "/animations/0/samplers/4/output: output values"),
    ("zero-quaternion", 7, {0: 0.0, 1: 0.0, 2: 0.0, 3: 0.0}, "the zero quaternion"),
]


@pytest.mark.parametrize(("name", "accessor", "values", "expected"), ANIMATION,
                         ids=[a[0] for a in ANIMATION])  # fmt: skip
def test_animation_content_is_checked(
    capsys, synthetic, tmp_path, name, accessor, values, expected
) -> None:
    source = edited_floats(synthetic / "chain.glb", tmp_path / "in.glb", accessor, values)
    assert_refused(capsys, source, tmp_path / "out.glb", expected)
    code = cli.main([str(source), str(tmp_path / "out.glb"), "--keep-invalid"])
    lines = capsys.readouterr().out.splitlines()
    assert code == 0 and any("'Wave' cannot be read" in line for line in lines), lines


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (lambda d: set_path(d, "/accessors/7/count", 59), "output count does not match"),
        (lambda d: set_path(d, "/nodes/2/matrix", [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]),
         "/animations/0/channels/0/target: animates node 2, which has a matrix"),
        (lambda d: d["accessors"][7].update(componentType=5125, normalized=True),
         "/animations/0/samplers/0/output: a rotation output must be FLOAT or a normalized "
         "BYTE, UNSIGNED_BYTE, SHORT or UNSIGNED_SHORT, not normalized UNSIGNED_INT"),
        (lambda d: d["accessors"][11].update(componentType=5122, count=120, normalized=True),
         "/animations/0/samplers/4/output: a translation output must be FLOAT, not normalized "
         "SHORT"),
        (lambda d: set_path(d, "/accessors/6/componentType", 5125),
         "/animations/0/samplers/0/input: the input accessor is not FLOAT"),
    ],
    ids=["count", "matrix-node", "rotation-uint", "translation-short", "input-uint"],
)  # fmt: skip
def test_animation_structure_is_checked(capsys, synthetic, tmp_path, edit, expected) -> None:
    """Keys the tool cannot read as glTF defines them (glTF 2.0 animation sampler formats:
    FLOAT times; FLOAT translations and scales; FLOAT or normalized 8/16-bit rotations and
    weights): refused with the place, or left as they are with --keep-invalid."""
    source = edited(synthetic / "chain.glb", tmp_path / "in.glb", edit)
    assert_refused(capsys, source, tmp_path / "out.glb", expected)
    assert run(capsys, source, tmp_path / "out.glb", "--keep-invalid")[0] == 0


def test_the_first_problem_in_channel_order_is_named(capsys, synthetic, tmp_path) -> None:
    """Samplers are decoded first and their times and values checked all at once; with
    more than one problem, the one named is still the first a sampler-by-sampler read
    meets: here an infinite rotation key in sampler 0 before a count that does not match
    in sampler 4 (whose decoding fails first), and a zero quaternion in sampler 0 before
    an infinite translation in sampler 4."""
    source = edited_floats(synthetic / "chain.glb", tmp_path / "a.glb", 7, {5: float("inf")})
    both = edited(source, tmp_path / "in.glb", lambda d: set_path(d, "/accessors/11/count", 59))
    expected = "/animations/0/samplers/0/output: output values are not finite"
    assert_refused(capsys, both, tmp_path / "out.glb", expected)
    zero = {0: 0.0, 1: 0.0, 2: 0.0, 3: 0.0}
    source = edited_floats(synthetic / "chain.glb", tmp_path / "b.glb", 7, zero)
    both = edited_floats(source, tmp_path / "in2.glb", 11, {4: float("inf")})
    expected = "/animations/0/samplers/0/output: a rotation key is the zero quaternion"
    assert_refused(capsys, both, tmp_path / "out.glb", expected)


def test_rotations_of_other_lengths_are_written_as_they_are(synthetic, tmp_path) -> None:
    """chain.glb with its rotation keys of lengths 0.5 to 1.1 (glTF requires unit keys;
    three.js plays their length, other runtimes renormalize): those samplers are written
    as they are (not rebuilt, fitted or quantized, which would change three.js's pose), and
    the independent reference, which plays both ways, finds the bound held."""
    doc, binary = glb_parts(synthetic / "chain.glb")
    data = np.frombuffer(binary, np.uint8).copy()
    for accessor in (7, 8, 9, 10):
        view = doc["bufferViews"][doc["accessors"][accessor]["bufferView"]]
        start = view.get("byteOffset", 0)
        keys = data[start : start + view["byteLength"]].view(np.float32).reshape(-1, 4)
        keys *= (0.8 + 0.3 * np.sin(np.arange(keys.shape[0]) / 5.0))[:, None].astype(np.float32)
    source = write_glb(tmp_path / "in.glb", doc, data.tobytes())
    from gltf_framecull import cull

    report = cull(source, tmp_path / "out.glb")
    assert report.max_vertex_error <= report.error_bound
    assert vertex_error(source, tmp_path / "out.glb", 0, per_interval=4) <= report.error_bound
    written, _ = glb_parts(tmp_path / "out.glb")
    rotations = [
        s["output"] for s in written["animations"][0]["samplers"]
        if written["accessors"][s["output"]]["type"] == "VEC4"
    ]  # fmt: skip
    for accessor in rotations:
        stored = written["accessors"][accessor]
        assert stored["componentType"] == 5126 and stored["count"] == 60


# --- bounded time ----------------------------------------------------------------------


def test_depth_levels_of_a_long_chain_is_fast() -> None:
    parents = np.arange(-1, 99_999)
    started = time.perf_counter()
    levels = depth_levels(parents)
    assert time.perf_counter() - started < 2.0  # shared machine; one np.isin per level: 30 s
    assert len(levels) == 100_000 and levels[-1].tolist() == [99_999]


def test_selection_terminates_on_tied_ranks() -> None:
    """Keys merged within the frame tolerance share a rank: the loop still ends."""
    rank = np.array([0, 3, 3, 3, 3, 1, 1, 0])

    def no_error(frames, before, after):
        return np.zeros(frames.size)

    kept = select_within_bound(rank, no_error, 1.0)
    assert kept[0] and kept[-1] and kept.sum() == 2


def test_tied_scores_take_logarithmic_rounds() -> None:
    """A held pose or a constant spin scores every frame alike. Ranked by frame order, the
    selection would remove one frame of such a run per round (a fuzzed 120,000-key clip
    ran past 300 s, and took 106 s with the ties spread); with the ties spread
    (`spread_order`) about half the run goes each round."""
    for frames in (1_000, 100_000):
        rank = removal_rank(np.zeros(frames), np.zeros(frames))
        assert sorted(rank.tolist()) == list(range(frames))
        rounds = []

        def no_error(candidates, before, after, rounds=rounds):
            rounds.append(candidates.size)
            return np.zeros(candidates.size)

        kept = select_within_bound(rank, no_error, 1.0)
        assert kept.sum() == 2
        assert len(rounds) <= 3 * np.log2(frames), len(rounds)
    np.testing.assert_array_equal(spread_order(8), [0, 4, 2, 6, 1, 5, 3, 7])
