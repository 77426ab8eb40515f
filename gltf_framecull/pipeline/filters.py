"""The bits of the meshopt filters on animation keys (gltf/filters.py), chosen by measuring
the written file: the final measure of the pipeline decides, as it does for every output.

After the frames are chosen and the lossless output measured, each animation's filter bits
are searched on LEVELS, a ladder of (QUATERNION level, EXPONENTIAL bits) from coarse to
fine: the level is the bits of the rotation with the longest lever arm, and each other
rotation output gets fewer by the log2 of how much shorter its arm is
(gltf/filters.rotation_bits, the arms of plan/perchannel.lever_arms), so that their roundings
move the vertices about equally. Every trial builds the file with each animation still
searched at the middle of its remaining levels and measures those animations, only as far
as whether each is within the bound; one whose error stays within it moves down the
ladder, one that exceeds it up. Animations are measured on their own, so they are searched
together, in about log2(len(LEVELS)) trials. Each keeps the coarsest level that held
(fewer bits: fewer bytes, the frames being the same), or no filter when none held; no
frame is put back for a filter. The file is then built and measured once more, in full,
and kept if it is smaller than the file without filters.

The error is not monotone in the bits, so once the pipeline has chosen its output
(`refine_levels`, on that run only), each animation also tries the PROBES quarter levels
below its own, and keeps the coarsest that held.

The ladder ties the two kinds' bits together, and translations often need far fewer
mantissa bits than its pairing gives them. So once the pipeline has chosen its output
(`refine_exponents`, on that run only), each animation's EXPONENTIAL bits are searched
again on their own, from 1 up to the ladder's, its QUATERNION bits as chosen: the same
bisection, kept when every refined animation still holds the bound and the file is
smaller.
"""

from __future__ import annotations

from collections.abc import Callable, Collection
from dataclasses import replace
from typing import Any, Protocol

from ..gltf.compress import compression_for
from ..gltf.filters import filter_kinds

# (QUATERNION level, EXPONENTIAL mantissa bits), coarse to fine: whole levels to 16, then on
# to where every rotation whose arm is at least 1/256 of the longest has 16 bits
LEVELS = tuple((float(q), min(2 * q - 8, 23)) for q in (*range(8, 17), 18, 20, 24))
PROBES = 6  # quarter levels tried below the chosen run's (refine_levels)


class BuildAndMeasure(Protocol):
    """steps._build_and_measure: build `run` and measure it; for a `trial`, only the
    animations it names, and only as far as whether each holds the bound."""

    def __call__(self, run: Any, trial: Collection[int] = ()) -> None: ...


def searches_filters(run: Any) -> bool:
    """The filter bits of `run` (a steps.Run) will be searched: in the error-bounded mode,
    with the keys compressed and quantization allowed."""
    compressed = compression_for(run.original.gltf, run.options) is not None
    return compressed and run.bound is not None and not run.options.no_quantize


def choose_filters(run: Any, build_and_measure: BuildAndMeasure) -> None:
    """Search the filter bits of `run` (a steps.Run, built and measured without filters)
    and leave it built and measured with the bits chosen (only where `searches_filters`)."""
    base = run.compression
    if base is None or not searches_filters(run):
        return
    run.compression = base = replace(base, arms=run.geometry.arms)
    animations = {animation for animation, _ in filter_kinds(run.built.asset.gltf).values()}
    ranges = {a: (0, len(LEVELS) - 1) for a in animations if _holds(run, a)}
    lossless = _snapshot(run)
    chosen = _bisect(run, ranges, lambda _, level: LEVELS[level], {}, build_and_measure)
    _finish(run, base, chosen, lossless, build_and_measure)


def refine_levels(run: Any, build_and_measure: BuildAndMeasure) -> None:
    """Lower each filtered animation's QUATERNION level of `run` (built and measured with
    the levels `choose_filters` chose) by quarter bits (`_probe_below`), its EXPONENTIAL
    bits kept; the result kept when every animation holds the bound and the file is
    smaller, else `run` is left as it was."""
    if run.compression is None or not run.compression.filters or not searches_filters(run):
        return
    start, before = dict(run.compression.filters), _snapshot(run)
    lowered = _probe_below(run, start, build_and_measure)
    _keep_if_smaller(run, start, lowered, before, build_and_measure)


