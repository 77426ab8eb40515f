"""Benchmark gltf-framecull against glTF Transform's `resample` and gltfpack.

`make bench` installs the peers (bench/package.json) and runs this script with the venv's
Python. Every tool runs as its own process, one at a time; each output is then measured here:
keys kept, animation bytes, file bytes, wall time, peak memory, and the largest probe error
of the project's metric (gltf_framecull.measure.metrics) against the original, and for
gltf-framecull's default output the "strict" error: every vertex, 8 times per frame interval,
by the independent tests/reference.py. Also: the exact minimum of shared kept frames (dynamic
programming) on clips of up to --dp-max-frames frames, against gltf-framecull's shared-frame
selection. Writes bench/results.md and prints it.

Usage: python bench/run.py [--shared DIR] [--results FILE] [--only TEXT...] [--joints N]
[--frames N] [--dp-max-frames N] [--no-synthetic] [--no-dp] [--no-strict]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import statistics
import struct
import subprocess
import sys
import tempfile
import time
import urllib.parse
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from gltf_framecull import Options, read_asset
from gltf_framecull.anim.pose import world_matrices
from gltf_framecull.anim.sample import channels, frame_grid, read_samplers, sample
from gltf_framecull.anim.stack import LocalTransforms, rest_transforms
from gltf_framecull.gltf.document import Asset
from gltf_framecull.gltf.prune import animation_bytes
from gltf_framecull.gltf.scene import node_parents
from gltf_framecull.measure.metrics import (
    AnimationEvaluator,
    evaluation_times,
    vertex_error,
)
from gltf_framecull.measure.probes import Probes, build_probes, model_size, probe_positions
from gltf_framecull.plan import state as plan_state
from gltf_framecull.plan.planner import plan_animation

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT / "tests"))  # tests/reference.py, the independent measure

import reference  # noqa: E402

NODE_BIN = HERE / "node_modules" / ".bin"
FRAMECULL = Path(sys.executable).parent / "gltf-framecull"
GLTF_TRANSFORM = NODE_BIN / "gltf-transform"
GLTFPACK = NODE_BIN / "gltfpack"
GROUPS = ("real", "mocap", "synthetic")
TARGET_KEYS_SHARE = 0.70  # (a) keys at resample's error, relative to resample's keys
TARGET_DP_EXCESS = 0.10  # (b) shared selection over the DP optimum
TARGET_SECONDS = 10.0  # (d) the large synthetic clip
TARGET_PEAK_MIB = 2048.0  # (d)

FRAMECULL_DEFAULT = "gltf-framecull"
FRAMECULL_KEEP = "gltf-framecull --keep 0.5"
FRAMECULL_AT_PEER = "gltf-framecull --max-error E_rs"
RESAMPLE = "gltf-transform resample"
GLTFPACK_DEFAULT = "gltfpack"
GLTFPACK_NOQ = "gltfpack -noq"
TOOL_ORDER = (
    FRAMECULL_DEFAULT,
    FRAMECULL_KEEP,
    FRAMECULL_AT_PEER,
    RESAMPLE,
    GLTFPACK_DEFAULT,
    GLTFPACK_NOQ,
)

ROWS_TIMES_PROBES = 1 << 19  # times × probe points posed at once by the mapped measure
STRICT_PER_INTERVAL = 8  # the strict error: times per frame interval of the original
STRICT_CLIP_INTERVAL_STEP = 4  # the large synthetic clip: every 4th frame interval only
SYNTHETIC_FIXTURES = {"face.glb": "build_face", "spline_zero.glb": "build_spline_zero"}
"""The fixtures the bench also runs: file name → its builder in fixtures/faces.py."""


def tool_command(tool: str, src: Path, dst: Path, max_error: float | None = None) -> list[str]:
    """The exact command line of one tool (binaries from the venv and bench/node_modules)."""
    commands = {
        FRAMECULL_DEFAULT: [str(FRAMECULL), str(src), str(dst)],
        FRAMECULL_KEEP: [str(FRAMECULL), str(src), str(dst), "--keep", "0.5"],
        FRAMECULL_AT_PEER: [str(FRAMECULL), str(src), str(dst), "--max-error", repr(max_error)],
        RESAMPLE: [str(GLTF_TRANSFORM), "resample", str(src), str(dst)],
        GLTFPACK_DEFAULT: [str(GLTFPACK), "-i", str(src), "-o", str(dst)],
        GLTFPACK_NOQ: [str(GLTFPACK), "-i", str(src), "-o", str(dst), "-noq"],
    }
    return commands[tool]


# --------------------------------------------------------------------------------------------
# the synthetic clip


def _quat_from_vectors(rotvec: np.ndarray) -> np.ndarray:
    """Unit quaternions (x, y, z, w) [..., 4] of rotation vectors [..., 3] (axis · angle)."""
    angle = np.linalg.norm(rotvec, axis=-1, keepdims=True)
    half = 0.5 * angle
    scale = np.where(angle > 1e-12, np.sin(half) / np.maximum(angle, 1e-300), 0.5)
    return np.concatenate([rotvec * scale, np.cos(half)], axis=-1)


def _fixtures() -> Any:
    """The repo's fixture generator module (fixtures/generate.py), for its quaternion helpers."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("generate", ROOT / "fixtures" / "generate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _matrix(translation: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """4×4 matrix T · R of a translation [3] and a quaternion [4]."""
    x, y, z, w = rotation
    m = np.eye(4)
    m[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    m[:3, 3] = translation
    return m


def synthetic_skeleton(joints: int) -> tuple[list[int], np.ndarray, np.ndarray]:
    """A branching skeleton: root, a spine, and side chains of 8 joints hanging off the spine
    every 4 spine joints, alternating left and right. (parents, rest T [J, 3], rest R [J, 4])."""
    spine = max(1, min(joints - 1, round(0.19 * joints)))
    parents = [-1, *range(spine)]
    translation = np.zeros((joints, 3))
    rotation = np.tile([0.0, 0.0, 0.0, 1.0], (joints, 1))
    translation[0] = [0.0, 1.0, 0.0]
    translation[1 : spine + 1] = [0.0, 0.1, 0.0]
    chain = 0
    while len(parents) < joints:
        side = 1.0 if chain % 2 == 0 else -1.0
        anchor = 1 + (4 * (chain // 2) + 3) % spine
        for k in range(min(8, joints - len(parents))):
            index = len(parents)
            parents.append(anchor if k == 0 else index - 1)
            if k == 0:
                translation[index] = [0.08 * side, 0.0, 0.0]
                rotation[index] = _quat_from_vectors(np.array([0.0, 0.0, -side * math.pi / 2]))
            else:
                translation[index] = [0.0, 0.09, 0.0]
        chain += 1
    return parents, translation, rotation


def _tube(start: np.ndarray, end: np.ndarray, radius: float, rings: int, sides: int) -> tuple:
    """Ring vertices [rings · sides, 3] around the segment start → end, and each ring's
    fraction along it [rings · sides]."""
    axis = end - start
    length = float(np.linalg.norm(axis))
    direction = axis / length if length > 0 else np.array([0.0, 1.0, 0.0])
    helper = np.array([1.0, 0.0, 0.0]) if abs(direction[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    u = np.cross(direction, helper)
    u /= np.linalg.norm(u)
    v = np.cross(direction, u)
    fraction = np.repeat(np.linspace(0.0, 1.0, rings), sides)
    angle = np.tile(np.arange(sides) * 2 * math.pi / sides, rings)
    ring = radius * (np.cos(angle)[:, None] * u + np.sin(angle)[:, None] * v)
    return start + fraction[:, None] * axis + ring, fraction


class _GlbWriter:
    """Accessors appended to one binary chunk, each in its own 4-byte-aligned bufferView."""

    def __init__(self) -> None:
        self.data = bytearray()
        self.views: list[dict[str, Any]] = []
        self.accessors: list[dict[str, Any]] = []

    def add(
        self, array: np.ndarray, component_type: int, kind: str, target: int | None = None
    ) -> int:
        self.data += b"\0" * (-len(self.data) % 4)
        payload = np.ascontiguousarray(array).tobytes()
        view: dict[str, Any] = {
            "buffer": 0,
            "byteOffset": len(self.data),
            "byteLength": len(payload),
        }
        if target is not None:
            view["target"] = target
        self.views.append(view)
        self.data += payload
        count = array.shape[0]
        accessor: dict[str, Any] = {
            "bufferView": len(self.views) - 1,
            "componentType": component_type,
            "count": count,
            "type": kind,
        }
        if kind in ("SCALAR", "VEC3") and component_type == 5126:
            flat = array.reshape(count, -1)
            accessor["min"] = [float(x) for x in flat.min(axis=0)]
            accessor["max"] = [float(x) for x in flat.max(axis=0)]
        self.accessors.append(accessor)
        return len(self.accessors) - 1

    def glb(self, doc: dict[str, Any]) -> bytes:
        binary = bytes(self.data) + b"\0" * (-len(self.data) % 4)
        doc["buffers"] = [{"byteLength": len(binary)}]
        doc["bufferViews"], doc["accessors"] = self.views, self.accessors
        text = json.dumps(doc, separators=(",", ":")).encode()
        text += b" " * (-len(text) % 4)
        body = struct.pack("<II", len(text), 0x4E4F534A) + text
        body += struct.pack("<II", len(binary), 0x004E4942) + binary
        return struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body


def write_synthetic(path: Path, joints: int, frames: int, fps: float = 60.0, seed: int = 7) -> str:
    """Write a skinned clip of `joints` joints × `frames` frames at `fps` to `path`: smooth
    rotations (two sinusoids per joint and axis, 2°-8°, 0.1-0.6 Hz) with 0.002° noise, a
    wandering root translation, one shared input accessor. Returns a one-line description."""
    rng = np.random.default_rng(seed)
    parents, rest_t, rest_r = synthetic_skeleton(joints)
    world = np.zeros((joints, 4, 4))
    for j in range(joints):
        local = _matrix(rest_t[j], rest_r[j])
        world[j] = local if parents[j] < 0 else world[parents[j]] @ local
    positions, joint_ids, weights, indices = [], [], [], []
    rings, sides = 4, 8
    for j in range(1, joints):
        p = parents[j]
        ring, fraction = _tube(world[p][:3, 3], world[j][:3, 3], 0.02, rings, sides)
        base = sum(len(x) for x in positions)
        positions.append(ring)
        joint_ids.append(np.column_stack([np.full(len(ring), p), np.full(len(ring), j)]))
        weights.append(np.column_stack([1.0 - fraction, fraction]))
        for r in range(rings - 1):
            for s in range(sides):
                a, b = base + r * sides + s, base + r * sides + (s + 1) % sides
                indices += [a, b, b + sides, a, b + sides, a + sides]
    vertices = np.concatenate(positions).astype(np.float32)
    joints4 = np.zeros((len(vertices), 4), np.uint8 if joints <= 256 else np.uint16)
    joints4[:, :2] = np.concatenate(joint_ids)
    weights4 = np.zeros((len(vertices), 4), np.float32)
    weights4[:, :2] = np.concatenate(weights)
    joints4[weights4 == 0] = 0  # no joint index under a zero weight (glTF-Validator warns)
    inverse_binds = np.stack([np.linalg.inv(m).T for m in world]).astype(np.float32)

    times = np.arange(frames) / fps
    amplitude = np.radians(rng.uniform(2.0, 8.0, (joints, 2, 3)))
    frequency = rng.uniform(0.1, 0.6, (joints, 2, 3))
    phase = rng.uniform(0.0, 2 * math.pi, (joints, 2, 3))
    wave = np.sin(2 * math.pi * frequency[None] * times[:, None, None, None] + phase[None])
    rotvec = (amplitude[None] * wave).sum(axis=2)
    rotvec += np.radians(0.002) * rng.standard_normal(rotvec.shape)
    rotation = _fixtures().quat_mul(rest_r[None], _quat_from_vectors(rotvec))  # [F, J, 4]
    root = np.column_stack(
        [
            0.4 * np.sin(2 * math.pi * 0.03 * times),
            1.0 + 0.03 * np.sin(2 * math.pi * 1.7 * times),
            0.4 * np.cos(2 * math.pi * 0.021 * times) - 0.4,
        ]
    )
    root += 0.00005 * rng.standard_normal(root.shape)

    writer = _GlbWriter()
    position_accessor = writer.add(vertices, 5126, "VEC3", 34962)
    joints_accessor = writer.add(joints4, 5121 if joints <= 256 else 5123, "VEC4", 34962)
    weights_accessor = writer.add(weights4, 5126, "VEC4", 34962)
    wide = len(vertices) > 65535
    index_array = np.array(indices, np.uint32 if wide else np.uint16)
    index_accessor = writer.add(index_array, 5125 if wide else 5123, "SCALAR", 34963)
    ibm_accessor = writer.add(inverse_binds.reshape(joints, 16), 5126, "MAT4")
    input_accessor = writer.add(times.astype(np.float32), 5126, "SCALAR")
    samplers = [
        {
            "input": input_accessor,
            "output": writer.add(rotation[:, j].astype(np.float32), 5126, "VEC4"),
        }
        for j in range(joints)
    ]
    samplers.append(
        {"input": input_accessor, "output": writer.add(root.astype(np.float32), 5126, "VEC3")}
    )
    chans = [{"sampler": j, "target": {"node": j, "path": "rotation"}} for j in range(joints)]
    chans.append({"sampler": joints, "target": {"node": 0, "path": "translation"}})
    nodes: list[dict[str, Any]] = []
    for j in range(joints):
        node: dict[str, Any] = {"name": f"joint_{j:03d}", "translation": rest_t[j].tolist()}
        if np.any(rest_r[j][:3]):
            node["rotation"] = rest_r[j].tolist()
        children = [c for c in range(joints) if parents[c] == j]
        if children:
            node["children"] = children
        nodes.append(node)
    nodes.append({"name": "body", "mesh": 0, "skin": 0})
    doc = {
        "asset": {"version": "2.0", "generator": "gltf_framecull bench/run.py"},
        "scene": 0,
        "scenes": [{"nodes": [0, joints]}],
        "nodes": nodes,
        "meshes": [
            {
                "name": "body",
                "primitives": [
                    {
                        "attributes": {
                            "POSITION": position_accessor,
                            "JOINTS_0": joints_accessor,
                            "WEIGHTS_0": weights_accessor,
                        },
                        "indices": index_accessor,
                    }
                ],
            }
        ],
        "skins": [{"joints": list(range(joints)), "inverseBindMatrices": ibm_accessor}],
        "animations": [{"name": "noisy", "samplers": samplers, "channels": chans}],
    }
    path.write_bytes(writer.glb(doc))
    return (
        f"{joints} joints × {frames} frames at {fps:g} fps ({frames / fps:.1f} s), "
        f"{len(vertices)} skinned vertices, {len(indices) // 3} triangles, "
        f"{len(samplers)} samplers sharing one input accessor"
    )


# --------------------------------------------------------------------------------------------
# running a tool


@dataclass
class Process:
    """One finished tool process: wall time (s), peak resident memory (MiB), exit code."""

    wall: float
    peak_mib: float
    returncode: int
    output: str


# Spawns the tool, waits for it and writes "wall maxrss exitcode" to argv[1]. The launcher is a
# bare interpreter (-I -S, about 8 MiB): a child's peak RSS starts at the high-water mark of
# the process it was spawned from, so spawning from this script (numpy, assets loaded) would
# count this script's memory; the launcher's 8 MiB is below every tool's own peak.
LAUNCHER = """
import os, sys, time
started = time.perf_counter()
pid = os.posix_spawn(sys.argv[2], sys.argv[2:], os.environ)
_, status, usage = os.wait4(pid, 0)
wall = time.perf_counter() - started
with open(sys.argv[1], "w") as out:
    out.write(f"{wall!r} {usage.ru_maxrss} {os.waitstatus_to_exitcode(status)}")
"""


def run_process(argv: list[str]) -> Process:
    """Run `argv` alone and measure it: wall time from spawn to exit, and the peak resident
    set size of that process (wait4's rusage), both taken by a small launcher process."""
    with tempfile.TemporaryDirectory() as temp:
        result = Path(temp) / "result"
        done = subprocess.run(
            [sys.executable, "-I", "-S", "-c", LAUNCHER, str(result), *argv],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            check=False,
        )
        text = done.stdout.decode("utf-8", "replace")
        if not result.exists():
            return Process(0.0, 0.0, done.returncode or 1, text)
        wall, peak_kib, code = result.read_text().split()
    return Process(float(wall), int(peak_kib) / 1024.0, int(code), text)


# --------------------------------------------------------------------------------------------
# what a file holds


def key_count(gltf: dict[str, Any]) -> int:
    """Keys: the input accessor counts summed over every sampler of every animation."""
    accessors = gltf.get("accessors", [])
    return sum(
        accessors[s["input"]]["count"]
        for animation in gltf.get("animations", [])
        for s in animation.get("samplers", [])
    )


def file_bytes(asset: Asset) -> int:
    """The file plus the external buffer files it references."""
    total = asset.path.stat().st_size
    for buffer in asset.gltf.get("buffers", []):
        uri = buffer.get("uri")
        if uri and not uri.startswith("data:"):
            total += (asset.path.parent / urllib.parse.unquote(uri)).stat().st_size
    return total


def measurable(asset: Asset, index: int) -> str:
    """'' when the animation's error can be measured, otherwise why not."""
    animation = asset.gltf["animations"][index]
    reason = plan_state.unprocessable(asset, animation)
    if not reason:
        try:
            read_samplers(asset, animation)
        except Exception as exc:  # any decoding problem makes it unmeasurable
            reason = f"cannot be read ({exc})"
    return reason


@dataclass
class Original:
    """An input and the geometry its error is measured on."""

    group: str
    name: str
    path: Path
    asset: Asset
    parents: np.ndarray
    rest: np.ndarray
    probes: Probes
    size: float
    keys: int
    animation_bytes: int
    file_bytes: int
    measured: list[int]
    skipped: dict[int, str]
    frames: int
    strict_step: int = 1  # the strict error on every strict_step-th frame interval

    @classmethod
    def load(cls, group: str, name: str, path: Path) -> Original:
        asset = read_asset(path)
        parents = node_parents(asset)
        rest = world_matrices(asset, rest_transforms(asset.gltf), parents)[0]
        size = model_size(asset, rest)
        probes = build_probes(asset, rest, size)
        animations = asset.gltf.get("animations", [])
        reasons = {i: measurable(asset, i) for i in range(len(animations))}
        measured = [i for i, r in reasons.items() if not r]
        frames = sum(
            frame_grid([s.times for s in read_samplers(asset, animations[i]).values()]).size
            for i in measured
        )
        return cls(
            group,
            name,
            path,
            asset,
            parents,
            rest,
            probes,
            size,
            key_count(asset.gltf),
            animation_bytes(asset.gltf),
            file_bytes(asset),
            measured,
            {i: r for i, r in reasons.items() if r},
            frames,
        )


# --------------------------------------------------------------------------------------------
# the error of an output against the original


def _positions(original: Original, local: LocalTransforms) -> np.ndarray:
    """Probe positions [T, P, 3] of the original's skeleton and meshes posed by `local`."""
    world = world_matrices(original.asset, local, original.parents)
    return probe_positions(original.probes, world, local.weights)


def _assign(local: LocalTransforms, node: int, path: str, value: np.ndarray) -> None:
    if path == "weights":
        local.weights[node] = value
    else:
        getattr(local, path)[:, node] = value


def _local(rest: LocalTransforms, rows: int) -> LocalTransforms:
    return LocalTransforms(
        np.repeat(rest.translation, rows, axis=0),
        np.repeat(rest.rotation, rows, axis=0),
        np.repeat(rest.scale, rows, axis=0),
    )


def _chunks(times: np.ndarray, probes: Probes) -> Iterable[np.ndarray]:
    step = max(1, ROWS_TIMES_PROBES // max(probes.count, 1))
    for start in range(0, times.size, step):
        yield times[start : start + step]


def _names(items: list[dict[str, Any]]) -> list[str | None]:
    return [item.get("name") or None for item in items]


def _parent_list(nodes: list[dict[str, Any]]) -> list[int]:
    parents = [-1] * len(nodes)
    for index, node in enumerate(nodes):
        for child in node.get("children", []):
            if 0 <= child < len(nodes):
                parents[child] = index
    return parents


def _named_ancestor(nodes: list[dict[str, Any]], parents: list[int], index: int) -> str | None:
    parent = parents[index]
    while parent >= 0 and not nodes[parent].get("name"):
        parent = parents[parent]
    return nodes[parent].get("name") if parent >= 0 else None


def match_nodes(original: dict[str, Any], output: dict[str, Any]) -> dict[int, int]:
    """Original node → output node: by (name, nearest named ancestor's name) in order of
    appearance, then by name alone where unique, then by position in the skins' joint lists,
    then (same node count only) by index for unnamed nodes."""
    o_nodes, p_nodes = original.get("nodes", []), output.get("nodes", [])
    o_parents, p_parents = _parent_list(o_nodes), _parent_list(p_nodes)
    mapping: dict[int, int] = {}
    used: set[int] = set()

    def pair(o: int, p: int) -> None:
        if o not in mapping and p not in used:
            mapping[o] = p
            used.add(p)

    def groups(nodes: list[dict[str, Any]], parents: list[int]) -> dict[tuple, list[int]]:
        found: dict[tuple, list[int]] = {}
        for index, node in enumerate(nodes):
            if node.get("name"):
                key = (node["name"], _named_ancestor(nodes, parents, index))
                found.setdefault(key, []).append(index)
        return found

    p_groups = groups(p_nodes, p_parents)
    for key, members in groups(o_nodes, o_parents).items():
        for o, p in zip(members, p_groups.get(key, []), strict=False):
            pair(o, p)
    o_left = Counter(n.get("name") for i, n in enumerate(o_nodes) if i not in mapping)
    p_left = Counter(n.get("name") for i, n in enumerate(p_nodes) if i not in used)
    p_by_name = {n.get("name"): i for i, n in enumerate(p_nodes) if i not in used}
    for o, node in enumerate(o_nodes):
        name = node.get("name")
        if o not in mapping and name and o_left[name] == 1 and p_left[name] == 1:
            pair(o, p_by_name[name])
    for o_skin, p_skin in zip(original.get("skins", []), output.get("skins", []), strict=False):
        if len(o_skin["joints"]) == len(p_skin["joints"]):
            for o, p in zip(o_skin["joints"], p_skin["joints"], strict=True):
                pair(o, p)
    if len(o_nodes) == len(p_nodes):
        for index, node in enumerate(p_nodes):
            if not node.get("name") and not o_nodes[index].get("name"):
                pair(index, index)
    return mapping


def _target_count(gltf: dict[str, Any], node: dict[str, Any]) -> int:
    """Morph targets of the node's mesh (0 without a mesh)."""
    if "mesh" not in node:
        return 0
    return max(len(p.get("targets", [])) for p in gltf["meshes"][node["mesh"]]["primitives"])


def match_morph_nodes(
    original: dict[str, Any], output: dict[str, Any], nodes: dict[int, int]
) -> dict[int, int]:
    """Output node → original node for the morph weights of meshes the output moved to a
    node of its own (gltfpack moves a quantized mesh to a new unnamed node, with its
    dequantization transform, and leaves the named node empty): an unmatched output node
    whose mesh has n > 0 targets goes to the one original node with a mesh of n targets
    whose matched output node has no mesh, when there is exactly one."""
    o_nodes, p_nodes = original.get("nodes", []), output.get("nodes", [])
    matched = set(nodes.values())
    found = {}
    for p, node in enumerate(p_nodes):
        count = _target_count(output, node)
        if p in matched or count == 0:
            continue
        candidates = [
            o
            for o, o_node in enumerate(o_nodes)
            if _target_count(original, o_node) == count
            and (o not in nodes or "mesh" not in p_nodes[nodes[o]])
        ]
        if len(candidates) == 1:
            found[p] = candidates[0]
    return found


def match_animations(original: dict[str, Any], output: dict[str, Any]) -> dict[int, int]:
    """Original animation → output animation: the k-th of a name to the k-th of that name
    (unnamed ones count as one name)."""
    o_names, p_names = _names(original.get("animations", [])), _names(output.get("animations", []))
    p_by_name: dict[str | None, list[int]] = {}
    for index, name in enumerate(p_names):
        p_by_name.setdefault(name, []).append(index)
    seen: Counter[str | None] = Counter()
    mapping = {}
    for index, name in enumerate(o_names):
        candidates = p_by_name.get(name, [])
        if seen[name] < len(candidates):
            mapping[index] = candidates[seen[name]]
        seen[name] += 1
    return mapping


@dataclass
class Measured:
    """One output file measured against its original."""

    keys: int = 0
    animation_bytes: int = 0
    file_bytes: int = 0
    error: float | None = None  # largest probe distance over the measured animations
    notes: list[str] = field(default_factory=list)
    mapped: float | None = None  # gltf-framecull default: the peers' mapped error, as a check
    strict: float | None = None  # gltf-framecull default: tests/reference.py's vertex error
    strict_seconds: float = 0.0  # the time the strict measure took (s)


def _span(asset: Asset, animation: dict[str, Any]) -> tuple[float, float]:
    times = [s.times for s in read_samplers(asset, animation).values()]
    return float(min(t[0] for t in times)), float(max(t[-1] for t in times))


def library_error(original: Original, output: Asset) -> float:
    """The project's metric as is (same node and animation order): metrics.vertex_error."""
    return max(
        (
            vertex_error(original.asset, output, i, original.probes).maximum
            for i in original.measured
        ),
        default=0.0,
    )


def mapped_error(original: Original, output: Asset, notes: list[str]) -> float | None:
    """The animation error of a file whose nodes and animations may be renumbered: the
    original's skeleton and meshes, posed by the output's local transforms of the nodes with
    the same names (output rest values, overridden by the output's animation channels),
    against the original's own animation, at the original's frames and midpoints."""
    o_gltf, p_gltf = original.asset.gltf, output.gltf
    nodes = match_nodes(o_gltf, p_gltf)
    back = {p: o for o, p in nodes.items()}
    morph_back = match_morph_nodes(o_gltf, p_gltf, nodes)
    animations = match_animations(o_gltf, p_gltf)
    base = rest_transforms(o_gltf)
    p_rest = rest_transforms(p_gltf)
    for o, p in nodes.items():
        base.translation[0, o] = p_rest.translation[0, p]
        base.rotation[0, o] = p_rest.rotation[0, p]
        base.scale[0, o] = p_rest.scale[0, p]
    o_rest = rest_transforms(o_gltf)
    worst, lost, unmatched, durations = 0.0, [], set(), []
    for index in original.measured:
        o_animation = o_gltf["animations"][index]
        o_chans = channels(o_animation)
        unmatched |= {c.node for c in o_chans if c.node not in nodes}
        if index not in animations:
            lost.append(o_animation.get("name") or f"#{index}")
            continue
        p_animation = p_gltf["animations"][animations[index]]
        p_chans = [
            c
            for c in channels(p_animation)
            if c.node in back or (c.path == "weights" and c.node in morph_back)
        ]
        p_samplers = read_samplers(output, p_animation)
        o_samplers = read_samplers(original.asset, o_animation)
        o_span, p_span = _span(original.asset, o_animation), _span(output, p_animation)
        if max(abs(o_span[0] - p_span[0]), abs(o_span[1] - p_span[1])) > 1e-4:
            durations.append(
                f"{o_span[0]:.4g}-{o_span[1]:.4g} s → {p_span[0]:.4g}-{p_span[1]:.4g} s"
            )
        for t in _chunks(evaluation_times(original.asset, index), original.probes):
            reference, posed = _local(o_rest, t.size), _local(base, t.size)
            for c in o_chans:
                value = sample(o_samplers[c.sampler], t)
                _assign(reference, c.node, c.path, value)
                if c.node not in nodes:  # a node the output lost keeps the original's values
                    _assign(posed, c.node, c.path, value)
            for c in p_chans:
                o = back[c.node] if c.node in back else morph_back[c.node]
                _assign(posed, o, c.path, sample(p_samplers[c.sampler], t))
            a = _positions(original, reference)
            b = _positions(original, posed)
            worst = max(worst, float(np.linalg.norm(a - b, axis=-1).max(initial=0.0)))
    if lost:
        notes.append(f"{len(lost)} animation(s) missing: {', '.join(lost[:3])}")
    if unmatched:
        notes.append(f"{len(unmatched)} animated node(s) not found (error incomplete)")
    if durations:
        shown = "; ".join(sorted(set(durations))[:2])
        notes.append(f"{len(durations)} clip span(s) changed, e.g. {shown}")
    return None if lost or unmatched else worst


def strict_error(original: Original, path: Path, notes: list[str]) -> float | None:
    """The error of a same-layout output re-measured by independent code: tests/reference.py's
    `vertex_error` (its own decoding, sampling, forward kinematics, morphing and skinning), on
    every vertex of every mesh node, at STRICT_PER_INTERVAL evenly spaced times per frame
    interval of the original (of every original.strict_step-th interval), the largest over
    the measured animations, in scene units. None, with a note, if the reference cannot."""
    try:
        return max(
            (
                reference.vertex_error(
                    original.path,
                    path,
                    index,
                    per_interval=STRICT_PER_INTERVAL,
                    interval_step=original.strict_step,
                )
                for index in original.measured
            ),
            default=0.0,
        )
    except Exception as exc:  # an input the reference does not read is a result too
        notes.append(f"strict n/a: {type(exc).__name__}: {exc}"[:120])
        return None


def measure(
    original: Original, path: Path, same_layout: bool, check: bool = False, strict: bool = False
) -> Measured:
    """Keys, bytes and error of one output. same_layout: gltf-framecull's output (same nodes
    and animations), measured with metrics.vertex_error; otherwise with `mapped_error`.
    check: also measure a same-layout output with `mapped_error`; strict: with
    `strict_error` (timed)."""
    output = read_asset(path)
    result = Measured(key_count(output.gltf), animation_bytes(output.gltf), file_bytes(output))
    if same_layout:
        result.error = library_error(original, output)
        if check:
            result.mapped = mapped_error(original, output, [])
        if strict:
            started = time.perf_counter()
            result.strict = strict_error(original, path, result.notes)
            result.strict_seconds = time.perf_counter() - started
    else:
        result.error = mapped_error(original, output, result.notes)
    return result


# --------------------------------------------------------------------------------------------
# the exact optimum of shared kept frames


@dataclass
class Optimality:
    """One animation: frames, the shared selection's kept frames, the exact minimum."""

    file: str
    animation: str
    frames: int
    selection: int
    optimum: int
    seconds: float


def shared_plan(original: Original, index: int) -> tuple[int, AnimationEvaluator, float]:
    """gltf-framecull's shared-frame selection for one animation in the default bound, as
    `plan.planner.plan_animation` makes it (before the written file is re-measured and frames
    restored): (kept frames, the evaluator it used, the bound it selected against)."""
    mode = Options.make(keys="shared")
    bound = mode.bound(original.size)
    geometry = plan_state.Geometry(original.parents, original.rest, original.probes, None)
    plan = plan_animation(original.asset, index, mode, geometry, bound)
    evaluator = AnimationEvaluator(
        original.asset,
        index,
        original.parents,
        original.probes,
        plan.samplers,
        plan.frames,
        plan.dense,
    )
    return int(plan.kept.sum()), evaluator, bound * plan_state.SELECTION_MARGIN


def _sampled_error(
    evaluator: AnimationEvaluator, before: np.ndarray, after: np.ndarray, samples: int
) -> np.ndarray:
    """A lower bound of interval_error(before, after): the error at `samples` evaluation rows
    spread over each span's interior rows (the middle one when samples = 1)."""
    if before.size == 0:
        return np.zeros(0)
    parts = evaluator.parts
    interior = parts * (after - before) - 1
    k = np.arange(samples)
    if samples == 1:
        offset = ((interior - 1) // 2)[:, None]
    else:
        offset = (k[None, :] * (interior[:, None] - 1)) // (samples - 1)
    rows = (parts * before + 1)[:, None] + offset
    pairs = np.repeat(np.arange(before.size), offset.shape[1])
    rows = rows.ravel()
    distance = np.empty(rows.size)
    for part in evaluator.slices(rows.size):
        values = evaluator.reconstruct(rows[part], before[pairs[part]], after[pairs[part]])
        distance[part] = evaluator.error_at(rows[part], values)
    return distance.reshape(before.size, -1).max(axis=1)


def optimum(evaluator: AnimationEvaluator, bound: float) -> int:
    """The fewest kept frames (first and last included) such that every span between kept
    neighbours has interval_error ≤ bound: the shortest path from the first to the last
    frame, an edge i → j when removing all frames strictly between them stays within the
    bound (i → i + 1 always, as keeping every frame is always allowed). Pairs are first
    ruled out by the error at a few of their rows (a lower bound, so nothing feasible is
    lost); the rest are decided by interval_error itself."""
    frames = evaluator.frames.size
    if frames < 3:
        return frames
    before, after = np.triu_indices(frames, k=2)
    alive = np.arange(before.size)
    for samples in (1, 4, 16):
        error = _sampled_error(evaluator, before[alive], after[alive], samples)
        alive = alive[error <= bound]
    feasible = np.zeros(before.size, dtype=bool)
    lengths = evaluator.parts * (after[alive] - before[alive]) - 1
    batch = np.cumsum(lengths) // (1 << 21)
    for group in np.unique(batch):
        chosen = alive[batch == group]
        feasible[chosen] = evaluator.interval_error(before[chosen], after[chosen]) <= bound
    best = np.full(frames, np.inf)
    best[0] = 0.0
    sources = [[] for _ in range(frames)]
    for i, j in zip(before[feasible], after[feasible], strict=True):
        sources[j].append(i)
    for j in range(1, frames):
        best[j] = min(best[[j - 1, *sources[j]]]) + 1.0
    return int(best[-1]) + 1


def optimality(original: Original, max_frames: int) -> list[Optimality]:
    """Selection against the optimum for every measured animation of 3..max_frames frames."""
    found = []
    for index in original.measured:
        animation = original.asset.gltf["animations"][index]
        frames = frame_grid([s.times for s in read_samplers(original.asset, animation).values()])
        if not 3 <= frames.size <= max_frames:
            continue
        started = time.perf_counter()
        kept, evaluator, bound = shared_plan(original, index)
        best = optimum(evaluator, bound)
        found.append(
            Optimality(
                original.name,
                animation.get("name") or f"#{index}",
                frames.size,
                kept,
                best,
                time.perf_counter() - started,
            )
        )
    return found


# --------------------------------------------------------------------------------------------
# the run


@dataclass
class Row:
    """One tool on one input."""

    group: str
    input: str
    tool: str
    original: Original
    process: Process | None = None
    measured: Measured | None = None
    failure: str = ""
    max_error: float | None = None  # the --max-error given (FRAMECULL_AT_PEER)

    @property
    def error(self) -> float | None:
        return None if self.measured is None else self.measured.error


def discover(shared: Path) -> list[tuple[str, Path]]:
    """(group, path) of every .glb/.gltf under shared/real (recursively) and shared/mocap."""
    found = []
    for group in ("real", "mocap"):
        folder = shared / group
        if folder.is_dir():
            paths = [p for p in folder.rglob("*") if p.suffix.lower() in (".glb", ".gltf")]
            found += [(group, p) for p in sorted(paths)]
    return found


def run_tool(
    original: Original,
    tool: str,
    out_dir: Path,
    max_error: float | None = None,
    strict: bool = True,
) -> Row:
    """Run one tool on one input (always writing .glb) and measure its output (strict: also
    gltf-framecull's default output by `strict_error`)."""
    row = Row(original.group, original.name, tool, original, max_error=max_error)
    safe = "".join(c if c.isalnum() else "_" for c in f"{original.name}-{tool}")
    dst = out_dir / f"{safe}.glb"
    row.process = run_process(tool_command(tool, original.path, dst, max_error))
    if row.process.returncode != 0 or not dst.exists():
        lines = row.process.output.strip().splitlines() or [""]
        row.failure = f"exit {row.process.returncode}: {lines[-1][:120]}"
        return row
    try:
        same = tool.startswith("gltf-framecull")
        default = tool == FRAMECULL_DEFAULT
        row.measured = measure(original, dst, same, check=default, strict=strict and default)
    except Exception as exc:  # a peer output we cannot read is a result too
        row.failure = f"output not measurable: {type(exc).__name__}: {exc}"[:160]
    return row


def bench_input(original: Original, out_dir: Path, log: Any, strict: bool = True) -> list[Row]:
    """Every tool on one input; gltf-framecull also at resample's measured error."""
    rows = []
    for tool in (FRAMECULL_DEFAULT, FRAMECULL_KEEP, RESAMPLE, GLTFPACK_DEFAULT, GLTFPACK_NOQ):
        rows.append(run_tool(original, tool, out_dir, strict=strict))
        log(rows[-1])
    resample = rows[2]
    if resample.error is not None:
        rows.append(run_tool(original, FRAMECULL_AT_PEER, out_dir, resample.error))
        log(rows[-1])
    return rows


def _fmt_error(value: float | None, size: float) -> str:
    if value is None:
        return "n/a"
    return f"{value:.3g} ({100 * value / size:.3g}%)"


def _pct(part: float, whole: float) -> str:
    return f"{100.0 * part / whole:.1f}%" if whole else "-"


def log_row(row: Row) -> None:
    """One progress line on stderr."""
    timing = f"{row.process.wall:6.2f} s {row.process.peak_mib:7.1f} MiB" if row.process else ""
    what = row.failure or (
        f"keys {row.measured.keys} error {_fmt_error(row.error, row.original.size)}"
        if row.measured
        else ""
    )
    if row.measured and row.measured.strict_seconds:
        what += (
            f" strict {_fmt_error(row.measured.strict, row.original.size)}"
            f" ({row.measured.strict_seconds:.1f} s)"
        )
    print(f"  {row.tool:<34} {timing}  {what}", file=sys.stderr, flush=True)


def input_table(rows: list[Row]) -> list[str]:
    """The markdown table of one input group."""
    lines = [
        "| input | tool | keys | keys % | anim bytes % | file bytes % | max error (% of size) "
        "| strict error (% of size) | wall s | peak MiB | notes |",
        "|---|---|--:|--:|--:|--:|--:|--:|--:|--:|---|",
    ]
    previous = None
    for row in rows:
        o = row.original
        if o.name != previous:
            lines.append(
                f"| **{o.name}** | original: {len(o.asset.gltf.get('animations', []))} anim., "
                f"{o.frames} frames, size {o.size:.4g} | {o.keys} | 100% | "
                f"{o.animation_bytes:,} B | {o.file_bytes:,} B | | | | | "
                + "; ".join(f"#{i} not measured: {r[:60]}" for i, r in o.skipped.items())
                + " |"
            )
            previous = o.name
        tool = row.tool if row.max_error is None else f"{row.tool} = {row.max_error:.3g}"
        timing = f"{row.process.wall:.2f} | {row.process.peak_mib:.0f}" if row.process else "|"
        if row.measured is None:
            lines.append(f"| | {tool} | | | | | failed | | {timing} | {row.failure} |")
            continue
        m = row.measured
        strict, notes = "", list(m.notes)
        if m.strict_seconds:
            strict = _fmt_error(m.strict, o.size) + _strict_mark(o)
            notes.append(f"strict measure {m.strict_seconds:.1f} s")
        lines.append(
            f"| | {tool} | {m.keys} | {_pct(m.keys, o.keys)} | "
            f"{_pct(m.animation_bytes, o.animation_bytes)} | {_pct(m.file_bytes, o.file_bytes)} | "
            f"{_fmt_error(m.error, o.size)} | {strict} | {timing} | {'; '.join(notes)} |"
        )
    return lines


def summary_table(rows: list[Row]) -> list[str]:
    """Per tool over the rows of one group: totals, worst error, median wall time."""
    lines = [
        "| tool | files | keys kept (% of original) | anim bytes % | file bytes % "
        "| worst error, % of size (file) | worst error, scene units (file) "
        "| worst strict error, % of size (file) | median wall s | max peak MiB "
        "| failed or error n/a |",
        "|---|--:|--:|--:|--:|--:|--:|--:|--:|--:|---|",
    ]
    for tool in TOOL_ORDER:
        mine = [r for r in rows if r.tool == tool]
        if not mine:
            continue
        done = [r for r in mine if r.measured is not None]
        keys = sum(r.measured.keys for r in done)
        keys_before = sum(r.original.keys for r in done)
        anim = sum(r.measured.animation_bytes for r in done)
        anim_before = sum(r.original.animation_bytes for r in done)
        size = sum(r.measured.file_bytes for r in done)
        size_before = sum(r.original.file_bytes for r in done)
        errors = [r for r in done if r.error is not None]
        worst_rel, worst_abs = "n/a", "n/a"
        if errors:
            r = max(errors, key=lambda r: r.error / r.original.size)
            worst_rel = f"{100 * r.error / r.original.size:.3g}% ({r.input})"
            r = max(errors, key=lambda r: r.error)
            worst_abs = f"{r.error:.3g} ({r.input})"
        walls = [r.process.wall for r in mine if r.process and not r.failure]
        wall = f"{statistics.median(walls):.2f}" if walls else "-"
        peak = max((r.process.peak_mib for r in mine if r.process), default=0.0)
        missing = [r.input for r in mine if r.measured is None]
        missing += [f"{r.input} (error n/a)" for r in done if r.error is None]
        missing += [
            f"{r.input} (strict n/a)"
            for r in done
            if r.measured.strict_seconds and r.measured.strict is None
        ]
        lines.append(
            f"| {tool} | {len(mine)} | {keys:,} / {keys_before:,} ({_pct(keys, keys_before)}) "
            f"| {_pct(anim, anim_before)} | {_pct(size, size_before)} | {worst_rel} "
            f"| {worst_abs} | {worst_strict(done)} | {wall} | {peak:.0f} "
            f"| {', '.join(missing) or '-'} |"
        )
    return lines


def _strict_mark(original: Original) -> str:
    """The footnote mark of a strict error measured on a subsample of the intervals."""
    return " ¹" if original.strict_step > 1 else ""


def worst_strict(rows: list[Row]) -> str:
    """The largest strict error over `rows` as % of its file's model size, and the file
    ('-' when none was measured)."""
    strict = [r for r in rows if r.measured and r.measured.strict is not None]
    if not strict:
        return "-"
    r = max(strict, key=lambda r: r.measured.strict / r.original.size)
    return f"{100 * r.measured.strict / r.original.size:.3g}%{_strict_mark(r.original)} ({r.input})"


# --------------------------------------------------------------------------------------------
# targets and the report


@dataclass
class Verdict:
    """One of the issue's targets: PASS/FAIL (None: not evaluated), a summary, a table."""

    name: str
    passed: bool | None
    detail: str
    table: list[str] = field(default_factory=list)

    @property
    def label(self) -> str:
        return {True: "PASS", False: "FAIL", None: "NOT EVALUATED"}[self.passed]


def _by(rows: list[Row], tool: str) -> dict[str, Row]:
    return {r.input: r for r in rows if r.tool == tool}


def target_keys(rows: list[Row]) -> Verdict:
    """(a) at resample's measured error on the same file, ≤ 70% of resample's keys."""
    resample, ours = _by(rows, RESAMPLE), _by(rows, FRAMECULL_AT_PEER)
    table = [
        "| input | E_rs: resample's max error (% of size) | resample keys "
        "| gltf-framecull --max-error E_rs keys | share | its measured error | ≤ 70% |",
        "|---|--:|--:|--:|--:|--:|---|",
    ]
    shares, total_rs, total_ours = [], 0, 0
    for name, rs in resample.items():
        row = ours.get(name)
        if rs.measured is None or rs.error is None or row is None or row.measured is None:
            table.append(f"| {name} | n/a | | | | | not evaluated |")
            continue
        share = row.measured.keys / rs.measured.keys if rs.measured.keys else math.inf
        shares.append(share)
        total_rs += rs.measured.keys
        total_ours += row.measured.keys
        table.append(
            f"| {name} | {_fmt_error(rs.error, rs.original.size)} | {rs.measured.keys} "
            f"| {row.measured.keys} | {100 * share:.1f}% | "
            f"{_fmt_error(row.error, row.original.size)} | "
            f"{'yes' if share <= TARGET_KEYS_SHARE else 'no'} |"
        )
    if not shares:
        return Verdict("(a) keys at resample's error ≤ 70% of resample's", None, "no data", table)
    met = sum(s <= TARGET_KEYS_SHARE for s in shares)
    lossless = sum(r.error == 0.0 for r in resample.values())
    detail = (
        f"{met} of {len(shares)} files at ≤ 70% (every file must be); all files together "
        f"{total_ours:,} / {total_rs:,} keys = {100 * total_ours / total_rs:.1f}%; "
        f"best file {100 * min(shares):.1f}%, worst {100 * max(shares):.1f}%; on {lossless} "
        "file(s) resample's error is 0, so both must be lossless there"
    )
    return Verdict(
        "(a) keys at resample's error ≤ 70% of resample's", met == len(shares), detail, table
    )


def target_optimum(found: list[Optimality]) -> Verdict:
    """(b) the shared-frame selection within 10% of the exact optimum."""
    name = "(b) shared-frame selection within 10% of the DP optimum"
    if not found:
        return Verdict(name, None, "no clip of 3..max frames")
    selection, best = sum(f.selection for f in found), sum(f.optimum for f in found)
    excess = selection / best - 1.0
    worst = max(found, key=lambda f: f.selection / f.optimum)
    over = sum(f.selection > (1 + TARGET_DP_EXCESS) * f.optimum for f in found)
    detail = (
        f"{len(found)} animations: {selection:,} kept frames vs optimum {best:,} "
        f"(+{100 * excess:.2f}%); {over} animation(s) individually above +10%, worst "
        f"{worst.file} / {worst.animation}: {worst.selection} vs {worst.optimum} "
        f"(+{100 * (worst.selection / worst.optimum - 1):.1f}%)"
    )
    return Verdict(name, excess <= TARGET_DP_EXCESS, detail)


def target_time(rows: list[Row]) -> Verdict:
    """(c) whole-process time per real fixture no slower than resample."""
    name = "(c) time per real fixture ≤ gltf-transform resample's"
    ours, resample = _by(rows, FRAMECULL_DEFAULT), _by(rows, RESAMPLE)
    table = [
        "| real input | gltf-framecull s | gltf-transform resample s | ratio |",
        "|---|--:|--:|--:|",
    ]
    ratios = []
    for input_name, row in ours.items():
        rs = resample.get(input_name)
        if row.group != "real" or row.process is None or rs is None or rs.process is None:
            continue
        ratio = row.process.wall / rs.process.wall
        ratios.append((ratio, input_name))
        table.append(
            f"| {input_name} | {row.process.wall:.2f} | {rs.process.wall:.2f} | {ratio:.2f}× |"
        )
    if not ratios:
        return Verdict(name, None, "no real fixture", table)
    slower = [n for r, n in ratios if r > 1.0]
    worst = max(ratios)
    detail = (
        f"{len(ratios) - len(slower)} of {len(ratios)} real files no slower; worst "
        f"{worst[1]} at {worst[0]:.2f}× resample's time"
    )
    return Verdict(name, not slower, detail, table)


def target_large(rows: list[Row], clip: str) -> Verdict:
    """(d) the large synthetic clip (the input named `clip`) in under 10 s and 2 GB peak
    memory."""
    name = "(d) the synthetic clip in < 10 s and < 2 GB peak memory"
    found = [r for r in rows if r.input == clip and r.tool == FRAMECULL_DEFAULT]
    if not found or found[0].process is None:
        return Verdict(name, None, "synthetic clip not run")
    p = found[0].process
    ok = found[0].measured is not None and p.wall < TARGET_SECONDS and p.peak_mib < TARGET_PEAK_MIB
    detail = f"gltf-framecull (default): {p.wall:.2f} s, peak {p.peak_mib:.0f} MiB" + (
        f", {found[0].failure}" if found[0].failure else ""
    )
    return Verdict(name, ok, detail)


def _package_version(name: str) -> str:
    manifest = HERE / "node_modules" / name / "package.json"
    try:
        return json.loads(manifest.read_text())["version"]
    except (OSError, ValueError, KeyError):
        return "not installed"


def machine() -> list[str]:
    """Lines describing the machine and the tool versions."""
    memory = "unknown"
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                memory = f"{int(line.split()[1]) / 1024**2:.1f} GiB"
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    node = subprocess.run(["node", "--version"], capture_output=True, text=True, check=False)
    return [
        f"- machine: `{platform.machine()}`, {cpu}, {os.cpu_count()} cores (nproc), "
        f"{memory} memory; {platform.platform()}",
        f"- date: {datetime.now(UTC):%Y-%m-%d %H:%M} UTC",
        f"- gltf-framecull {metadata.version('gltf-framecull')} (Python "
        f"{platform.python_version()}, numpy {np.__version__})",
        f"- @gltf-transform/cli {_package_version('@gltf-transform/cli')}, gltfpack "
        f"{_package_version('gltfpack')} (npm package, WebAssembly build), node "
        f"{node.stdout.strip() or 'unknown'}",
    ]


METHOD = """\
Every tool runs as its own process, one after another, on the same input, writing a `.glb`
(also for `.gltf` inputs, so that no tool is charged for base64 data URIs or credited for
external files). Before the measured runs each tool ran once on the smallest input (not
counted), so that no tool pays for a cold disk cache. The commands, with the binaries of
`.venv/bin` and `bench/node_modules/.bin`:

- `gltf-framecull IN OUT` (default: `--max-error-rel 0.001`), `gltf-framecull IN OUT --keep 0.5`
- `gltf-framecull IN OUT --max-error E_rs`, where E_rs is the max vertex error measured below
  on gltf-transform resample's output of the same file (target a)
- `gltf-transform resample IN OUT` (default tolerance), `gltfpack -i IN -o OUT`,
  `gltfpack -i IN -o OUT -noq`

Measured per output: **keys** = the input-accessor counts summed over every sampler of every
animation; **anim bytes** = the bytes of the accessors used as sampler input or output, each
counted once (count × element size, plus sparse indices and values); **file bytes** = the file
plus any external buffer file; **wall s** = wall time of the whole process, from spawn to
exit; **peak MiB** = its peak resident set size (`wait4` rusage), both taken by a bare Python
launcher, so that the benchmark's own memory is not counted in the child's; **max error** =
the largest distance of a probe point (skinned vertices, rigid vertices under animated
nodes, virtual points around bare animated nodes; `gltf_framecull.measure.probes`) between the
original and the output, at every frame time of the original and every midpoint between
frames, over all animations, in scene units and as % of the model size (the rest
bounding-box diagonal); **strict error** (gltf-framecull's default output only) = the same
error re-measured by independent code, `tests/reference.py`'s `vertex_error` (its own GLB
and accessor decoding, scipy's Slerp, the spec's Hermite formula, its own forward kinematics,
morphing and skinning; no gltf_framecull code), on **every vertex** of every mesh node, at 8
evenly spaced times in every frame interval of the original (¹: in every 4th interval only),
the largest over the animations, as % of the model size: the number the README quotes.

- gltf-framecull's outputs keep node and animation order and are measured with the library's
  own `metrics.vertex_error`.
- The peers may renumber or drop nodes, move meshes, quantize, and resample (gltfpack: 30 Hz,
  clip ends rounded up to the 30 Hz grid). Their outputs are mapped back: animations by name
  (k-th of a name to k-th of that name), nodes by name and nearest named ancestor (then by
  name alone, by position in the skins' joint lists, and by index when the node count is
  unchanged); the morph weights of a mesh the output moved to a new unnamed node (gltfpack
  does, for quantized meshes) go to the one original node whose mesh has as many targets.
  The **original's** skeleton, meshes, weights and inverse bind matrices are then
  posed by the output's local transforms of those nodes (the output's rest values,
  overridden by the output's animation channels, sampled with `animation.sample`) and
  compared with the original's own animation, on the original's probe points, at the
  original's frame times and midpoints. This is the animation error only: the geometry error
  of gltfpack's vertex quantization is **not** included. The same mapped measurement applied
  to gltf-framecull's default output is compared with `vertex_error` below as a check of the
  mapping.
- "clip span changed" notes: the output's first/last key time differs from the original's
  by more than 0.1 ms (the error is still measured over the original's span).
- STEP samplers jump at their key times, and the error is measured exactly at the original's
  key times: an output whose STEP key times are a float rounding later (gltfpack writes its
  30 Hz times k/30 as float32) shows the previous step there, and that counts as a full-step
  error, although in playback it lasts only that rounding. This is what gltfpack's error on
  gltf_simple_skin_step.gltf is.
- Target (b) needs the library's internals (`plan.planner.plan_animation`,
  `plan.state.Geometry`); if they change, the DP section reports the exception instead of numbers.
"""


def optimality_lines(found: list[Optimality], max_frames: int) -> list[str]:
    """The DP section: per file, then every animation."""
    lines = [
        f"Every measured animation of 3 to {max_frames} frames. The selection is gltf-framecull's"
        " shared-frame selection in the default bound (`plan.planner.plan_animation` with keys="
        '"shared": `select_within_bound` against bound × SELECTION_MARGIN = 0.001 × size × '
        f"{plan_state.SELECTION_MARGIN}), counted as the frames it keeps, before the written "
        "file is "
        "re-measured (the re-measurement may restore frames that float32 storage pushes over "
        "the bound) and not `frames_after`, which counts every distinct written key time, "
        "including the own keys of samplers written losslessly. The optimum is the shortest "
        "path over frame pairs (i, j), feasible when `AnimationEvaluator.interval_error(i, j)` "
        "≤ the same bound × margin, with the same evaluator (same dense samplers).",
        "",
        "| input | animations | frames | selection | optimum | selection / optimum | DP s |",
        "|---|--:|--:|--:|--:|--:|--:|",
    ]
    files: dict[str, list[Optimality]] = {}
    for f in found:
        files.setdefault(f.file, []).append(f)
    for name, group in files.items():
        sel, best = sum(f.selection for f in group), sum(f.optimum for f in group)
        lines.append(
            f"| {name} | {len(group)} | {sum(f.frames for f in group)} | {sel} | {best} "
            f"| {100 * sel / best:.1f}% | {sum(f.seconds for f in group):.1f} |"
        )
    if found:
        sel, best = sum(f.selection for f in found), sum(f.optimum for f in found)
        lines.append(
            f"| **all** | {len(found)} | {sum(f.frames for f in found)} | {sel} | {best} "
            f"| {100 * sel / best:.1f}% | {sum(f.seconds for f in found):.1f} |"
        )
    lines += ["", "<details><summary>every animation</summary>", ""]
    lines += ["| input | animation | frames | selection | optimum |", "|---|---|--:|--:|--:|"]
    lines += [
        f"| {f.file} | {f.animation} | {f.frames} | {f.selection} | {f.optimum} |" for f in found
    ]
    lines += ["", "</details>"]
    return lines


def mapping_check(rows: list[Row]) -> str:
    """How far the peers' mapped measurement is from vertex_error on gltf-framecull's output."""
    pairs = [
        (abs(r.measured.mapped - r.measured.error), r)
        for r in rows
        if r.tool == FRAMECULL_DEFAULT and r.measured and r.measured.mapped is not None
    ]
    if not pairs:
        return "Mapping check: not run."
    worst, row = max(pairs, key=lambda p: p[0] / p[1].original.size)
    return (
        f"Mapping check: on gltf-framecull's default output of {len(pairs)} files, the mapped "
        f"measurement differs from `metrics.vertex_error` by at most {worst:.3g} scene units "
        f"({100 * worst / row.original.size:.2g}% of the size of {row.input})."
    )


def strict_check(rows: list[Row]) -> str:
    """The strict error of gltf-framecull's default output against its bound and against the
    error the bench's own measure found, and what the strict measure cost."""
    done = [
        r
        for r in rows
        if r.tool == FRAMECULL_DEFAULT and r.measured and r.measured.strict is not None
    ]
    if not done:
        return "Strict check: not run."
    bound = Options.make()
    over = [r.input for r in done if r.measured.strict > bound.bound(r.original.size)]
    ratios = [
        (r.measured.strict / r.measured.error, r.input)
        for r in done
        if r.measured.error and r.measured.strict
    ]
    seconds = sorted((r.measured.strict_seconds, r.input) for r in done)
    subsampled = [r.input for r in done if r.original.strict_step > 1]
    text = (
        f"Strict check: gltf-framecull's default output of {len(done)} files re-measured by "
        f"`tests/reference.py`'s `vertex_error` (every vertex, {STRICT_PER_INTERVAL} times per "
        f"frame interval); {len(done) - len(over)} within the bound (0.1% of the size)"
        + (f", over it: {', '.join(over)}" if over else "")
        + "."
    )
    if ratios:
        high, low = max(ratios), min(ratios)
        text += (
            f" Strict / the max error above: from {low[0]:.3f} ({low[1]}) to {high[0]:.3f} "
            f"({high[1]})."
        )
    text += (
        f" The strict measure took {sum(s for s, _ in seconds):.1f} s in all, the longest "
        f"{seconds[-1][0]:.1f} s ({seconds[-1][1]})."
    )
    if subsampled:
        text += (
            f" ¹ {', '.join(subsampled)}: every {STRICT_CLIP_INTERVAL_STEP}th frame interval "
            "only (8 times in each, and the last frame)."
        )
    return text


def report(
    rows: list[Row],
    found: list[Optimality],
    verdicts: list[Verdict],
    notes: list[str],
    args: argparse.Namespace,
    seconds: float,
) -> str:
    """The whole of results.md."""
    lines = [
        "# Benchmark: gltf-framecull vs gltf-transform resample vs gltfpack",
        "",
        f"Written by `make bench` (`bench/run.py`); this run took {seconds:.0f} s. Every "
        "measurement below comes from that run.",
        "",
        *machine(),
        "",
        *[f"- {n}" for n in notes],
        "",
        "## Targets",
        "",
        *[f"- **{v.label}** {v.name}: {v.detail}" for v in verdicts],
        "",
        "## Summary",
        "",
        "Totals over the files of each group (keys, bytes: sums; % of the same files' sums "
        "before). E_rs: per file, gltf-transform resample's measured max error on that file.",
    ]
    for group in GROUPS:
        mine = [r for r in rows if r.group == group]
        if mine:
            lines += ["", f"### {group}", "", *summary_table(mine)]
    lines += ["", mapping_check(rows), "", strict_check(rows), "", "## Method", "", METHOD.rstrip()]
    for group in GROUPS:
        mine = [r for r in rows if r.group == group]
        if mine:
            lines += ["", f"## Per input: {group}", "", *input_table(mine)]
    for verdict in verdicts:
        if verdict.table:
            lines += ["", f"## Target {verdict.name}", "", *verdict.table]
    if not args.no_dp:
        lines += ["", "## Shared-frame selection vs the exact optimum", ""]
        lines += optimality_lines(found, args.dp_max_frames)
    return "\n".join(lines) + "\n"


def _wanted(args: argparse.Namespace, name: str) -> bool:
    """Whether --only selects the input named `name` (every input without --only)."""
    return not args.only or any(part in name for part in args.only)


def synthetic_inputs(work: Path, args: argparse.Namespace, notes: list[str]) -> list[Path]:
    """The synthetic inputs --only selects, written into `work`: the large clip
    (`write_synthetic`) and the fixtures of SYNTHETIC_FIXTURES (fixtures/generate.py)."""
    if args.no_synthetic:
        return []
    paths = []
    clip = work / f"synthetic_{args.joints}x{args.frames}.glb"
    if _wanted(args, clip.name):
        described = write_synthetic(clip, args.joints, args.frames)
        notes.append(f"synthetic clip ({clip.name}, written by run.py): {described}")
        paths.append(clip)
    fixtures = _fixtures()
    for name, builder in SYNTHETIC_FIXTURES.items():
        if _wanted(args, name):
            (work / name).write_bytes(getattr(fixtures.faces, builder)()[name])
            paths.append(work / name)
    if any(p.name in SYNTHETIC_FIXTURES for p in paths):
        faces = fixtures.faces
        notes.append(
            "synthetic fixtures (fixtures/faces.py, written by run.py): face.glb, a head of "
            f"{faces.FACE_VERTEX_COUNT:,} vertices with {len(faces.FACE_TARGET_NAMES)} morph "
            f"targets (the ARKit blendshapes), skinned to {len(faces.FACE_JOINTS)} joints, "
            f"{faces.FACE_TIMES.size} LINEAR keys at {faces.FACE_FPS:g} fps of every weight "
            "and of the head's rotation; spline_zero.glb, a "
            f"{len(faces.SPLINE_ZERO_JOINTS)}-joint skinned chain, {faces.SPLINE_ZERO_TIMES.size}"
            " CUBICSPLINE keys of rotations and a translation, every tangent zero"
        )
    return paths


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; returns the exit code (0 also when a target fails)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shared", type=Path, default=ROOT.parent / "shared" / "fixtures")
    parser.add_argument("--results", type=Path, default=HERE / "results.md")
    parser.add_argument(
        "--only", nargs="+", help="only inputs whose name contains one of these (development)"
    )
    parser.add_argument("--joints", type=int, default=100)
    parser.add_argument("--frames", type=int, default=10_000)
    parser.add_argument("--dp-max-frames", type=int, default=300)
    parser.add_argument("--no-synthetic", action="store_true")
    parser.add_argument("--no-dp", action="store_true")
    parser.add_argument("--no-strict", action="store_true", help="skip the strict error")
    args = parser.parse_args(argv)
    missing = [str(p) for p in (FRAMECULL, GLTF_TRANSFORM, GLTFPACK) if not p.exists()]
    if missing:
        print(f"bench: missing {', '.join(missing)}; run `make bench`", file=sys.stderr)
        return 2
    started = time.perf_counter()
    notes = []
    inputs = discover(args.shared)
    if not inputs:
        notes.append(f"{args.shared} not found: only the synthetic inputs were run")
        print(f"bench: {notes[-1]}", file=sys.stderr)
    with tempfile.TemporaryDirectory(prefix="framecull-bench-") as temp:
        work = Path(temp)
        inputs = [(g, p) for g, p in inputs if _wanted(args, p.name)]
        inputs += [("synthetic", p) for p in synthetic_inputs(work, args, notes)]
        if args.only:
            notes.append(f"partial run: only inputs whose name contains one of {args.only}")
        if args.no_strict:
            notes.append("strict error not measured (--no-strict)")
        if not inputs:
            print("bench: no input", file=sys.stderr)
            return 2
        rows, found = run_inputs(inputs, work, args, notes)
    clip = f"synthetic_{args.joints}x{args.frames}.glb"
    verdicts = [
        target_keys(rows),
        target_optimum(found),
        target_time(rows),
        target_large(rows, clip),
    ]
    text = report(rows, found, verdicts, notes, args, time.perf_counter() - started)
    args.results.write_text(text)
    print(text)
    for verdict in verdicts:
        print(f"{verdict.label}: {verdict.name}: {verdict.detail}")
    return 0


def run_inputs(
    inputs: list[tuple[str, Path]], work: Path, args: argparse.Namespace, notes: list[str]
) -> tuple[list[Row], list[Optimality]]:
    """Every tool on every input, one process at a time, after a warm-up run of each tool
    on the smallest input; and the DP optimum on the non-synthetic ones."""
    warm = work / "warm"
    warm.mkdir()
    smallest = min(inputs, key=lambda gp: gp[1].stat().st_size)[1]
    for tool in (FRAMECULL_DEFAULT, RESAMPLE, GLTFPACK_DEFAULT):
        run_process(tool_command(tool, smallest, warm / "out.glb"))
    rows: list[Row] = []
    found: list[Optimality] = []
    for group, path in inputs:
        name = str(path.relative_to(args.shared / group)) if group != "synthetic" else path.name
        print(f"{group}/{name}", file=sys.stderr, flush=True)
        original = Original.load(group, name, path)
        if name == f"synthetic_{args.joints}x{args.frames}.glb":
            original.strict_step = STRICT_CLIP_INTERVAL_STEP
        out_dir = work / group / name.replace("/", "_")
        out_dir.mkdir(parents=True)
        rows += bench_input(original, out_dir, log_row, strict=not args.no_strict)
        if not args.no_dp and group != "synthetic":
            try:
                found += optimality(original, args.dp_max_frames)
            except Exception as exc:  # the DP uses library internals that may change
                notes.append(f"DP failed on {name}: {type(exc).__name__}: {exc}")
                print(f"bench: {notes[-1]}", file=sys.stderr)
        shutil.rmtree(out_dir)
    return rows, found


if __name__ == "__main__":
    sys.exit(main())
