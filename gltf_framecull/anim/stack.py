"""Every sampler of an animation evaluated at once, and the local T/R/S they give each node.

`ChannelStack` lays out one animation's samplers side by side: the rotations as
[R, S_r, 4] quaternions, every other sampler's components as columns of one [R, C] array
(translations, scales, morph weights). Samplers with the same key times and interpolation
are evaluated together, in one call of the one sampler (`sample.sample`), and `local`
scatters the stacks into every node's transform with one indexed assignment per path.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from itertools import pairwise
from typing import Any

import numpy as np

from .sample import Channel, Sampler, sample


@dataclass(eq=False)
class LocalTransforms:
    """Local T/R/S of every node over F times: [F, N, 3], [F, N, 4] (x, y, z, w), [F, N, 3],
    and the animated morph weights by node: {node: [F, M]}."""

    translation: np.ndarray
    rotation: np.ndarray
    scale: np.ndarray
    weights: dict[int, np.ndarray] = field(default_factory=dict)


def rest_transforms(gltf: dict[str, Any]) -> LocalTransforms:
    """The nodes' own T/R/S [1, N, ·] (identity parts where a node uses `matrix`)."""
    nodes = gltf.get("nodes", [])
    translation = np.array([n.get("translation", [0, 0, 0]) for n in nodes], float)
    rotation = np.array([n.get("rotation", [0, 0, 0, 1]) for n in nodes], float)
    scale = np.array([n.get("scale", [1, 1, 1]) for n in nodes], float)
    shape = (1, len(nodes))
    return LocalTransforms(
        translation.reshape(*shape, 3), rotation.reshape(*shape, 4), scale.reshape(*shape, 3)
    )


@dataclass(frozen=True, eq=False)
class Stacked:
    """Sampler values at R times, laid out by a `ChannelStack`: rotation [R, S_r, 4],
    other [R, C]."""

    rotation: np.ndarray
    other: np.ndarray

    @property
    def rows(self) -> int:
        return self.other.shape[0]

    def take(self, rows: np.ndarray | slice) -> Stacked:
        """The values at some of the rows."""
        return Stacked(self.rotation[rows], self.other[rows])