def _probe_below(
    run: Any, start: dict[int, tuple[float, int]], build_and_measure: BuildAndMeasure
) -> dict[int, tuple[float, int]]:
    """Each animation's level of `start` replaced by the coarsest of the PROBES quarter
    levels below it (not below LEVELS' first) that holds the bound: the error is not
    monotone in the bits (the roundings of the filtered keys add to or cancel the
    interpolation's error), so a level between the bisection's whole levels, or below
    one that failed, may hold. One trial per step down, every animation probed at once."""
    best = dict(start)
    for step in range(1, PROBES + 1):
        trial = {
            a: (level - step / 4, exponent)
            for a, (level, exponent) in start.items()
            if level - step / 4 >= LEVELS[0][0]
        }
        if not trial:
            break
        run.compression = replace(run.compression, filters={**best, **trial})
        build_and_measure(run, trial=set(trial))
        best.update({a: bits for a, bits in trial.items() if _holds(run, a)})
    return best


def refine_exponents(run: Any, build_and_measure: BuildAndMeasure) -> None:
    """Lower each filtered animation's EXPONENTIAL bits of `run` (built and measured with
    the bits `choose_filters` chose) on their own, its QUATERNION bits kept; the result kept
    when every refined animation holds the bound and the file is smaller, else `run` is
    left as it was."""
    if run.compression is None or not run.compression.filters or not searches_filters(run):
        return
    start, before = dict(run.compression.filters), _snapshot(run)
    ranges = {a: (1, bits[1] - 1) for a, bits in start.items() if bits[1] > 1}
    lowered = _bisect(run, ranges, lambda a, bits: (start[a][0], bits), start, build_and_measure)
    _keep_if_smaller(run, start, {**start, **lowered}, before, build_and_measure)


def _keep_if_smaller(
    run: Any, start: dict, refined: dict, before: dict, build_and_measure: BuildAndMeasure
) -> None:
    """Leave `run` built and measured with the `refined` filters when they differ from
    `start`, every animation holds the bound and the file is smaller than `before` (a
    `_snapshot`); else as it was, with `start`."""
    if refined != start:
        run.compression = replace(run.compression, filters=refined)
        build_and_measure(run)
        if all(_holds(run, a) for a in refined) and len(run.glb) < len(before["glb"]):
            return
    run.compression = replace(run.compression, filters=start)
    for name, value in before.items():
        setattr(run, name, value)


def _bisect(
    run: Any,
    ranges: dict[int, tuple[int, int]],
    bits: Callable[[int, int], tuple[float, int]],
    fixed: dict[int, tuple[float, int]],
    build_and_measure: BuildAndMeasure,
) -> dict[int, tuple[float, int]]:
    """{animation: bits(animation, k)} for the smallest k of each animation's (low, high)
    range whose filter bits hold the bound (none: left out), every animation searched at the
    middle of its range in the same trial (they are measured on their own); the animations
    not searched keep `fixed`. Leaves `run` built and measured at the last trial."""
    held: dict[int, tuple[float, int]] = {}
    ranges = dict(ranges)
    while ranges:
        trial = {a: bits(a, (low + high) // 2) for a, (low, high) in ranges.items()}
        run.compression = replace(run.compression, filters={**fixed, **held, **trial})
        build_and_measure(run, trial=set(trial))
        for animation, (low, high) in list(ranges.items()):
            middle = (low + high) // 2
            if _holds(run, animation):
                held[animation], high = trial[animation], middle - 1
            else:
                low = middle + 1
            ranges[animation] = (low, high)
            if low > high:
                del ranges[animation]
    return held


def _finish(
    run: Any, base: Any, chosen: dict, lossless: dict, build_and_measure: BuildAndMeasure
) -> None:
    """Build and measure with the `chosen` bits; an animation over the bound after all (not
    expected: each is measured on its own) loses its filters. No bits, or a file no smaller
    than without filters (keys too few to pay for their views): the lossless run."""
    while chosen:
        run.compression = replace(base, filters=chosen)
        build_and_measure(run)
        over = [a for a in chosen if not _holds(run, a)]
        if not over and len(run.glb) < len(lossless["glb"]):
            return
        chosen = {a: bits for a, bits in chosen.items() if a not in over} if over else {}
    run.compression = base
    for name, value in lossless.items():
        setattr(run, name, value)


def _holds(run: Any, animation: int) -> bool:
    error = run.errors.get(animation)
    return error is not None and error.maximum <= run.bound


def _snapshot(run: Any) -> dict[str, Any]:
    """What a build and measure sets on `run`."""
    names = ("built", "stamp_warning", "readback", "glb", "errors")
    return {name: getattr(run, name) for name in names}
