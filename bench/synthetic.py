"""The synthetic inputs: the large skinned clip that `write_synthetic` writes (100 joints ×
10,000 frames by default), and fixtures/faces.py's face.glb and spline_zero.glb (through
fixtures/generate.py). Only numpy and the standard library, like the fixtures."""

from __future__ import annotations

import argparse
import json
import math
import struct
from pathlib import Path
from typing import Any

import numpy as np
from peers import ROOT

SYNTHETIC_FIXTURES = {"face.glb": "build_face", "spline_zero.glb": "build_spline_zero"}
"""The fixtures the bench also runs: file name → its builder in fixtures/faces.py."""


def _quat_from_vectors(rotvec: np.ndarray) -> np.ndarray:
    """Unit quaternions (x, y, z, w) [..., 4] of rotation vectors [..., 3] (axis · angle)."""
    angle = np.linalg.norm(rotvec, axis=-1, keepdims=True)
    half = 0.5 * angle
    scale = np.where(angle > 1e-12, np.sin(half) / np.maximum(angle, 1e-300), 0.5)
    return np.concatenate([rotvec * scale, np.cos(half)], axis=-1)


def fixtures_module() -> Any:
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


def _synthetic_mesh(parents: list[int], world: np.ndarray) -> tuple[np.ndarray, ...]:
    """A tube of 4 rings × 8 vertices (radius 0.02) along every bone, each vertex weighted
    between the bone's two joints by its place along it: (POSITION float32 [V, 3], JOINTS_0
    [V, 4], WEIGHTS_0 float32 [V, 4], triangle indices [3 × triangles])."""
    joints = len(parents)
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
    wide = len(vertices) > 65535
    return vertices, joints4, weights4, np.array(indices, np.uint32 if wide else np.uint16)


def _synthetic_motion(
    rng: np.random.Generator, rest_r: np.ndarray, frames: int, fps: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(times [F] in s, rotations [F, J, 4], root translation [F, 3]): per joint and axis two
    sinusoids of 2°-8° at 0.1-0.6 Hz with 0.002° of noise, after the rest rotation; a root
    wandering 0.4 m sideways and 0.03 m up and down, with 0.05 mm of noise."""
    joints = len(rest_r)
    times = np.arange(frames) / fps
    amplitude = np.radians(rng.uniform(2.0, 8.0, (joints, 2, 3)))
    frequency = rng.uniform(0.1, 0.6, (joints, 2, 3))
    phase = rng.uniform(0.0, 2 * math.pi, (joints, 2, 3))
    wave = np.sin(2 * math.pi * frequency[None] * times[:, None, None, None] + phase[None])
    rotvec = (amplitude[None] * wave).sum(axis=2)
    rotvec += np.radians(0.002) * rng.standard_normal(rotvec.shape)
    rotation = fixtures_module().quat_mul(rest_r[None], _quat_from_vectors(rotvec))  # [F, J, 4]
    root = np.column_stack(
        [
            0.4 * np.sin(2 * math.pi * 0.03 * times),
            1.0 + 0.03 * np.sin(2 * math.pi * 1.7 * times),
            0.4 * np.cos(2 * math.pi * 0.021 * times) - 0.4,
        ]
    )
    root += 0.00005 * rng.standard_normal(root.shape)
    return times, rotation, root


def _synthetic_nodes(
    parents: list[int], rest_t: np.ndarray, rest_r: np.ndarray
) -> list[dict[str, Any]]:
    """The joints' nodes (named joint_000, ...) and the skinned mesh node `body` last."""
    joints = len(parents)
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
    return nodes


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
    vertices, joints4, weights4, index_array = _synthetic_mesh(parents, world)
    inverse_binds = np.stack([np.linalg.inv(m).T for m in world]).astype(np.float32)
    times, rotation, root = _synthetic_motion(rng, rest_r, frames, fps)
    writer = _GlbWriter()
    attributes = {
        "POSITION": writer.add(vertices, 5126, "VEC3", 34962),
        "JOINTS_0": writer.add(joints4, 5121 if joints <= 256 else 5123, "VEC4", 34962),
        "WEIGHTS_0": writer.add(weights4, 5126, "VEC4", 34962),
    }
    wide = index_array.dtype == np.uint32
    index_accessor = writer.add(index_array, 5125 if wide else 5123, "SCALAR", 34963)
    ibm_accessor = writer.add(inverse_binds.reshape(joints, 16), 5126, "MAT4")
    input_accessor = writer.add(times.astype(np.float32), 5126, "SCALAR")
    outputs = [writer.add(rotation[:, j].astype(np.float32), 5126, "VEC4") for j in range(joints)]
    outputs.append(writer.add(root.astype(np.float32), 5126, "VEC3"))
    samplers = [{"input": input_accessor, "output": output} for output in outputs]
    chans = [{"sampler": j, "target": {"node": j, "path": "rotation"}} for j in range(joints)]
    chans.append({"sampler": joints, "target": {"node": 0, "path": "translation"}})
    primitive = {"attributes": attributes, "indices": index_accessor}
    doc = {
        "asset": {"version": "2.0", "generator": "gltf_framecull bench/run.py"},
        "scene": 0,
        "scenes": [{"nodes": [0, joints]}],
        "nodes": _synthetic_nodes(parents, rest_t, rest_r),
        "meshes": [{"name": "body", "primitives": [primitive]}],
        "skins": [{"joints": list(range(joints)), "inverseBindMatrices": ibm_accessor}],
        "animations": [{"name": "noisy", "samplers": samplers, "channels": chans}],
    }
    path.write_bytes(writer.glb(doc))
    return (
        f"{joints} joints × {frames} frames at {fps:g} fps ({frames / fps:.1f} s), "
        f"{len(vertices)} skinned vertices, {len(index_array) // 3} triangles, "
        f"{len(samplers)} samplers sharing one input accessor"
    )


def wanted(args: argparse.Namespace, name: str) -> bool:
    """Whether --only selects the input named `name` (every input without --only)."""
    return not args.only or any(part in name for part in args.only)


def synthetic_inputs(work: Path, args: argparse.Namespace, notes: list[str]) -> list[Path]:
    """The synthetic inputs --only selects, written into `work`: the large clip
    (`write_synthetic`) and the fixtures of SYNTHETIC_FIXTURES (fixtures/generate.py)."""
    if args.no_synthetic:
        return []
    paths = []
    clip = work / f"synthetic_{args.joints}x{args.frames}.glb"
    if wanted(args, clip.name):
        described = write_synthetic(clip, args.joints, args.frames)
        notes.append(f"synthetic clip ({clip.name}, written by run.py): {described}")
        paths.append(clip)
    fixtures = fixtures_module()
    for name, builder in SYNTHETIC_FIXTURES.items():
        if wanted(args, name):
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
