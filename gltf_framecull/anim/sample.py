"""Animation samplers evaluated exactly as glTF 2.0 Appendix C says.

The one sampler implementation of the project: the selection, the rewrite and the error
measurement all evaluate animations through `sample` (anim/stack.py evaluates every sampler
of an animation at once with it, and turns them into the local T/R/S of every node).
"""

from __future__ import annotations

from collections.abc import Iterable
from contextlib import suppress
from dataclasses import dataclass
from functools import cached_property
from typing import Any, NamedTuple

import numpy as np

from .. import kernels
from ..gltf.accessors import FLOAT, is_normalized, read_accessor
from ..gltf.document import Asset, AssetError
from .quaternion import normalize, slerp

PATH_WIDTH = {"translation": 3, "rotation": 4, "scale": 3}
NODE_PATHS = (*PATH_WIDTH, "weights")  # the paths a node channel animates
# The output formats glTF 2.0 allows per path (§3.11, animation samplers): translations and
# scales FLOAT; rotations and morph weights FLOAT or a normalized (unsigned) byte or short.
NORMALIZED_OUTPUT_PATHS = ("rotation", "weights")
COMPONENT_NAMES = {5120: "BYTE", 5121: "UNSIGNED_BYTE", 5122: "SHORT", 5123: "UNSIGNED_SHORT",
                   5125: "UNSIGNED_INT", 5126: "FLOAT"}  # fmt: skip
SPLINE_PARTS = 8  # evaluation times per frame interval of a CUBICSPLINE animation
TIME_TOLERANCE = 1e-6  # s: key times closer than this are one frame of the grid


@dataclass(frozen=True, eq=False)
class Sampler:
    """One animation sampler, decoded.

    times: [K] key times in seconds. values: [K, C] (STEP, LINEAR) or [K, 3, C]
    (CUBICSPLINE: in-tangent, value, out-tangent per key), C = 3 for translation/scale,
    4 for rotation (x, y, z, w), the morph target count for weights.
    """

    times: np.ndarray
    values: np.ndarray
    interpolation: str
    path: str

    @property
    def key_values(self) -> np.ndarray:
        """The values at the keys, [K, C] (the middle element for CUBICSPLINE)."""
        return self.values[:, 1] if self.interpolation == "CUBICSPLINE" else self.values

    @cached_property
    def constant(self) -> bool:
        """The sampler yields the same value at every time, exactly (found once: the plan
        asks it of each sampler several times, Knight's 8,712 about 26,000 times)."""
        values = self.key_values
        same = bool(np.all(values == values[0]))
        if self.interpolation == "CUBICSPLINE":
            same = same and not np.any(self.values[:, [0, 2]])
        return same


class Channel(NamedTuple):
    """An animation channel: `sampler` index drives `path` of `node` (a tuple: made for
    every channel each time an animation is read, several times a run)."""

    sampler: int
    node: int
    path: str


def _times_problem(times: np.ndarray) -> str | None:
    """Why key times [K] are not finite, ≥ 0 and strictly increasing (glTF 2.0 §3.11)."""
    if times.size == 0 or not np.isfinite(times).all():
        return "key times are empty or not finite"
    if times[0] < 0 or (times.size > 1 and not (times[1:] > times[:-1]).all()):
        return "key times are negative or not strictly increasing"
    return None


def _values_problem(values: np.ndarray, rotation_keys: np.ndarray) -> str | None:
    """Why output values (any shape) are refused: one not finite; or a rotation key [R, 4]
    the zero quaternion (it cannot be normalized)."""
    if not np.isfinite(values).all():
        return "output values are not finite"
    if rotation_keys.size and np.any(np.abs(rotation_keys).sum(axis=-1) == 0):
        return "a rotation key is the zero quaternion"
    return None


def _rotation_keys(sampler: Sampler) -> np.ndarray:
    """The key values [K, 4] of a rotation sampler; none [0, 4] for other paths."""
    return sampler.key_values if sampler.path == "rotation" else np.zeros((0, 4))


def _check_times(asset: Asset, times: np.ndarray, where: str) -> None:
    """`_times_problem`, as an AssetError."""
    if (problem := _times_problem(times)) is not None:
        raise AssetError(asset.path, problem, where)


