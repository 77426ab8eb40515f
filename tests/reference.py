"""A second, independent implementation used as the tests' oracle.

It shares no code with gltf_framecull: the GLB container and accessors are decoded here
from the raw bytes, LINEAR translation/scale/weights use numpy.interp, LINEAR rotations use
scipy's Slerp (shortest arc, as glTF says), CUBICSPLINE is the spec's Hermite formula written
out per component, and world transforms are composed node by node with scipy rotations.
With `threejs=True` a file plays as three.js plays it, which does not renormalize
quaternions: LINEAR rotations through `Quaternion.slerpFlat`'s formulas on the keys as
stored, STEP keys as stored, and node matrices by `Matrix4.compose`'s formula from the
quaternion as it is (written here from three.js's source, `threejs_slerp`, `compose_threejs`).
Compressed data is handed to the codecs' own libraries here, as a loader would: a meshopt
bufferView to meshoptimizer's decoder, a Draco primitive's attributes to Draco's.
"""

from __future__ import annotations

import base64
import copy
import json
import struct
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

DTYPES = {5120: "<i1", 5121: "<u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
DIVISOR = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}


def _namespace(value):
    """JSON → attribute access with None for missing properties (gltf.nodes[0].rotation)."""
    if isinstance(value, dict):
        return _Obj({k: _namespace(v) for k, v in value.items()})
    if isinstance(value, list):
        return [_namespace(v) for v in value]
    return value


class _Obj(SimpleNamespace):
    def __init__(self, items: dict) -> None:
        super().__init__(**items)

    def __getattr__(self, name: str):
        return None


def load_document(path: Path) -> tuple[dict, bytes | None]:
    """(JSON document, GLB binary chunk or None) of a .glb or .gltf file."""
    data = Path(path).read_bytes()
    if data[:4] != b"glTF":
        return json.loads(data), None
    json_length = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + json_length])
    rest = 20 + json_length
    binary = (
        data[rest + 8 : rest + 8 + struct.unpack_from("<I", data, rest)[0]]
        if rest < len(data)
        else None
    )
    return doc, binary


def threejs_slerp(q0: np.ndarray, q1: np.ndarray, u: np.ndarray) -> np.ndarray:
    """three.js's `Quaternion.slerpFlat` [T, 4] between keys q0, q1 [T, 4] as stored, at
    fractions u [T]: keys equal component by component give q0; otherwise q1 flipped to a
    non-negative dot d; below d = 0.9995 the slerp weights sin((1 − u)θ)/sin θ and
    sin(uθ)/sin θ (θ = acos d), not normalized; from 0.9995 a lerp, then normalized."""
    same = np.all(q0 == q1, axis=1)
    d = np.sum(q0 * q1, axis=1)
    b = np.where(d[:, None] < 0, -q1, q1)
    d = np.abs(d)
    theta = np.arccos(np.minimum(d, 0.9995))
    u = u[:, None]
    slerped = (np.sin((1 - u) * theta[:, None]) * q0 + np.sin(u * theta[:, None]) * b) / np.sin(
        theta
    )[:, None]
    mixed = (1 - u) * q0 + u * b
    lerped = mixed / np.sqrt(np.sum(mixed * mixed, axis=1, keepdims=True))
    result = np.where((d < 0.9995)[:, None], slerped, lerped)
    return np.where(same[:, None], q0, result)


