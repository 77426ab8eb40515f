"""The bits of the meshopt filters on animation keys (gltf/filters.py), chosen by measuring
the written file: the final measure of the pipeline decides, as it does for every output.

After the frames are chosen and the lossless output measured, each animation's filter bits
are searched on LEVELS, a ladder of (QUATERNION bits, EXPONENTIAL bits) from coarse to
fine: every trial builds and measures the file with each animation still searched at the
middle of its remaining levels, and an animation whose error stays within the bound moves
down the ladder, one that exceeds it up. Animations are measured on their own, so they are
searched together, in about log2(len(LEVELS)) trials. Each keeps the coarsest level that
held (fewer bits: fewer bytes, the frames being the same), or no filter when none held;
no frame is put back for a filter. The file is then built and measured once more, and kept
if it is smaller than the file without filters.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

from ..gltf.compress import compression_for
from ..gltf.filters import filter_kinds

# (QUATERNION bits, EXPONENTIAL mantissa bits), coarse to fine
LEVELS = ((8, 8), (9, 10), (10, 12), (11, 14), (12, 16), (13, 18), (14, 20), (16, 23))


def searches_filters(run: Any) -> bool:
    """The filter bits of `run` (a steps.Run) will be searched: in the error-bounded mode,
    with the keys compressed and quantization allowed."""
    compressed = compression_for(run.original.gltf, run.options) is not None
    return compressed and run.bound is not None and not run.options.no_quantize


def choose_filters(run: Any, build_and_measure: Callable[[Any], None]) -> None:
    """Search the filter bits of `run` (a steps.Run, built and measured without filters)
    and leave it built and measured with the bits chosen (only where `searches_filters`)."""
    base = run.compression
    if base is None or not searches_filters(run):
        return
    animations = {animation for animation, _ in filter_kinds(run.built.asset.gltf).values()}
    ranges = {a: (0, len(LEVELS) - 1) for a in animations if _holds(run, a)}
    lossless = _snapshot(run)
    chosen: dict[int, tuple[int, int]] = {}
    while ranges:
        trial = {a: LEVELS[(low + high) // 2] for a, (low, high) in ranges.items()}
        run.compression = replace(base, filters={**chosen, **trial})
        build_and_measure(run)
        for animation, (low, high) in list(ranges.items()):
            middle = (low + high) // 2
            if _holds(run, animation):
                chosen[animation], high = trial[animation], middle - 1
            else:
                low = middle + 1
            ranges[animation] = (low, high)
            if low > high:
                del ranges[animation]
    _finish(run, base, chosen, lossless, build_and_measure)


def _finish(run: Any, base: Any, chosen: dict, lossless: dict, build_and_measure: Any) -> None:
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
