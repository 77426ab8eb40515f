"""Runtime conformance: three.js (GLTFLoader + AnimationMixer, run in Node by
js/three_pose.mjs) plays our files as our own forward kinematics predicts.

For every culled animation of the output (at most MAX_ANIMATIONS per file), and for every
animation of the unprocessed synthetic fixtures (every sampler form the spec allows: STEP,
LINEAR, CUBICSPLINE, normalized-integer rotations, sparse outputs, matrix nodes), the world
position of every animated node and every skin joint, at the key times and their midpoints,
must agree within TOLERANCE_REL × the model size.

One known deviation of three.js (0.187) from glTF 2.0 is modelled, not hidden: see
`three_rotation`. Nodes below a normalized-integer rotation channel are compared, just as
strictly, with that model of three.js; every other node with our spec prediction.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import ANIMATED_SYNTHETIC, JS_DIR, MOCAP_ASSETS, REAL_ASSETS
from scipy.spatial.transform import Rotation

from gltf_framecull import Asset, read_asset
from gltf_framecull.anim.pose import node_matrices, pose, world_matrices
from gltf_framecull.anim.sample import (
    Sampler,
    channels,
    frame_grid,
    midpoints,
    read_samplers,
    sample,
)
from gltf_framecull.anim.stack import local_transforms, rest_transforms
from gltf_framecull.gltf.scene import depth_levels, node_parents
from gltf_framecull.measure.probes import model_size

TOLERANCE_REL = 1e-5  # of the model size, absolute, per coordinate (the project's spec)
MAX_ANIMATIONS = 4  # culled animations compared per file, those with the most keys
SYNTHETIC = ANIMATED_SYNTHETIC
FLOAT = 5126
NLERP_ABOVE = 0.9995  # three.js's Quaternion.slerpFlat: nlerp when the raw dot is at least this


def node_command() -> list[str]:
    """`node three_pose.mjs`; fails the test when node or three.js is not installed."""
    node = shutil.which("node")
    if node is None or not (JS_DIR / "node_modules" / "three").is_dir():
        pytest.fail("node or three.js (tests/js/node_modules) is missing: run `make test`")
    return [node, str(JS_DIR / "three_pose.mjs")]


def run_three(path: Path, requests: list[dict[str, Any]], workdir: Path) -> list[dict[str, Any]]:
    """three.js's answers to pose `requests` on `path`: one node process for all of them."""
    request_file = workdir / f"three_request_{path.stem}.json"
    request_file.write_text(json.dumps(requests))
    done = subprocess.run(
        [*node_command(), str(path), str(request_file)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout)


def tracked(asset: Asset, animation: dict[str, Any]) -> np.ndarray:
    """Every node the animation targets plus every skin joint, sorted [N]."""
    nodes = {c.node for c in channels(animation)}
    nodes |= {j for skin in asset.gltf.get("skins", []) for j in skin.get("joints", [])}
    return np.array(sorted(nodes), dtype=np.int64)


def quantized_rotations(asset: Asset, animation: dict[str, Any]) -> dict[int, int]:
    """{node: sampler} of the rotation channels whose output is a normalized integer."""
    found = {}
    for channel in channels(animation):
        output = animation["samplers"][channel.sampler]["output"]
        if channel.path == "rotation" and asset.gltf["accessors"][output]["componentType"] != FLOAT:
            found[channel.node] = channel.sampler
    return found


def below(nodes: set[int], parents: np.ndarray) -> np.ndarray:
    """Mask [N] of the nodes with a strict ancestor in `nodes`."""
    mask = np.zeros(parents.size, bool)
    for level in depth_levels(parents)[1:]:
        mask[level] = mask[parents[level]] | np.isin(parents[level], list(nodes))
    return mask


def three_rotation(sampler: Sampler, t: np.ndarray) -> np.ndarray:
    """Rotations [F, 4] as three.js evaluates a normalized-integer rotation sampler.

    The spec's slerp is defined on unit quaternions, and a node rotation is a unit quaternion;
    decoded BYTE / SHORT keys are only nearly unit (|q| = 1 ± 0.4 % for BYTE). three.js
    (GLTFLoader._getArrayFromAccessor, Quaternion.slerpFlat, Matrix4.compose) never
    normalizes them: it slerps the raw keys (nlerp, normalized, when their raw dot is at least
    0.9995), copies raw keys for STEP and outside the key range, and composes the node matrix
    from the raw quaternion, which for |q| = n is (1 - n²) I + n² R, not a rotation. A child
    then moves by about |1 - n²| · |R - I| · its offset: 1.9e-5 × the model size for
    quantized.glb's BYTE rotation, more than the tolerance. (three.js also decodes BYTE as
    c / 127 without the spec's max(·, -1); only c = -128 differs, which the spec's encoder
    round(f · 127) never writes.)
    """
    values, times = sampler.key_values, sampler.times
    if sampler.interpolation == "CUBICSPLINE":  # normalized in between, like the spec
        result = sample(sampler, t)
    elif times.size == 1:
        result = np.repeat(values[:1], t.size, axis=0)
    else:
        k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, times.size - 2)
        if sampler.interpolation == "STEP":
            result = values[k + (t >= times[k + 1])]
        else:
            result = raw_slerp(values[k], values[k + 1], (t - times[k]) / np.diff(times)[k])
    result[t < times[0]] = values[0]
    result[t >= times[-1]] = values[-1]
    return result