def _check_values(asset: Asset, sampler: Sampler, where: str) -> None:
    """`_values_problem` of the sampler's values, as an AssetError."""
    if (problem := _values_problem(sampler.values, _rotation_keys(sampler))) is not None:
        raise AssetError(asset.path, problem, where)


def _check_output_format(asset: Asset, accessor: dict[str, Any], path: str, where: str) -> None:
    """The output accessor's component type is one glTF allows for `path`, or AssetError."""
    kind = accessor.get("componentType")
    if kind == FLOAT:
        return
    if path in NORMALIZED_OUTPUT_PATHS and is_normalized(accessor):
        return
    allowed = "FLOAT or a normalized BYTE, UNSIGNED_BYTE, SHORT or UNSIGNED_SHORT"
    needed = allowed if path in NORMALIZED_OUTPUT_PATHS else "FLOAT"
    stored = ("normalized " if accessor.get("normalized") else "") + COMPONENT_NAMES.get(kind, "?")
    raise AssetError(asset.path, f"a {path} output must be {needed}, not {stored}", where)


def _animation_pointer(asset: Asset, animation: dict[str, Any]) -> str:
    """The JSON pointer of `animation` in `asset` (found by identity)."""
    found = [i for i, a in enumerate(asset.gltf.get("animations", [])) if a is animation]
    return f"/animations/{found[0] if found else '?'}"


def read_sampler(
    asset: Asset,
    animation: dict[str, Any],
    index: int,
    path: str,
    at: str | None = None,
    checked: bool = True,
) -> Sampler:
    """Decode sampler `index` of `animation` for a channel of `path`; refuses (AssetError
    with a pointer) keys the tool cannot decode. at: the sampler's JSON pointer (found when
    not given). checked=False: the key times and output values are not looked at (the
    caller checks them, `_all_valid`), but for empty times."""
    spec = animation["samplers"][index]
    at = at or f"{_animation_pointer(asset, animation)}/samplers/{index}"
    interpolation = spec.get("interpolation", "LINEAR")
    if interpolation not in ("STEP", "LINEAR", "CUBICSPLINE"):
        raise AssetError(asset.path, f"interpolation {interpolation!r} is not glTF 2.0", at)
    if asset.gltf["accessors"][spec["input"]]["type"] != "SCALAR":
        raise AssetError(asset.path, "the input accessor is not SCALAR", at + "/input")
    if asset.gltf["accessors"][spec["input"]].get("componentType") != FLOAT:
        raise AssetError(asset.path, "the input accessor is not FLOAT", at + "/input")
    _check_output_format(asset, asset.gltf["accessors"][spec["output"]], path, at + "/output")
    times = read_accessor(asset, spec["input"])[:, 0]
    if checked or times.size == 0:
        _check_times(asset, times, at + "/input")
    output = read_accessor(asset, spec["output"])
    elements_per_key = 3 if interpolation == "CUBICSPLINE" else 1
    if output.shape[0] % (times.size * elements_per_key):
        raise AssetError(asset.path, "output count does not match the input count", at)
    width = output.size // (times.size * elements_per_key)
    if path in PATH_WIDTH and width != PATH_WIDTH[path]:
        raise AssetError(asset.path, f"a {path} sampler has {width} components per key", at)
    shape = (times.size, 3, width) if elements_per_key == 3 else (times.size, width)
    sampler = Sampler(times, output.reshape(shape), interpolation, path)
    if checked:
        _check_values(asset, sampler, at + "/output")
    return sampler


def interpolate(
    path: str,
    a: np.ndarray,
    b: np.ndarray,
    u: np.ndarray,
    renormalize: bool = True,
    unit: bool = False,
) -> np.ndarray:
    """LINEAR interpolation between key values a, b [F, C] at fractions u [F]: slerp for
    rotations (C = 4 · S: S quaternions side by side; renormalize=False as three.js does,
    quaternion.slerp_as_threejs; unit: the keys are unit already), lerp otherwise
    (Appendix C; eq. 3 of the paper at playback)."""
    if path == "rotation":
        rows = a.shape[0]
        q = slerp(a.reshape(rows, -1, 4), b.reshape(rows, -1, 4), u[:, None], renormalize, unit)
        return q.reshape(a.shape)
    return a + (b - a) * u[:, None]


