"""Write the kept frames back as glTF samplers (the paper's eq. 3 at playback).

Every LINEAR or CUBICSPLINE sampler of an animation becomes a LINEAR sampler whose keys are
the kept frames, so any glTF runtime's linear interpolation (slerp for rotations) rebuilds
the removed frames:
    x(t) = x_a + (x_b − x_a) · (t − t_a) / (t_b − t_a)        (eq. 3)
for t between two kept frames t_a < t_b. All of them share one input accessor.

Three kinds of sampler are written losslessly instead:
- a sampler whose value never changes keeps one key (the minimum the spec allows), or two,
  the first and last frame, when the clip needs it to keep its duration (`keep_clip_span`);
  where it holds the node's own rest value and no other animation drives that property,
  its channel is dropped: the node then has that value anyway (`drop_redundant_channels`);
- a STEP sampler stays STEP and keeps the keys where its value changes (plus its last key);
- a LINEAR sampler with no more keys than the kept frames keeps its own keys (resampling it
  would only add keys and error).

Values at kept frames that are keys of the sampler are copied from the file bit for bit;
others are the sampler evaluated there. Rotations are made sign-continuous. Outputs keep
their component type (normalized integers stay normalized integers).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..gltf.accessors import FLOAT, AccessorWriter
from .quaternion import sign_continuous
from .sample import Sampler, sample


@dataclass(frozen=True, eq=False)
class NewSampler:
    """A sampler to write: key times [K] s, values [K, C], and how to store them."""

    times: np.ndarray
    values: np.ndarray
    interpolation: str
    path: str
    component_type: int
    normalized: bool
    constant: bool = False

    @property
    def output_values(self) -> np.ndarray:
        """Values as the output accessor stores them: [K, C] ([3K, C] for CUBICSPLINE), and
        one scalar per element for weights."""
        width = 1 if self.path == "weights" else self.values.shape[-1]
        return self.values.reshape(-1, width)


def is_constant(sampler: Sampler) -> bool:
    """True when the sampler yields the same value at every time (exactly)."""
    return sampler.constant


def values_at(sampler: Sampler, times: np.ndarray) -> np.ndarray:
    """The sampler at `times` [K] → [K, C], with its own keys copied exactly where they match."""
    if sampler.times.size == times.size and np.array_equal(sampler.times, times):
        return sampler.key_values.copy()  # a key at every time
    index = np.clip(np.searchsorted(sampler.times, times), 0, sampler.times.size - 1)
    exact = np.abs(sampler.times[index] - times) <= 1e-9
    if exact.all():  # a key at every time among others (kept frames of a dense sampler)
        return sampler.key_values[index]
    values = sample(sampler, times)
    values[exact] = sampler.key_values[index[exact]]
    return values


def is_dense(sampler: Sampler, frames: int) -> bool:
    """True for samplers rebuilt from the kept frames: LINEAR or CUBICSPLINE, not constant,
    with keys on more than half of the animation's `frames`. The others are written
    losslessly in the error-bounded mode."""
    return (
        sampler.interpolation in ("LINEAR", "CUBICSPLINE")
        and not is_constant(sampler)
        and 2 * sampler.times.size > frames
    )


def rewrite_sampler(
    sampler: Sampler,
    kept_times: np.ndarray,
    component_type: int,
    normalized: bool,
    lossless: bool = False,
) -> NewSampler:
    """The new form of one sampler given the animation's kept frame times [K].

    lossless: keep the sampler's own keys (only constant values and STEP keys that change
    nothing are dropped) instead of rebuilding it from the kept frames.
    """
    if is_constant(sampler):
        return NewSampler(
            kept_times[:1],
            sampler.key_values[:1],
            "LINEAR",
            sampler.path,
            component_type,
            normalized,
            constant=True,
        )
    if sampler.interpolation == "STEP":
        values = sampler.values
        changes = np.concatenate([[True], np.any(values[1:] != values[:-1], axis=1)])
        changes[-1] = True
        return NewSampler(
            sampler.times[changes],
            values[changes],
            "STEP",
            sampler.path,
            component_type,
            normalized,
        )
    if lossless or (sampler.interpolation == "LINEAR" and sampler.times.size <= kept_times.size):
        # Its own keys rebuild it exactly (and are no more than the kept frames): keep them.
        return NewSampler(
            sampler.times,
            sampler.values,
            sampler.interpolation,
            sampler.path,
            component_type,
            normalized,
        )
    values = values_at(sampler, kept_times)
    if sampler.path == "rotation":
        values = sign_continuous(values)
    return NewSampler(kept_times, values, "LINEAR", sampler.path, component_type, normalized)


def keep_clip_span(new: dict[int, NewSampler], first: float, last: float) -> None:
    """Give one constant sampler a second key if otherwise the clip would end before
    `last` (s): players take a clip's duration from its latest key."""
    if not new or max(float(n.times[-1]) for n in new.values()) >= last:
        return
    for index, sampler in new.items():
        if sampler.constant:
            new[index] = replace(
                sampler,
                times=np.array([first, last]),
                values=np.repeat(sampler.values[:1], 2, axis=0),
            )
            return