def raw_slerp(q0: np.ndarray, q1: np.ndarray, u: np.ndarray) -> np.ndarray:
    """three.js's Quaternion.slerpFlat [F, 4] of unnormalized quaternions [F, 4] at u [F]."""
    same = np.all(q0 == q1, axis=-1)
    dot = np.sum(q0 * q1, axis=-1)
    q1 = np.where(dot[:, None] < 0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.minimum(dot, 1.0))
    spherical = dot < NLERP_ABOVE
    sin = np.where(spherical, np.sin(theta), 1.0)
    w0 = np.where(spherical, np.sin((1 - u) * theta) / sin, 1 - u)
    w1 = np.where(spherical, np.sin(u * theta) / sin, u)
    q = w0[:, None] * q0 + w1[:, None] * q1
    q[~spherical] /= np.linalg.norm(q[~spherical], axis=-1, keepdims=True)
    return np.where(same[:, None], q0, q)


def three_model_world(
    asset: Asset, animation: dict[str, Any], samplers: dict[int, Sampler], times: np.ndarray
) -> np.ndarray:
    """World matrices [F, N, 4, 4] as three.js poses them (see `three_rotation`)."""
    local = local_transforms(asset.gltf, samplers, channels(animation), times)
    for node, index in quantized_rotations(asset, animation).items():
        local.rotation[:, node] = three_rotation(samplers[index], times)
    n2 = np.sum(local.rotation**2, axis=-1)[..., None, None]
    world = np.zeros((*local.rotation.shape[:2], 4, 4))
    frames, count = local.rotation.shape[:2]
    unit = Rotation.from_quat(local.rotation.reshape(-1, 4)).as_matrix()
    unit = unit.reshape(frames, count, 3, 3)
    rotation = (1 - n2) * np.eye(3) + n2 * unit
    world[..., :3, :3] = rotation * local.scale[..., None, :]
    world[..., :3, 3] = local.translation
    world[..., 3, 3] = 1.0
    for index, matrix in node_matrices(asset.gltf).items():
        world[:, index] = matrix
    parents = node_parents(asset)
    for level in depth_levels(parents)[1:]:
        world[:, level] = world[:, parents[level]] @ world[:, level]
    return world


@dataclass
class Agreement:
    """How far three.js is from the prediction for one animation (scene units)."""

    index: int
    spec: float  # nodes compared with our spec prediction
    model: float  # nodes below a quantized rotation, compared with the three.js model
    deviation: float  # those nodes: three.js against the spec (what the model explains)
    motion: float  # the largest distance a compared node travels in three.js


def compare(path: Path, indices: list[int], workdir: Path) -> list[Agreement]:
    """Pose animations `indices` of `path` with our code and with three.js."""
    asset = read_asset(path)
    parents = node_parents(asset)
    plans = []
    for index in indices:
        animation = asset.gltf["animations"][index]
        samplers = read_samplers(asset, animation)
        times = midpoints(frame_grid([s.times for s in samplers.values()]))
        plans.append((index, animation, samplers, times, tracked(asset, animation)))
    requests = [
        {"animation": i, "times": t.tolist(), "nodes": n.tolist()} for i, _, _, t, n in plans
    ]
    answers = run_three(path, requests, workdir)
    agreements = []
    for (index, animation, samplers, times, nodes), answer in zip(plans, answers, strict=True):
        # gltf.scene is a plain Group: three.js adds no root transform of its own.
        assert answer["sceneMatrix"] == np.eye(4).ravel().tolist()
        theirs = np.array(answer["positions"], float).reshape(times.size, nodes.size, 3)
        ours = pose(asset, animation, times, parents, samplers)[:, nodes][..., :3, 3]
        # Nodes outside the default scene are not in gltf.scene: no runtime plays them.
        shown = np.array(answer["inScene"], bool)
        assert shown.any(), f"{path.name}: no tracked node of animation {index} is in the scene"
        modelled = below(set(quantized_rotations(asset, animation)), parents)[nodes] & shown
        strict = shown & ~modelled
        model = three_model_world(asset, animation, samplers, times)[:, nodes][..., :3, 3]
        error = np.abs(ours - theirs).max(axis=(0, 2))
        agreements.append(
            Agreement(
                index=index,
                spec=float(error[strict].max(initial=0.0)),
                model=float(np.abs(model - theirs)[:, modelled].max(initial=0.0)),
                deviation=float(error[modelled].max(initial=0.0)),
                motion=float(np.ptp(theirs[:, shown], axis=0).max(initial=0.0)),
            )
        )
    return agreements