def _segments(times: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Key index k [F] with times[k] <= t < times[k+1] and the fraction u [F] in [0, 1].

    Outside the keys the sampler clamps: u = 0 at the first key, u = 1 at the last.
    """
    k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, times.size - 2)
    span = times[k + 1] - times[k]
    u = np.clip((t - times[k]) / span, 0.0, 1.0)
    return k, u


def _slerp_keys(keys: np.ndarray, k: np.ndarray, u: np.ndarray) -> np.ndarray:
    """LINEAR rotations [F, 4 · S] at fractions u [F] of the intervals k [F] of the keys
    [K, 4 · S], when there are fewer intervals than times: each key normalized, and each
    interval's arc taken, once rather than at every time (the same bits as `interpolate`)."""
    return kernels.slerp_keys(keys.reshape(keys.shape[0], -1, 4), k, u).reshape(k.size, -1)


def sample(sampler: Sampler, t: np.ndarray, renormalize: bool = True) -> np.ndarray:
    """Evaluate a sampler at times t [F] (seconds) → values [F, C] (for rotations C may be
    4 · S: S samplers with the same keys side by side, anim/stack.py).

    STEP holds the previous key; LINEAR lerps (slerps rotations); CUBICSPLINE is the
    spec's Hermite spline with tangents scaled by the key interval, rotations normalized.
    Before the first key and after the last, the first / last value. renormalize=False:
    LINEAR rotations as three.js plays them (`interpolate`).
    """
    t = np.asarray(t, dtype=np.float64)
    values = sampler.key_values
    if sampler.times.size == 1:
        return np.repeat(values[:1], t.size, axis=0)
    if sampler.interpolation == "STEP":
        k = np.clip(np.searchsorted(sampler.times, t, side="right") - 1, 0, None)
        return values[k]
    k, u = _segments(sampler.times, t)
    if sampler.interpolation == "LINEAR":
        if renormalize and sampler.path == "rotation" and t.size:
            first, last = int(k.min()), int(k.max()) + 1  # the keys the times use
            if last - first < t.size:
                return _slerp_keys(values[first : last + 1], k - first, u)
        return interpolate(sampler.path, values[k], values[k + 1], u, renormalize)
    span = (sampler.times[k + 1] - sampler.times[k])[:, None]
    u = u[:, None]
    u2, u3 = u * u, u * u * u
    v0, b0 = sampler.values[k, 1], sampler.values[k, 2]
    v1, a1 = sampler.values[k + 1, 1], sampler.values[k + 1, 0]
    result = (
        (2 * u3 - 3 * u2 + 1) * v0
        + span * (u3 - 2 * u2 + u) * b0
        + (-2 * u3 + 3 * u2) * v1
        + span * (u3 - u2) * a1
    )
    if sampler.path == "rotation":
        q = normalize(result.reshape(t.size, -1, 4))
        q[~q.any(axis=-1)] = (0.0, 0.0, 0.0, 1.0)  # a spline through zero: the identity,
        return q.reshape(result.shape)  # as three.js's Quaternion.normalize gives it
    return result


def channels(animation: dict[str, Any]) -> list[Channel]:
    """The node channels of an animation (channels without a node target are skipped)."""
    found = []
    for channel in animation.get("channels", []):
        target = channel.get("target", {})
        if "node" in target and target.get("path") in NODE_PATHS:
            found.append(Channel(channel["sampler"], target["node"], target["path"]))
    return found


def read_samplers(asset: Asset, animation: dict[str, Any]) -> dict[int, Sampler]:
    """Decode every sampler that a node channel of `animation` uses, by sampler index.

    Decoded once per asset and animation (the asset's data does not change once read)."""
    cache = asset.decoded.setdefault("samplers", {})
    if id(animation) not in cache:
        cache[id(animation)] = (animation, _read_samplers(asset, animation))
    return cache[id(animation)][1]


def keep_samplers(asset: Asset, animation: dict[str, Any], samplers: dict[int, Sampler]) -> None:
    """Keep `samplers`, which `read_samplers` gave for `animation` in a copy of `asset` (a
    forked copy's plan), as read_samplers would have kept them (read-only, as the decoded
    accessors they came from); samplers already kept are left as they are."""
    cache = asset.decoded.setdefault("samplers", {})
    if id(animation) not in cache:
        for sampler in samplers.values():
            sampler.times.setflags(write=False)
            sampler.values.setflags(write=False)
        cache[id(animation)] = (animation, samplers)


def _read_samplers(asset: Asset, animation: dict[str, Any]) -> dict[int, Sampler]:
    """Every sampler decoded, the key times of each input accessor and all output values
    checked at once (`_all_valid`: a few numpy calls for the whole animation instead of a
    few for each sampler; Knight's 8,712 samplers: 15 µs each, 8 of them in the checks).
    When anything is refused, the samplers are read again one by one with every check, so
    that the problem named is the first one, in the order of the channels."""
    with suppress(AssetError):
        decoded = _read_each(asset, animation, checked=False)
        if _all_valid(decoded, animation):
            return decoded
    return _read_each(asset, animation, checked=True)


def _all_valid(decoded: dict[int, Sampler], animation: dict[str, Any]) -> bool:
    """The problems `_check_times` (once per input accessor) and `_check_values` (on all
    samplers' values at once) look for are none."""
    inputs = {animation["samplers"][i]["input"]: s.times for i, s in decoded.items()}
    if any(_times_problem(times) is not None for times in inputs.values()):
        return False
    if not decoded:
        return True
    values = np.concatenate([s.values.ravel() for s in decoded.values()])
    rotations = np.concatenate([_rotation_keys(s).reshape(-1, 4) for s in decoded.values()])
    return _values_problem(values, rotations) is None


def _read_each(asset: Asset, animation: dict[str, Any], checked: bool) -> dict[int, Sampler]:
    decoded: dict[int, Sampler] = {}
    pointer = _animation_pointer(asset, animation)
    for channel in channels(animation):
        if channel.sampler not in decoded:
            at = f"{pointer}/samplers/{channel.sampler}"
            decoded[channel.sampler] = read_sampler(
                asset, animation, channel.sampler, channel.path, at, checked
            )
        first = decoded[channel.sampler].path
        if first != channel.path and {first, channel.path} - {"translation", "scale"}:
            raise AssetError(
                asset.path,
                f"sampler {channel.sampler} drives both {first} and {channel.path}",
                pointer + "/channels",
            )
    return decoded


def distinct(values: Any) -> np.ndarray:
    """The sorted distinct values [U] of an array of any shape (without NaN), as np.unique
    gives them, but without the import of numpy.ma that np.unique makes at its first call
    (13 ms, a tenth of a small file's whole run)."""
    flat = np.sort(np.ravel(np.asarray(values)))
    if flat.size < 2:
        return flat
    return flat[np.concatenate(([True], flat[1:] != flat[:-1]))]


def frame_grid(key_times: list[np.ndarray]) -> np.ndarray:
    """The animation's frames: sorted union of its samplers' key times [F] (seconds).

    Times closer than TIME_TOLERANCE are merged into the earlier one.
    """
    times = distinct(np.concatenate(key_times))
    if times.size > 1:
        keep = np.concatenate([[True], np.diff(times) > TIME_TOLERANCE])
        times = times[keep]
    return times


def midpoints(times: np.ndarray) -> np.ndarray:
    """Every frame time and the midpoint between consecutive frames, sorted [2F - 1]."""
    return subdivide(times, 2)


def subdivide(times: np.ndarray, parts: int) -> np.ndarray:
    """Every frame time [F] and `parts` − 1 evenly spaced times inside each interval between
    consecutive frames, sorted [(F − 1) · parts + 1]: frame f is row parts · f."""
    if times.size < 2:
        return times.copy()
    k = np.arange(1, parts)[:, None]
    inside = (times[:-1] * (parts - k) + times[1:] * k) / parts  # [parts − 1, F − 1]
    grid = np.concatenate([times[:-1][None], inside]).T.ravel()
    return np.concatenate([grid, times[-1:]])


def evaluation_parts(samplers: Iterable[Sampler]) -> int:
    """Evaluation times per frame interval for an animation with these samplers: 2 (frames
    and midpoints) when all are STEP or LINEAR; SPLINE_PARTS when one is CUBICSPLINE, whose
    curve between keys the midpoint alone does not see (a zero-tangent spline is a
    smoothstep, equal to the straight line at its keys and midpoints)."""
    splines = any(s.interpolation == "CUBICSPLINE" for s in samplers)
    return SPLINE_PARTS if splines else 2
