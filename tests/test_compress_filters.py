"""Issue 13, `--compress meshopt` with the meshopt filters on animation keys (QUATERNION on
16-bit rotations, EXPONENTIAL on float translations, scales and weights): the bits the
final measure allows, the share of the bound the frames leave them (steps.FRAME_SHARES),
the bound as the reference and three.js pose the file; and animation bytes counted as
stored. The lossless compression itself: test_compress.py."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from compressed_inputs import EXT, compressed_views, document
from conftest import assert_valid_output, real_asset, three_posed
from reference import Reference, vertex_error
from strict_cases import glb_parts

from gltf_framecull import cull


def filtered_views(doc: dict) -> dict[str, int]:
    """How many compressed bufferViews use each filter."""
    counts: dict[str, int] = {}
    for ext in compressed_views(doc).values():
        if "filter" in ext:
            counts[ext["filter"]] = counts.get(ext["filter"], 0) + 1
    return counts


def assert_filters_follow_the_paths(doc: dict) -> None:
    """QUATERNION views hold rotation outputs (normalized SHORT VEC4, 8 bytes), EXPONENTIAL
    ones float translation, scale or weight outputs; no view mixes the two."""
    paths: dict[int, set[str]] = {}
    for animation in doc["animations"]:
        for channel in animation["channels"]:
            output = animation["samplers"][channel["sampler"]]["output"]
            paths.setdefault(output, set()).add(channel["target"]["path"])
    filters = {i: e["filter"] for i, e in compressed_views(doc).items() if "filter" in e}
    for index, accessor in enumerate(doc["accessors"]):
        kind = filters.get(accessor.get("bufferView"))
        if kind == "QUATERNION":
            assert paths[index] == {"rotation"} and accessor["componentType"] == 5122
            assert accessor["normalized"] and accessor["type"] == "VEC4"
        elif kind == "EXPONENTIAL":
            assert paths[index] <= {"translation", "scale", "weights"}
            assert accessor["componentType"] == 5126


def assert_three_within_bound(source: Path, out: Path, report, animation: int, count: int) -> None:
    """As three.js (its own MeshoptDecoder) poses `out`, at `count` of the animation's
    measured times spread over the clip, no vertex is further from the source than the bound
    (to 1e-5 of the size: three.js poses in float32)."""
    times = Reference(source).measured_times(animation)
    for time in times[np.linspace(0, times.size - 1, count).astype(int)]:
        posed = three_posed(out, animation, float(time))
        distance = np.linalg.norm(posed - three_posed(source, animation, float(time)), axis=1)
        assert distance.max() <= report.error_bound + 1e-5 * report.model_size


# (chain.glb's shared frames: filtered, its file is 16 bytes larger than lossless, which is
# then kept, filters.py `_finish`)
@pytest.mark.parametrize("name", ["multi.glb", "Fox.glb"])
def test_filters_shrink_the_keys_within_the_bound(
    name: str, synthetic: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """QUATERNION on 16-bit rotations and EXPONENTIAL on float translations, scales and
    weights, with the bits the final measure allows: fewer animation bytes than lossless
    compression of the same frames (the frames given the whole bound, the first share of
    steps.FRAME_SHARES), the bound held by the report, by the reference's every-vertex
    measure, and as three.js (its own MeshoptDecoder) poses the file."""
    from gltf_framecull.pipeline import steps

    monkeypatch.setattr(steps, "FRAME_SHARES", (1.0,))
    source = real_asset(name) if name == "Fox.glb" else synthetic / name
    lossless = tmp_path / "lossless.glb"
    cull(source, lossless, compress="meshopt", no_quantize=True)
    assert not filtered_views(document(lossless))  # --no-quantize: nothing lossy
    out = tmp_path / "filtered.glb"
    report = cull(source, out, compress="meshopt", keys="shared")
    doc = document(out)
    assert "QUATERNION" in filtered_views(doc)
    assert_filters_follow_the_paths(doc)
    plain = cull(source, tmp_path / "plain.glb", keys="shared")  # the same frames, uncompressed
    assert [a.keys_after for a in plain.animations] == [a.keys_after for a in report.animations]
    assert report.file_bytes_after < plain.file_bytes_after
    assert report.max_vertex_error <= report.error_bound
    worst = max(report.animations, key=lambda a: a.max_vertex_error)
    for animation in report.animations if name != "Fox.glb" else [worst]:  # (Fox: seconds)
        assert vertex_error(source, out, animation.index) <= report.error_bound
    assert_three_within_bound(source, out, report, worst.index, 2)
    assert_valid_output(source, out)
    again = cull(out, tmp_path / "again.glb", compress="meshopt", keys="shared")
    assert again.status == "already processed"


def test_animation_bytes_count_what_is_stored() -> None:
    """A sampler accessor's part in a meshopt-compressed bufferView counts as that view's
    compressed byteLength, once for every accessor in it; other parts by their decoded
    size: 10 float times (40) + one compressed view of 37 bytes holding two outputs + a
    sparse output of 3 UNSIGNED_SHORT indices and 3 float VEC3 values (6 + 36), 119."""
    from gltf_framecull.gltf.prune import animation_bytes

    meshopt_view = {"buffer": 0, "byteLength": 80, "extensions": {EXT: {"byteLength": 37}}}
    doc = {
        "bufferViews": [{"buffer": 0, "byteLength": 40}, meshopt_view, {"buffer": 0}, {}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 10, "type": "SCALAR"},
            {"bufferView": 1, "componentType": 5122, "count": 5, "type": "VEC4"},
            {"bufferView": 1, "componentType": 5122, "count": 5, "type": "VEC4"},
            {
                "componentType": 5126,
                "count": 10,
                "type": "VEC3",
                "sparse": {
                    "count": 3,
                    "indices": {"bufferView": 2, "componentType": 5123},
                    "values": {"bufferView": 3},
                },
            },
        ],
        "animations": [
            {
                "samplers": [
                    {"input": 0, "output": 1},
                    {"input": 0, "output": 2},
                    {"input": 0, "output": 3},
                ]
            }
        ],
    }
    assert animation_bytes(doc) == 40 + 37 + 6 + 36
    del meshopt_view["extensions"]
    assert animation_bytes(doc) == 40 + 2 * 5 * 8 + 6 + 36


@pytest.mark.parametrize("name", ["chain.glb", "multi.glb"])
def test_filters_get_the_share_of_the_bound_that_writes_the_smallest_file(
    name: str, synthetic: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With meshopt filters, the frames are chosen at each share of the bound in
    FRAME_SHARES and the smallest file wins: no larger than with the frames given the whole
    bound, the same as the smallest of the shares run one by one, and within the bound as
    the reference measures it (every vertex, 8 times per frame interval)."""
    from gltf_framecull.pipeline import steps

    source = synthetic / name
    sizes = {}
    for share in steps.FRAME_SHARES:
        monkeypatch.setattr(steps, "FRAME_SHARES", (share,))
        sizes[share] = cull(source, tmp_path / f"{share}.glb", compress="meshopt").file_bytes_after
    monkeypatch.undo()
    out = tmp_path / "best.glb"
    report = cull(source, out, compress="meshopt")
    assert report.file_bytes_after == min(sizes.values()) <= sizes[1.0]
    assert report.max_vertex_error <= report.error_bound
    animations = len(document(out)["animations"])
    strict = max(vertex_error(source, out, a, per_interval=8) for a in range(animations))
    assert strict <= report.error_bound
    assert_valid_output(source, out)