def assert_three_agrees(
    path: Path, indices: list[int], size: float, workdir: Path, label: str = ""
) -> list[Agreement]:
    """three.js poses every animation of `indices` within TOLERANCE_REL × `size`."""
    assert indices, f"{path.name}: no animation to compare"
    agreements = compare(path, indices, workdir)
    worst = max(max(a.spec, a.model) for a in agreements) / size
    deviation = max(a.deviation for a in agreements) / size
    print(
        f"\n{label or path.name}: size {size:.4g}, max disagreement {worst:.2e} of the size "
        f"(quantized-rotation deviation from the spec {deviation:.2e}) over animations {indices}"
    )
    tolerance = TOLERANCE_REL * size
    bad = [a for a in agreements if max(a.spec, a.model) > tolerance]
    assert not bad, f"{label or path.name}: three.js disagrees beyond {tolerance:.3g}: {bad}"
    return agreements


def rest_size(path: Path) -> float:
    """The model size (rest bounding-box diagonal) `cull` measures errors against."""
    asset = read_asset(path)
    rest = world_matrices(asset, rest_transforms(asset.gltf), node_parents(asset))[0]
    return model_size(asset, rest)


def most_keys(path: Path, indices: list[int]) -> list[int]:
    """Up to MAX_ANIMATIONS of `indices`: those whose samplers hold the most keys, in order."""
    asset = read_asset(path)

    def keys(index: int) -> int:
        samplers = read_samplers(asset, asset.gltf["animations"][index]).values()
        return sum(s.times.size for s in samplers)

    return sorted(sorted(indices, key=keys, reverse=True)[:MAX_ANIMATIONS])


def check_output(source: Path, tmp_path: Path, default_cull) -> None:
    """Cull `source` in the default mode; three.js plays its culled animations as predicted."""
    out, report = default_cull(source)
    culled = [a.index for a in report.animations if a.status == "culled"]
    assert culled, f"{source.name}: no animation was culled"
    assert_three_agrees(
        out, most_keys(out, culled), report.model_size, tmp_path, f"{source.name} culled"
    )


@pytest.mark.parametrize("name", SYNTHETIC)
def test_synthetic_input(name: str, synthetic: Path, tmp_path: Path) -> None:
    """The unprocessed synthetic fixtures: every sampler form, every animation."""
    source = synthetic / name
    count = len(read_asset(source).gltf["animations"])
    size = rest_size(source)
    agreements = assert_three_agrees(source, list(range(count)), size, tmp_path)
    # Both sides static would agree trivially: the fixtures' tracked nodes really move.
    assert max(a.motion for a in agreements) > 100 * TOLERANCE_REL * size


@pytest.mark.parametrize("name", SYNTHETIC)
def test_synthetic_output(name: str, synthetic: Path, tmp_path: Path, default_cull) -> None:
    check_output(synthetic / name, tmp_path, default_cull)


@pytest.mark.parametrize("source", REAL_ASSETS + MOCAP_ASSETS)
def test_shared_output(source: Path, tmp_path: Path, default_cull) -> None:
    check_output(source, tmp_path, default_cull)


def test_three_model_is_needed(synthetic: Path, tmp_path: Path) -> None:
    """The modelled deviation is real: without the model, quantized.glb's BYTE rotation would
    put Q3 beyond the tolerance, and the model brings it back within 1 % of it."""
    source = synthetic / "quantized.glb"
    size = rest_size(source)
    (agreement,) = compare(source, [0], tmp_path)
    assert agreement.deviation > TOLERANCE_REL * size
    assert agreement.model < 0.01 * TOLERANCE_REL * size