class ChannelStack:
    """The layout of one animation's samplers {index: path, width} and channels."""

    def __init__(
        self,
        gltf: dict[str, Any],
        chans: list[Channel],
        paths: Mapping[int, str],
        widths: Mapping[int, int],
    ) -> None:
        self.rotations = sorted(i for i, p in paths.items() if p == "rotation")
        self.others = sorted(i for i, p in paths.items() if p != "rotation")
        self.slot = {index: k for k, index in enumerate(self.rotations)}
        self.columns: dict[int, slice] = {}
        start = 0
        for index in self.others:
            self.columns[index] = slice(start, start + widths[index])
            start += widths[index]
        self.width = start
        self.rest = rest_transforms(gltf)
        last = {(c.node, c.path): c for c in chans}  # a later channel overrides, as in a loop
        self._targets = {path: self._targets_of(path, last) for path in ("translation", "scale")}
        turned = [c for c in last.values() if c.path == "rotation"]
        self._turned = (
            np.array([c.node for c in turned], np.int64),
            np.array([self.slot[c.sampler] for c in turned], np.int64),
        )
        self._weighted = {
            c.node: self.columns[c.sampler] for c in last.values() if c.path == "weights"
        }

    @classmethod
    def of(cls, gltf: dict[str, Any], samplers: Mapping[int, Sampler], chans: list[Channel]):
        """The layout of decoded samplers."""
        paths = {i: s.path for i, s in samplers.items()}
        return cls(gltf, chans, paths, {i: s.key_values.shape[-1] for i, s in samplers.items()})

    def _targets_of(self, path: str, last: dict) -> tuple[np.ndarray, np.ndarray]:
        """Nodes [S] driven on `path` and the columns [S, 3] of `other` holding their values."""
        found = [c for c in last.values() if c.path == path]
        nodes = np.array([c.node for c in found], np.int64)
        columns = np.array([self.columns[c.sampler].start for c in found], np.int64)
        return nodes, (columns[:, None] + np.arange(3)).reshape(-1, 3)

    def pack(self, values: Mapping[int, np.ndarray], rows: int) -> Stacked:
        """Per-sampler values {index: [R, C]} laid out side by side."""
        stacked = self._empty(rows)
        for index in (*self.rotations, *self.others):
            self._place(stacked, [index], values[index])
        return stacked

    def sample(
        self, samplers: Mapping[int, Sampler], t: np.ndarray, renormalize: bool = True
    ) -> Stacked:
        """Every sampler at times t [R] (s), by `grouped` samplers (renormalize: see
        `sample`)."""
        return self.sample_groups(self.grouped(samplers), t, renormalize)

    def grouped(self, samplers: Mapping[int, Sampler]) -> list[tuple[list[int], Sampler]]:
        """The laid-out samplers in groups of the same key times and interpolation, each
        group (members, one Sampler of their values side by side): made once for sampling
        at many sets of times (`sample_groups`)."""
        missing = [i for i in (*self.rotations, *self.others) if i not in samplers]
        if missing:
            raise KeyError(f"samplers {missing} of the layout not given")
        groups: dict[tuple, list[int]] = {}
        for index, sampler in samplers.items():
            if index in self.slot or index in self.columns:  # others are not laid out
                key = (sampler.interpolation, index in self.slot, sampler.times.tobytes())
                groups.setdefault(key, []).append(index)
        found = []
        for members in groups.values():
            first = samplers[members[0]]
            joined = first
            if len(members) > 1:
                values = np.concatenate([samplers[i].values for i in members], axis=-1)
                joined = Sampler(first.times, values, first.interpolation, first.path)
            found.append((members, joined))
        return found

    def sample_groups(
        self, groups: list[tuple[list[int], Sampler]], t: np.ndarray, renormalize: bool = True
    ) -> Stacked:
        """Every sampler of `grouped` samplers at times t [R] (s): each group evaluated in
        one call of `sample` and its result [R, Σ C] put in its slots or columns at once."""
        stacked = self._empty(np.asarray(t).size)
        for members, joined in groups:
            self._place(stacked, members, sample(joined, t, renormalize))
        return stacked

    def _empty(self, rows: int) -> Stacked:
        """Room for every sampler's values at `rows` rows (unset)."""
        return Stacked(np.empty((rows, len(self.rotations), 4)), np.empty((rows, self.width)))

    def _place(self, stacked: Stacked, members: list[int], values: np.ndarray) -> None:
        """Put the values [R, Σ C] of samplers `members` (all rotations, or none), side by
        side in that order, into their slots or columns of `stacked`: one assignment per run
        of consecutive slots or columns."""
        if members[0] in self.slot:
            into = stacked.rotation
            places = [self.slot[i] for i in members]
            values = values.reshape(stacked.rows, len(members), 4)
        else:
            into = stacked.other
            spans = [self.columns[i] for i in members]
            places = np.concatenate([np.arange(c.start, c.stop) for c in spans]).tolist()
        for start, end, first in _consecutive(places):  # rows of memory, not element by element
            into[:, first : first + end - start] = values[:, start:end]

    def local(self, stacked: Stacked) -> LocalTransforms:
        """Local T/R/S of every node [R, N, ·] and the animated morph weights {node: [R, M]}."""
        rows = stacked.rows
        result = LocalTransforms(
            np.repeat(self.rest.translation, rows, axis=0),
            np.repeat(self.rest.rotation, rows, axis=0),
            np.repeat(self.rest.scale, rows, axis=0),
        )
        for path, (nodes, columns) in self._targets.items():
            if nodes.size:
                getattr(result, path)[:, nodes] = stacked.other[:, columns]
        nodes, slots = self._turned
        if nodes.size:
            result.rotation[:, nodes] = stacked.rotation[:, slots]
        result.weights = self.weights(stacked)
        return result

    def weights(self, stacked: Stacked) -> dict[int, np.ndarray]:
        """The animated morph weights {node: [R, M]} of stacked values (views)."""
        return {node: stacked.other[:, c] for node, c in self._weighted.items()}

    @cached_property
    def sources(self) -> np.ndarray:
        """[N, 3] where each node's local transform comes from (as `local` places it): the
        first column of `other` holding its translation, the slot of its rotation, the first
        column holding its scale; −1 where it keeps its rest value (kernels.pose_rows)."""
        found = np.full((self.rest.translation.shape[1], 3), -1, np.int64)
        for k, path in ((0, "translation"), (2, "scale")):
            nodes, columns = self._targets[path]
            found[nodes, k] = columns[:, 0]
        nodes, slots = self._turned
        found[nodes, 1] = slots
        return found


def _consecutive(places: list[int]) -> list[tuple[int, int, int]]:
    """(start, end, first place) of each run of `places` [n] that rises by one at a time:
    places[start:end] = first, first + 1, …"""
    breaks = [k for k in range(1, len(places)) if places[k] != places[k - 1] + 1]
    bounds = [0, *breaks, len(places)]
    return [(a, b, places[a]) for a, b in pairwise(bounds) if b > a]


def transforms_from_values(
    gltf: dict[str, Any], chans: list[Channel], values: dict[int, np.ndarray], frames: int
) -> LocalTransforms:
    """Local transforms of every node given each sampler's values {sampler: [F, C]}."""
    paths = {c.sampler: c.path for c in chans}
    stack = ChannelStack(gltf, chans, paths, {i: values[i].shape[1] for i in paths})
    return stack.local(stack.pack(values, frames))


def local_transforms(
    gltf: dict[str, Any], samplers: Mapping[int, Sampler], chans: list[Channel], t: np.ndarray
) -> LocalTransforms:
    """Local T/R/S (and morph weights) of every node at times t [F]."""
    stack = ChannelStack.of(gltf, samplers, chans)
    return stack.local(stack.sample(samplers, t))
