"""Channels that barely move are held at one value (plan/hold.py): at the node's rest value
when that is within reach (the channel dropped), else at the middle of the keys' range;
never when holding would cost more than its share of the bound. Measured on a rigid
two-node GLB whose tracks carry noise of known amplitude, and re-measured by
tests/reference.py."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import reference
from conftest import assert_valid_output

from gltf_framecull import cull, read_asset
from gltf_framecull.anim.sample import channels, read_samplers
from gltf_framecull.gltf.document import glb_bytes
from gltf_framecull.plan.hold import HOLD_SHARE

KEYS = 30
NOISE = 2e-7  # scene units (translations) or relative (scales): float noise of an exporter
OFFSET = np.array([0.0, 0.0, 1e-3])  # node 0's held translation is this far from its rest
TRIANGLE = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def _noise(seed: int, shape: tuple[int, ...]) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-NOISE, NOISE, shape)


def noisy_glb(
    path: Path, wobble_deg: float = 0.0, turn_deg: float = 40.0
) -> dict[str, np.ndarray]:
    """Two nodes, each drawing a unit triangle (node 1 a child of node 0, one unit along x).
    Node 1 turns about z through ±`turn_deg` (a real motion). Its translation and scale are their
    rest values plus NOISE; node 0's translation is its rest plus OFFSET plus NOISE, and its
    rotation wobbles by ±`wobble_deg` about z. Returns the tracks {name: [KEYS, C]}."""
    times = (np.arange(KEYS) / 30.0).astype(np.float32)
    angle = np.radians(turn_deg) * np.sin(2 * np.pi * times / times[-1])
    wobble = np.radians(wobble_deg) * np.sin(6 * np.pi * times / times[-1])
    tracks = {
        "turn": np.stack([0 * angle, 0 * angle, np.sin(angle / 2), np.cos(angle / 2)], 1),
        "translation1": np.array([1.0, 0.0, 0.0]) + _noise(1, (KEYS, 3)),
        "scale1": 1.0 + _noise(2, (KEYS, 3)),
        "translation0": OFFSET + _noise(3, (KEYS, 3)),
        "wobble": np.stack([0 * wobble, 0 * wobble, np.sin(wobble / 2), np.cos(wobble / 2)], 1),
    }
    targets = [(1, "rotation"), (1, "translation"), (1, "scale"), (0, "translation"),
               (0, "rotation")]  # fmt: skip
    blobs = [TRIANGLE.astype(np.float32).tobytes(), times.tobytes()]
    blobs += [v.astype(np.float32).tobytes() for v in tracks.values()]
    views, offset = [], 0
    for blob in blobs:
        views.append({"buffer": 0, "byteOffset": offset, "byteLength": len(blob)})
        offset += len(blob)
    kinds = ["VEC4", "VEC3", "VEC3", "VEC3", "VEC4"]
    accessors = [
        {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
         "min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 0.0]},
        {"bufferView": 1, "componentType": 5126, "count": KEYS, "type": "SCALAR",
         "min": [0.0], "max": [float(times[-1])]},
    ] + [
        {"bufferView": 2 + i, "componentType": 5126, "count": KEYS, "type": kind}
        for i, kind in enumerate(kinds)
    ]  # fmt: skip
    doc = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [
            {"mesh": 0, "children": [1]},
            {"mesh": 0, "translation": [1.0, 0.0, 0.0]},
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "buffers": [{"byteLength": offset}],
        "bufferViews": views,
        "accessors": accessors,
        "animations": [
            {
                "samplers": [{"input": 1, "output": 2 + i} for i in range(len(targets))],
                "channels": [
                    {"sampler": i, "target": {"node": node, "path": target}}
                    for i, (node, target) in enumerate(targets)
                ],
            }
        ],
    }
    path.write_bytes(glb_bytes(doc, b"".join(blobs)))
    return tracks


def written_tracks(path: Path) -> dict[tuple[int, str], np.ndarray]:
    """{(node, path): key values [K, C]} of the file's first animation."""
    asset = read_asset(path)
    animation = asset.gltf["animations"][0]
    samplers = read_samplers(asset, animation)
    return {(c.node, c.path): samplers[c.sampler].key_values for c in channels(animation)}


def test_noise_tracks_are_held_and_the_bound_still_holds(tmp_path: Path) -> None:
    source, out = tmp_path / "noisy.glb", tmp_path / "out.glb"
    tracks = noisy_glb(source)
    report = cull(source, out)
    written = written_tracks(out)
    # node 1's translation and scale are noise about their rest values: dropped
    assert (1, "translation") not in written and (1, "scale") not in written
    # node 0's translation is held off its rest: one key, the middle of the keys' range
    held = written[(0, "translation")]
    assert held.shape[0] == 1
    keys = tracks["translation0"].astype(np.float32)
    np.testing.assert_allclose(held[0], (keys.min(0) + keys.max(0)) / 2, atol=1e-9)
    # the motion keeps its keys; the still rotation (exactly the rest) is dropped as before
    assert written[(1, "rotation")].shape[0] > 2
    assert (0, "rotation") not in written
    strict = reference.vertex_error(source, out, 0, per_interval=8)
    assert strict <= report.error_bound
    assert report.max_vertex_error >= strict * (1 - 1e-6)
    assert_valid_output(source, out)


def test_what_holding_costs_is_what_the_vertices_move(tmp_path: Path) -> None:
    """Nothing but noise moves: the error left is the holding's. Node 0's vertices move by
    exactly its translation's distance from the held value (a lower bound of the error),
    and the estimate keeps the whole within HOLD_SHARE of the bound."""
    source, out = tmp_path / "noisy.glb", tmp_path / "out.glb"
    tracks = noisy_glb(source, turn_deg=0.0)
    report = cull(source, out, max_error=1e-4, no_quantize=True)
    written = written_tracks(out)
    held = written[(0, "translation")]
    assert set(written) == {(0, "translation")}
    assert held.shape[0] == 2 and np.array_equal(held[0], held[1])  # the clip's two ends
    keys = tracks["translation0"].astype(np.float32).astype(float)
    moved = np.linalg.norm(keys - held[0], axis=1).max()
    strict = reference.vertex_error(source, out, 0, per_interval=8)
    assert strict >= moved * (1 - 1e-6)
    assert strict <= HOLD_SHARE * report.error_bound


@pytest.mark.parametrize("wobble_deg", [0.5, 5.0])
def test_a_channel_that_moves_beyond_its_share_is_not_held(
    tmp_path: Path, wobble_deg: float
) -> None:
    source, out = tmp_path / "noisy.glb", tmp_path / "out.glb"
    noisy_glb(source, wobble_deg)
    report = cull(source, out)
    # ±0.5° turns vertices up to 1.4 × 0.0087 = 0.012 away: far above 5% of the bound
    # (0.1% of the size 2.2): kept as a motion, and the noise still held
    written = written_tracks(out)
    assert written[(0, "rotation")].shape[0] > 2
    assert (1, "translation") not in written
    assert reference.vertex_error(source, out, 0, per_interval=8) <= report.error_bound


def test_a_bound_below_the_noise_holds_nothing(tmp_path: Path) -> None:
    source, out = tmp_path / "noisy.glb", tmp_path / "out.glb"
    noisy_glb(source)
    cull(source, out, max_error=1e-7, no_quantize=True)
    written = written_tracks(out)
    assert written[(1, "translation")].shape[0] > 1
    assert written[(0, "translation")].shape[0] > 1