def rest_value(node: dict[str, Any], path: str) -> np.ndarray | None:
    """The node's own value [C] of a TRS `path` (its default when absent); None for a node
    given by `matrix` and for weights."""
    if "matrix" in node:
        return None
    defaults = {"translation": [0, 0, 0], "rotation": [0, 0, 0, 1], "scale": [1, 1, 1]}
    return np.array(node.get(path, defaults[path]), float) if path in defaults else None


def at_rest(node: dict[str, Any], path: str, value: np.ndarray) -> bool:
    """`value` [C] is the node's own rest value of `path`, equal in float32 (so a channel
    holding it for the whole clip changes nothing where no other animation drives it)."""
    rest = rest_value(node, path)
    return rest is not None and np.array_equal(
        np.asarray(value).astype(np.float32), rest.astype(np.float32)
    )


def drop_redundant_channels(
    doc: dict[str, Any],
    animation_index: int,
    new: dict[int, NewSampler],
    driven_elsewhere: set[tuple[int, str]],
) -> dict[int, NewSampler]:
    """Drop the channels whose constant float value is the node's rest value (equal in
    float32) when no other animation drives that node property, which makes it exact;
    and every channel after the first of a target (a processed animation repeats a target
    only with the same keys, plan/state.py). At least one channel stays (an animation must
    have one); samplers no channel uses any more go. Returns `new` renumbered."""
    animation = doc["animations"][animation_index]
    users: dict[int, int] = {}
    for channel in animation["channels"]:
        users[channel["sampler"]] = users.get(channel["sampler"], 0) + 1
    keep_channels, seen = [], set()
    for channel in animation["channels"]:
        target, sampler = channel.get("target", {}), new.get(channel["sampler"])
        key = (target.get("node"), target.get("path"))
        if "node" in target and key in seen:
            continue  # a repeat of a target
        seen.add(key)
        droppable = (
            sampler is not None
            and "node" in target
            and sampler.constant
            and sampler.component_type == FLOAT
            and users[channel["sampler"]] == 1
            and key not in driven_elsewhere
            and at_rest(doc["nodes"][target["node"]], target.get("path", ""), sampler.values[0])
        )
        if not droppable:
            keep_channels.append(channel)
    if not keep_channels:
        keep_channels = animation["channels"][-1:]
    used = sorted(
        {c["sampler"] for c in keep_channels}
        | (set(range(len(animation["samplers"]))) - set(users))
    )
    remap = {old: i for i, old in enumerate(used)}
    animation["samplers"] = [animation["samplers"][i] for i in used]
    for channel in keep_channels:
        channel["sampler"] = remap[channel["sampler"]]
    animation["channels"] = keep_channels
    return {remap[i]: n for i, n in new.items() if i in remap}


def write_samplers(
    doc: dict[str, Any],
    animation_index: int,
    new_samplers: dict[int, NewSampler],
    writer: AccessorWriter,
) -> None:
    """Point the animation's samplers at new accessors holding `new_samplers`: samplers of
    the same key times share one input accessor, and samplers of the same output values
    one output accessor (unless the old one had a name or extras to keep)."""
    animation = doc["animations"][animation_index]
    for index, new in new_samplers.items():
        spec = animation["samplers"][index]
        old_output = doc["accessors"][spec["output"]]
        old_input = doc["accessors"][spec["input"]]
        spec["input"] = writer.add_times(new.times)
        unnamed = not any(key in old_output for key in ("name", "extras"))
        spec["output"] = writer.add(
            new.output_values, new.component_type, new.normalized, shared=unnamed
        )
        if new.interpolation != "LINEAR" or "interpolation" in spec:
            spec["interpolation"] = new.interpolation
        for old, new_index in ((old_input, spec["input"]), (old_output, spec["output"])):
            accessor = doc["accessors"][new_index]
            for key in ("name", "extras"):
                if key in old and key not in accessor:
                    accessor[key] = old[key]