def test_compressed_keys_are_the_smaller_of_per_channel_and_shared(
    synthetic: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With filters, animations that chose per-channel keys by their uncompressed bytes are
    also written on their shared frames, and the smaller file wins: no larger than either
    alone (chain.glb: two of its animations choose per-channel keys), within the bound by
    the reference, valid."""
    from gltf_framecull.pipeline import steps

    source = synthetic / "chain.glb"
    monkeypatch.setattr(steps, "FRAME_SHARES", (1.0,))
    shared = cull(source, tmp_path / "shared.glb", compress="meshopt", keys="shared")
    planned = cull(source, tmp_path / "plain.glb")  # uncompressed: per-channel where it wins
    assert "per-channel" in [a.keys for a in planned.animations]
    with monkeypatch.context() as patch:
        patch.setattr(steps, "_key_alternatives", lambda run: [run])
        alone = cull(source, tmp_path / "alone.glb", compress="meshopt")
    assert "per-channel" in [a.keys for a in alone.animations]
    out = tmp_path / "best.glb"
    report = cull(source, out, compress="meshopt")
    # (the same keys as one of them; the file's record of the settings may differ in length)
    assert report.file_bytes_after <= min(shared.file_bytes_after, alone.file_bytes_after)
    assert report.animation_bytes_after in (
        shared.animation_bytes_after,
        alone.animation_bytes_after,
    )
    animations = len(document(out)["animations"])
    strict = max(vertex_error(source, out, a, per_interval=8) for a in range(animations))
    assert strict <= report.error_bound
    assert_valid_output(source, out)


def test_exponent_bits_are_lowered_on_their_own(
    synthetic: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """After the ladder of paired bits, the EXPONENTIAL bits of each animation are searched
    again alone (filters.refine_exponents): chain.glb's translations and scales need fewer
    mantissa bits than the ladder pairs with its rotations' bits. The file is smaller than
    the ladder's, and the bound still holds by the reference's every-vertex measure and as
    three.js poses the file."""
    from gltf_framecull.pipeline import steps

    source = synthetic / "chain.glb"
    monkeypatch.setattr(steps, "FRAME_SHARES", (1.0,))
    with monkeypatch.context() as patch:
        patch.setattr(steps, "refine_exponents", lambda run, build_and_measure: None)
        ladder = cull(source, tmp_path / "ladder.glb", compress="meshopt")
    out = tmp_path / "refined.glb"
    report = cull(source, out, compress="meshopt")
    assert "EXPONENTIAL" in filtered_views(document(out))
    assert report.animation_bytes_after < ladder.animation_bytes_after
    assert [a.keys_after for a in report.animations] == [a.keys_after for a in ladder.animations]
    for animation in report.animations:
        strict = vertex_error(source, out, animation.index, per_interval=8)
        assert strict <= report.error_bound
    worst = max(report.animations, key=lambda a: a.max_vertex_error)
    assert_three_within_bound(source, out, report, worst.index, 3)
    assert_valid_output(source, out)


def quaternion_bits(path: Path) -> dict[int, int]:
    """Rotation output accessor → the K its QUATERNION-filtered elements hold, read from the
    filter input (the extension's Appendix B: input[3] | 3 is (1 << (K − 1)) − 1); every
    element of one accessor holds the same K."""
    import meshopt

    doc, binary = glb_parts(path)
    found = {}
    for index, accessor in enumerate(doc["accessors"]):
        ext = doc["bufferViews"][accessor["bufferView"]].get("extensions", {}).get(EXT, {})
        if ext.get("filter") != "QUATERNION":
            continue
        start = ext.get("byteOffset", 0)
        raw = np.frombuffer(binary[start : start + ext["byteLength"]], np.uint8)
        rows = meshopt.decode_vertex_buffer(raw, ext["count"], 8)  # no filter: its input
        first = accessor.get("byteOffset", 0) // 8
        ones = np.frombuffer(rows.tobytes(), "<i2").reshape(-1, 4)[first:, 3][: accessor["count"]]
        bits = {int(one | 3).bit_length() + 1 for one in ones}
        assert len(bits) == 1
        found[index] = bits.pop()
    return found


def test_rotation_bits_follow_the_lever_arm() -> None:
    """K = ⌊level + log2(arm / top)⌋ within 4..16, by hand: the longest arm gets the level's
    whole bits, half the arm one bit fewer, a third 12 − 1.585 → 10; a half level moves the
    rounding (12.5 and a third: 10.9 → 10, 12.5 and two thirds: 11.9 → 11); no arm: 4;
    an arm or a longest arm that is not a number: the whole level."""
    from gltf_framecull.gltf.filters import rotation_bits

    assert rotation_bits(12, 2.0, 2.0) == 12
    assert rotation_bits(12, 1.0, 2.0) == 11
    assert rotation_bits(12, 1.0, 3.0) == 10
    assert rotation_bits(12.5, 1.0, 3.0) == 10
    assert rotation_bits(12.5, 2.0, 3.0) == 11
    assert rotation_bits(8, 1e-6, 3.0) == rotation_bits(8, 0.0, 3.0) == 4
    assert rotation_bits(16.5, 3.0, 3.0) == 16 and rotation_bits(9.75, 0.0, 0.0) == 9
    assert rotation_bits(12, math.nan, 3.0) == rotation_bits(12, 1.0, math.nan) == 12
    assert rotation_bits(12, 1.0, math.inf) == 4  # (the measure judges; no math error)


def test_each_rotation_gets_the_bits_of_its_lever_arm(
    synthetic: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Rotation outputs of different lever arms share one QUATERNION view, each with its own
    K: per animation, the ⌊level + log2(arm / top)⌋ of one level, a multiple of a quarter
    bit (the ladder's whole levels, refined by quarter bits), the arms those the run
    measured (plan/perchannel.lever_arms). The file holds the bound by the
    reference's every-vertex measure and as three.js (its own MeshoptDecoder) poses it."""
    from gltf_framecull.pipeline import filters, steps
    from gltf_framecull.plan import perchannel

    arms: list[np.ndarray] = []
    measured = perchannel.lever_arms
    monkeypatch.setattr(perchannel, "lever_arms", lambda *a: arms.append(measured(*a)) or arms[-1])
    monkeypatch.setattr(steps, "FRAME_SHARES", (1.0,))
    source, out = synthetic / "multi.glb", tmp_path / "arms.glb"
    report = cull(source, out, compress="meshopt", keys="shared")
    bits, doc = quaternion_bits(out), document(out)
    assert filtered_views(doc)["QUATERNION"] == 1 and len(set(bits.values())) > 1
    for animation in doc["animations"]:
        reach = {}
        for channel in animation["channels"]:
            output = animation["samplers"][channel["sampler"]]["output"]
            if output in bits:
                reach[output] = max(reach.get(output, 0.0), arms[-1][channel["target"]["node"]])
        top = max(reach.values())
        expected = [
            {o: min(max(math.floor(level + math.log2(r / top)), 4), 16) for o, r in reach.items()}
            for level in np.arange(8.0, filters.LEVELS[-1][0] + 0.125, 0.25)  # and refined
        ]
        assert {o: bits[o] for o in reach} in expected
    for animation in report.animations:
        assert vertex_error(source, out, animation.index, per_interval=8) <= report.error_bound
    worst = max(report.animations, key=lambda a: a.max_vertex_error)
    assert_three_within_bound(source, out, report, worst.index, 3)
    assert_valid_output(source, out)


def test_bits_by_lever_arm_write_fewer_bytes_than_one_k(
    dancer: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """On the demo dancer (25 joints, from the hips to the fingers), the same frames with
    each rotation's bits set by its lever arm take fewer animation bytes than with every
    rotation at its level's whole bits (filters.rotation_bits replaced by ⌊level⌋), and
    both hold the bound by the reference's every-vertex measure."""
    from gltf_framecull.gltf import filters as gltf_filters
    from gltf_framecull.pipeline import steps

    monkeypatch.setattr(steps, "FRAME_SHARES", (1.0,))
    out, flat = tmp_path / "arms.glb", tmp_path / "one_k.glb"
    report = cull(dancer, out, compress="meshopt", keys="shared")
    with monkeypatch.context() as patch:
        patch.setattr(gltf_filters, "rotation_bits", lambda level, arm, top: math.floor(level))
        uniform = cull(dancer, flat, compress="meshopt", keys="shared")
    assert len(set(quaternion_bits(flat).values())) == 1 < len(set(quaternion_bits(out).values()))
    assert [a.keys_after for a in uniform.animations] == [a.keys_after for a in report.animations]
    assert report.animation_bytes_after < uniform.animation_bytes_after
    for path in (out, flat):
        assert vertex_error(dancer, path, 0, per_interval=8) <= report.error_bound


def test_levels_below_the_bisection_are_probed() -> None:
    """The error is not monotone in the filter bits, so each animation of the chosen run
    then tries the PROBES quarter levels below its own (not below 8) and keeps the coarsest
    that holds, by hand: animation 0 at 12, the bound held at 11.5 and 10.75 (not at 11.75,
    11.25, 11 and 10.5), ends at 10.75; animation 1 at 8.5, over at 8.25 and 8, stays at 8.5;
    one build per step down (6), each animation at its next level down while it has one,
    else at its best; the EXPONENTIAL bits kept."""
    from types import SimpleNamespace

    from gltf_framecull.gltf.compress import Compression
    from gltf_framecull.pipeline import filters

    assert filters.PROBES == 6
    holding = {0: {11.5, 10.75}, 1: set()}
    builds: list[dict] = []

    def build_and_measure(run: SimpleNamespace, trial: set[int]) -> None:
        builds.append({a: level for a, (level, _) in run.compression.filters.items()})
        run.errors = {
            a: SimpleNamespace(maximum=0.5 if level in holding[a] else 2.0)
            for a, (level, _) in run.compression.filters.items()
            if a in trial  # a trial measures only the animations it names
        }

    run = SimpleNamespace(compression=Compression("EXT", False, False), errors={}, bound=1.0)
    found = filters._probe_below(run, {0: (12.0, 16), 1: (8.5, 9)}, build_and_measure)
    assert found == {0: (10.75, 16), 1: (8.5, 9)}
    assert builds == [
        {0: 11.75, 1: 8.25},
        {0: 11.5, 1: 8.0},
        {0: 11.25, 1: 8.5},
        {0: 11.0, 1: 8.5},
        {0: 10.75, 1: 8.5},
        {0: 10.5, 1: 8.5},
    ]


@pytest.mark.parametrize("fraction", [0.3, 0.9, 0.999, 1.001, 2.0])
def test_a_trial_measure_answers_as_the_exact_one(
    fraction: float, synthetic: Path, tmp_path: Path
) -> None:
    """The filter trials' measure (metrics.vertex_error with a limit): at every time, within
    the limit exactly where the exact measure is, and the exact error wherever that is over
    it, on a filtered file (its keys posed both renormalized and as three.js does)."""
    from gltf_framecull import read_asset
    from gltf_framecull.anim.pose import world_matrices
    from gltf_framecull.anim.stack import rest_transforms
    from gltf_framecull.gltf.scene import node_parents
    from gltf_framecull.measure.metrics import vertex_error as measured
    from gltf_framecull.measure.probes import build_probes, model_size

    source, out = synthetic / "multi.glb", tmp_path / "filtered.glb"
    cull(source, out, compress="meshopt")
    original, result = read_asset(source), read_asset(out)
    rest = world_matrices(original, rest_transforms(original.gltf), node_parents(original))[0]
    probes = build_probes(original, rest, model_size(original, rest))
    for animation in range(len(original.gltf["animations"])):
        exact = measured(original, result, animation, probes)
        limit = fraction * exact.maximum
        trial = measured(original, result, animation, probes, limit)
        np.testing.assert_array_equal(trial.per_time <= limit, exact.per_time <= limit)
        over = exact.per_time > limit
        np.testing.assert_allclose(trial.per_time[over], exact.per_time[over], rtol=1e-12)
        assert (trial.maximum <= limit) == (exact.maximum <= limit)