def compose_threejs(q: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """The 3 × 3 part [T, 3, 3] of three.js's `Matrix4.compose` from quaternions q [T, 4]
    as they are (x, y, z, w) and scales [T, 3] (column c times scale c)."""
    x, y, z, w = q.T
    x2, y2, z2 = x + x, y + y, z + z
    xx, xy, xz, yy, yz, zz = x * x2, x * y2, x * z2, y * y2, y * z2, z * z2
    wx, wy, wz = w * x2, w * y2, w * z2
    columns = [
        [1 - (yy + zz), xy + wz, xz - wy],
        [xy - wz, 1 - (xx + zz), yz + wx],
        [xz + wy, yz - wx, 1 - (xx + yy)],
    ]
    m = np.stack([np.stack(c, axis=1) for c in columns], axis=2)  # [T, row, column]
    return m * scale[:, None, :]


class Reference:
    """A glTF file evaluated without gltf_framecull (threejs: as three.js plays it)."""

    def __init__(self, path: Path, threejs: bool = False) -> None:
        self.path, self.threejs = Path(path), threejs
        doc, self.binary = load_document(self.path)
        self.gltf = _namespace(doc)
        self.buffers = [self._buffer(b) for b in self.gltf.buffers or []]
        self.draco = {}  # accessor index → (Draco bufferView, attribute id)
        for mesh in self.gltf.meshes or []:
            for prim in mesh.primitives:
                ext = prim.extensions and prim.extensions.KHR_draco_mesh_compression
                for name, uid in vars(ext.attributes).items() if ext else ():
                    self.draco[getattr(prim.attributes, name)] = (ext.bufferView, uid)

    def _view(self, index: int) -> tuple[bytes, int]:
        """(bytes, start) of a bufferView's data; a meshopt one decoded by meshoptimizer."""
        view = self.gltf.bufferViews[index]
        names = ("EXT_meshopt_compression", "KHR_meshopt_compression")
        found = [getattr(view.extensions, n) for n in names] if view.extensions else []
        ext = next((e for e in found if e is not None), None)
        if ext is None:
            return self.buffers[view.buffer], view.byteOffset or 0
        import meshopt

        start = ext.byteOffset or 0
        data = self.buffers[ext.buffer][start : start + ext.byteLength]
        rows = meshopt.decode_gltf_buffer(
            data, ext.count, ext.byteStride, ext.mode, ext.filter or "NONE"
        )
        return rows.tobytes(), 0

    def _draco(self, index: int) -> np.ndarray:
        """An attribute of a Draco primitive [count, width], decoded by Draco."""
        import DracoPy

        view, uid = self.draco[index]
        data, start = self._view(view)
        length = self.gltf.bufferViews[view].byteLength
        mesh = DracoPy.decode(bytes(data[start : start + length]))
        values = mesh.get_attribute_by_unique_id(uid)["data"]
        return np.asarray(values, float).reshape(self.gltf.accessors[index].count, -1)

    def _buffer(self, buffer) -> bytes:
        uri = buffer.uri
        if uri is None:
            return self.binary
        if uri.startswith("data:"):
            return base64.b64decode(uri.split(",", 1)[1])
        return (self.path.parent / uri).read_bytes()

    def _elements(self, view_index: int, offset: int, count: int, ctype: int, width: int):
        view = self.gltf.bufferViews[view_index]
        data, start = self._view(view_index)
        dtype = np.dtype(DTYPES[ctype])
        stride = view.byteStride or dtype.itemsize * width
        start += offset
        element = dtype.itemsize * width
        if count == 0:
            return np.zeros((0, width))
        span = np.frombuffer(data, np.uint8, (count - 1) * stride + element, start)
        rows = np.lib.stride_tricks.as_strided(span, (count, element), (stride, 1))
        return rows.copy().view(dtype).astype(float).reshape(count, width)

    def accessor(self, index: int) -> np.ndarray:
        """Decoded float values [count, width] (normalized integers mapped per the spec)."""
        acc = self.gltf.accessors[index]
        width = WIDTH[acc.type]
        if index in self.draco:
            values = self._draco(index)
        elif acc.bufferView is None:
            values = np.zeros((acc.count, width))
        else:
            values = self._elements(
                acc.bufferView, acc.byteOffset or 0, acc.count, acc.componentType, width
            )
        if acc.sparse is not None and index not in self.draco:
            sp = acc.sparse
            idx = self._elements(
                sp.indices.bufferView,
                sp.indices.byteOffset or 0,
                sp.count,
                sp.indices.componentType,
                1,
            )[:, 0].astype(int)
            values[idx] = self._elements(
                sp.values.bufferView, sp.values.byteOffset or 0, sp.count, acc.componentType, width
            )
        if acc.normalized and acc.componentType in DIVISOR:  # no effect on FLOAT (invalid)
            values = np.maximum(values / DIVISOR[acc.componentType], -1.0)
        return values

    def sample(self, animation: int, sampler: int, path: str, times: np.ndarray) -> np.ndarray:
        """Sampler values at `times` [T] → [T, C]."""
        spec = self.gltf.animations[animation].samplers[sampler]
        keys = self.accessor(spec.input)[:, 0]
        out = self.accessor(spec.output)
        interp = spec.interpolation or "LINEAR"
        n = keys.size
        out = out.reshape(n, 3, -1) if interp == "CUBICSPLINE" else out.reshape(n, -1)
        t = np.clip(times, keys[0], keys[-1])
        if n == 1:
            value = out[0, 1] if interp == "CUBICSPLINE" else out[0]
            return np.tile(value, (times.size, 1))
        if interp == "STEP":
            return out[np.searchsorted(keys, t, side="right") - 1]
        if interp == "LINEAR":
            if path == "rotation" and self.threejs:
                k = np.clip(np.searchsorted(keys, t, side="right") - 1, 0, n - 2)
                u = np.clip((t - keys[k]) / (keys[k + 1] - keys[k]), 0.0, 1.0)
                return threejs_slerp(out[k], out[k + 1], u)
            if path == "rotation":  # the keys bracketing `times` (Slerp is local to a span)
                first = max(int(np.searchsorted(keys, t.min(), side="left")) - 1, 0)
                last = min(int(np.searchsorted(keys, t.max(), side="right")) + 1, n)
                keep = slice(first, last)
                return Slerp(keys[keep], Rotation.from_quat(out[keep]))(t).as_quat()
            return np.stack([np.interp(t, keys, out[:, c]) for c in range(out.shape[1])], 1)
        k = np.minimum(np.searchsorted(keys, t, side="right") - 1, n - 2)
        dt = keys[k + 1] - keys[k]
        s = ((t - keys[k]) / dt)[:, None]
        dt = dt[:, None]
        h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
        h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
        value = (
            h00 * out[k, 1] + h10 * dt * out[k, 2] + h01 * out[k + 1, 1] + h11 * dt * out[k + 1, 0]
        )
        if path == "rotation":  # normalized as three.js does: zero length → the identity
            length = np.linalg.norm(value, axis=1, keepdims=True)
            value = np.where(length > 0, value / np.where(length > 0, length, 1.0), [0, 0, 0, 1])
        return value

    def world_positions(
        self, animation: int, times: np.ndarray, matrices: dict | None = None
    ) -> dict[int, np.ndarray]:
        """World position [T, 3] of every node while the animation plays (and, into
        `matrices` when given, the world matrices [T, 4, 4])."""
        nodes = self.gltf.nodes or []
        local_t = {
            i: np.tile(n.translation or [0, 0, 0], (times.size, 1)) for i, n in enumerate(nodes)
        }
        local_r = {
            i: np.tile(n.rotation or [0, 0, 0, 1], (times.size, 1)) for i, n in enumerate(nodes)
        }
        local_s = {i: np.tile(n.scale or [1, 1, 1], (times.size, 1)) for i, n in enumerate(nodes)}
        for ch in self.gltf.animations[animation].channels:
            table = {"translation": local_t, "rotation": local_r, "scale": local_s}.get(
                ch.target.path
            )
            if table is not None:
                table[ch.target.node] = self.sample(animation, ch.sampler, ch.target.path, times)
        parent = {c: i for i, n in enumerate(nodes) for c in (n.children or [])}
        linear: dict[int, np.ndarray] = {}
        offset: dict[int, np.ndarray] = {}

        def world(i: int) -> tuple[np.ndarray, np.ndarray]:
            if i in linear:
                return linear[i], offset[i]
            if nodes[i].matrix:
                m = np.array(nodes[i].matrix).reshape(4, 4).T
                lin = np.tile(m[:3, :3], (times.size, 1, 1))
                off = np.tile(m[:3, 3], (times.size, 1))
            elif self.threejs:
                lin, off = compose_threejs(local_r[i], local_s[i]), local_t[i]
            else:
                lin = Rotation.from_quat(local_r[i]).as_matrix() * local_s[i][:, None, :]
                off = local_t[i]
            if i in parent:
                plin, poff = world(parent[i])
                lin, off = plin @ lin, poff + np.einsum("tij,tj->ti", plin, off)
            linear[i], offset[i] = lin, off
            return lin, off

        positions = {i: world(i)[1] for i in range(len(nodes))}
        if matrices is not None:
            for i in range(len(nodes)):
                m = np.zeros((times.size, 4, 4))
                m[:, :3, :3], m[:, :3, 3], m[:, 3, 3] = linear[i], offset[i], 1.0
                matrices[i] = m
        return positions

    def unit_rotations(self, animation: int, tolerance: float = 1e-6) -> bool:
        """Every rotation key of the animation is unit to `tolerance` (then three.js plays
        it as the spec does)."""
        spec = self.gltf.animations[animation]
        for ch in spec.channels:
            if ch.target.path == "rotation":
                keys = self.accessor(spec.samplers[ch.sampler].output)
                if np.abs(np.linalg.norm(keys, axis=1) - 1.0).max() > tolerance:
                    return False
        return True

    def as_threejs(self) -> Reference:
        """The same file (its decoded buffers shared) played as three.js plays it."""
        played = copy.copy(self)
        played.threejs = True
        return played

    def frame_times(self, animation: int) -> np.ndarray:
        """Sorted union of the animation's sampler key times."""
        samplers = self.gltf.animations[animation].samplers
        return np.unique(np.concatenate([self.accessor(s.input)[:, 0] for s in samplers]))

    def measured_times(
        self, animation: int, per_interval: int | None = None, interval_step: int = 1
    ) -> np.ndarray:
        """The times the tool's bound is documented to hold at: every frame and the midpoints
        between frames, or 8 evenly spaced times per frame interval when a sampler is
        CUBICSPLINE (`per_interval` forces a count). `interval_step`: only every
        interval_step-th frame interval (and the last frame), a subsample for long clips."""
        frames = self.frame_times(animation)
        if per_interval is None:
            samplers = self.gltf.animations[animation].samplers
            spline = any(s.interpolation == "CUBICSPLINE" for s in samplers)
            per_interval = 8 if spline else 2
        u = np.arange(per_interval) / per_interval
        inside = frames[:-1, None] + u[None] * np.diff(frames)[:, None]
        return np.concatenate([inside[::interval_step].ravel(), frames[-1:]])


def joint_error(original: Path, result: Path, animation: int, nodes: list[int]) -> float:
    """Largest world distance of `nodes` between the two files, at the original animation's
    measured times (`Reference.measured_times`)."""
    ref_a, ref_b = Reference(original), Reference(result)
    times = ref_a.measured_times(animation)
    pa, pb = ref_a.world_positions(animation, times), ref_b.world_positions(animation, times)
    return max(float(np.linalg.norm(pa[n] - pb[n], axis=1).max()) for n in nodes)


def _matrices(ref: Reference, animation: int, times: np.ndarray) -> dict[int, np.ndarray]:
    """World matrices [T, 4, 4] of every node, from Reference.world_positions' composition."""
    out = {}
    ref.world_positions(animation, times, out)
    return out


def vertex_positions(
    ref: Reference, animation: int, times: np.ndarray, stride: int = 1
) -> np.ndarray:
    """Every vertex of every mesh node [T, V, 3]: morph targets (animated or default weights),
    then linear blend skinning with the joints' world matrices and inverse bind matrices, or
    the node's world matrix for meshes without a skin. `stride`: every stride-th vertex."""
    world = _matrices(ref, animation, times)
    gltf = ref.gltf
    weights_by_node = {}
    for ch in gltf.animations[animation].channels:
        if ch.target.path == "weights":
            weights_by_node[ch.target.node] = ref.sample(animation, ch.sampler, "weights", times)
    result = []
    for index, node in enumerate(gltf.nodes or []):
        if node.mesh is None:
            continue
        mesh = gltf.meshes[node.mesh]
        for prim in mesh.primitives:
            attrs = prim.attributes
            base = ref.accessor(attrs.POSITION)[::stride]
            verts = np.broadcast_to(base, (times.size, *base.shape)).copy()
            targets = prim.targets or []
            w = weights_by_node.get(index)
            if w is None and (node.weights or mesh.weights):
                w = np.tile(node.weights or mesh.weights, (times.size, 1))
            if targets and w is not None:
                deltas = np.stack([ref.accessor(tg.POSITION)[::stride] for tg in targets])
                verts += np.einsum("tm,mvc->tvc", w[:, : len(targets)], deltas)
            homogeneous = np.concatenate([verts, np.ones((*verts.shape[:2], 1))], axis=2)
            if node.skin is None:
                result.append(homogeneous @ world[index][:, :3, :].transpose(0, 2, 1))
                continue
            skin = gltf.skins[node.skin]
            columns = ref.accessor(skin.inverseBindMatrices)[: len(skin.joints)]  # may hold more
            ibm = columns.reshape(-1, 4, 4).transpose(0, 2, 1)
            joint_matrices = np.stack([world[j] for j in skin.joints], axis=1) @ ibm  # [T, J]
            # Σ_k w_k J_k v = (Σ_k w_k J_k) v: each vertex's summed weight of each joint [V, J]
            influence = np.zeros((base.shape[0], len(skin.joints)))
            n = 0
            while getattr(attrs, f"JOINTS_{n}") is not None:
                joints = ref.accessor(getattr(attrs, f"JOINTS_{n}")).astype(int)[::stride]
                weights = ref.accessor(getattr(attrs, f"WEIGHTS_{n}"))[::stride]
                for k in range(joints.shape[1]):
                    np.add.at(influence, (np.arange(len(joints)), joints[:, k]), weights[:, k])
                n += 1
            used = np.flatnonzero(influence.any(axis=0))  # the joints this primitive uses
            rows = joint_matrices[:, used, :3, :]
            blended = np.einsum("vj,tjab->tvab", influence[:, used], rows, optimize=True)
            result.append(np.einsum("tvab,tvb->tva", blended, homogeneous))
    return np.concatenate(result, axis=1)


VERTEX_TIMES_AT_ONCE = 1 << 20  # vertices × times posed at once (about 100 MB per file)


def vertex_error(
    original: Path,
    result: Path,
    animation: int,
    stride: int = 1,
    per_interval: int | None = None,
    interval_step: int = 1,
) -> float:
    """Largest distance of any (every stride-th) vertex between the two files, at the
    original animation's measured times, or `per_interval` times per frame interval (of
    every interval_step-th interval: `Reference.measured_times`)."""
    return vertex_errors(original, result, [animation], stride, per_interval, interval_step)[0]


def vertex_errors(
    original: Path,
    result: Path,
    animations: list[int],
    stride: int = 1,
    per_interval: int | None = None,
    interval_step: int = 1,
) -> list[float]:
    """`vertex_error` of each of `animations`, each file read once (a file of many
    animations takes longer to read than to pose). Where either file's rotation keys are
    not unit (quantized keys), both are also played as three.js plays them, and the larger
    error is kept."""
    ref_a, ref_b = Reference(original), Reference(result)
    gltf = ref_a.gltf
    vertices = sum(
        gltf.accessors[p.attributes.POSITION].count // stride
        for node in gltf.nodes or []
        if node.mesh is not None
        for p in gltf.meshes[node.mesh].primitives
    )
    step = max(128, VERTEX_TIMES_AT_ONCE // max(vertices, 1))
    found = []
    for animation in animations:
        times = ref_a.measured_times(animation, per_interval, interval_step)
        pairs = [(ref_a, ref_b)]
        if not (ref_a.unit_rotations(animation) and ref_b.unit_rotations(animation)):
            pairs.append((ref_a.as_threejs(), ref_b.as_threejs()))
        worst = 0.0
        for start in range(0, times.size, step):
            t = times[start : start + step]
            for first, second in pairs:
                a, b = (
                    vertex_positions(first, animation, t, stride),
                    vertex_positions(second, animation, t, stride),
                )
                worst = max(worst, float(np.linalg.norm(a - b, axis=-1).max()))
        found.append(worst)
    return found
