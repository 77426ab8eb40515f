"""The library entry points: `transform(asset, ...)` on a document in memory and
`cull(src, dst, ...)` on files. Both take the options of `Options` as keyword arguments
(`preset="mobile"` among them).

read → prepare → plan (sample, pose, score: eq. 1, 2; select) → decimate → build (rewrite:
eq. 3; prune) → measure_and_repair (the GLB bytes as written, parsed back and measured
against the original; frames restored until the bound holds) → summarize → write.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..gltf.accessors import decoded_once
from ..gltf.document import Asset, read_asset, serialize, write_asset
from ..gltf.record import why_process
from ..machine import one_blas_thread
from ..measure.metrics import PointError
from ..options import Options
from ..plan.state import AnimationPlan
from ..results import Report, RunStatus
from . import steps
from .passthrough import (
    in_place_buffer_uri,
    pass_through,
    passed_report,
    refuse_overwriting_inputs,
)


@dataclass(eq=False)
class Result:
    """What `transform` gives: the new document (in memory), its report, and for the HTML
    report the plans and errors [per animation index] behind it."""

    asset: Asset
    report: Report
    plans: list[AnimationPlan] = field(default_factory=list)
    errors: dict[int, PointError] = field(default_factory=dict)
    measured: Asset | None = None  # `asset` as parsed back from its GLB bytes
    glb: bytes = b""  # those bytes (empty when the input was passed through)


# The command (shell/entry.py) ends its process with os._exit: there the last run's
# documents and arrays are left for the exit to drop (`leave_last_run_for_exit`) instead of
# being freed object by object as `cull` returns (Knight: 50-70 ms, 8,500 page faults on
# memory the forked copies had shared). Only the last run's: the one before is freed when
# the next is left here, so a batch does not grow.
_left_for_exit: list[Any] | None = None


def leave_last_run_for_exit() -> None:
    """In a process that ends with os._exit, and only there: `cull` keeps its last run's
    input, output and measures instead of freeing them as it returns."""
    global _left_for_exit
    _left_for_exit = []


def _options(options: Options | None, given: dict[str, Any]) -> Options:
    if options is None:
        return Options.make(**given)
    return options.replace(**given) if given else options


@one_blas_thread()
def transform(asset: Asset, options: Options | None = None, **given: Any) -> Result:
    """The whole pipeline on a document in memory; `asset` itself is not changed.

    Options: an `Options`, and/or its fields as keyword arguments (see `cull`). The result
    is measured as a reader sees it: serialized to GLB bytes and parsed back, and frames are
    restored until the bound holds. An asset already processed with the same settings comes
    back as it is, with `report.status == "already processed"` (unless `force`). The report
    describes the returned document: `output` is None and `file_bytes_after` its GLB size.
    Raises `AssetError` for bad input and `OptionsError` (a ValueError) for bad options.
    """
    started = time.perf_counter()
    chosen = _options(options, given)
    settings = chosen.record()
    why = "processed again from scratch (force)" if chosen.force else why_process(asset, settings)
    if not why:
        return Result(asset, passed_report(asset, settings, started), measured=asset)
    run = steps.Run(asset, chosen, settings, why, started)
    quiet = np.errstate(all="ignore")  # degenerate transforms: no RuntimeWarning on stderr
    with decoded_once(asset), quiet:  # mesh and key data are decoded once for every step
        steps.prepare(run)
        run = steps.plan_and_measure(run)  # plan → decimate → measure_and_repair
        summary = steps.summarize(run)
    return Result(run.built.asset, summary, run.plans, run.errors, run.readback, run.glb)


def cull(
    src: str | os.PathLike[str],
    dst: str | os.PathLike[str] | None = None,
    options: Options | None = None,
    **given: Any,
) -> Report:
    """Remove animation frames from `src` and write the result to `dst` (default: `src`,
    in place; a .gltf keeps its .bin's name).

    Options (`Options` fields, as keyword arguments or an `Options`); give one mode
    (default: max_error_rel=0.001):
    - max_error: keep the fewest frames with which no vertex moves more than this from the
      original (scene units);
    - max_error_rel: the same bound as a fraction of the model's rest bounding-box diagonal;
    - keep: the paper's criteria keep this fraction of each animation's frames;
    - ta, td: the paper's thresholds T_a and T_d (scene units), either or both.
    keys (error-bounded mode): "shared" frames for all samplers of an animation (the
    paper), "per-channel" keys, or "auto": whichever writes fewer bytes within the bound.
    decimate: also simplify every triangle primitive to this fraction (0 < F ≤ 1) of its
    triangles (mesh/: skin, texture seams and every attribute kept); decimate_error: stop
    earlier where the surface would move more than this fraction of the primitive's
    bounding-box diagonal (alone: simplify as far as that allows).
    preset: a named set of these (options.PRESETS; options given win).
    report: also write a self-contained HTML report of the run to this path (needs
    matplotlib, the `report` extra).
    The output records its settings in `asset.extras["gltf-framecull"]` (gltf/record.py).
    An input that already carries a record with the same settings is passed through
    unchanged (copied to `dst`, nothing to do when `dst` is `src`) and the report says
    "already processed"; force: process it again, from the file as it is.
    Raises `AssetError` for bad input (then nothing is written), `OptionsError` (a
    ValueError) for bad options.
    """
    chosen = _options(options, given)
    report_path = None if chosen.report is None else Path(chosen.report)
    if report_path is not None:
        from ..report import write_report  # matplotlib: fails before anything is written
    started = time.perf_counter()
    original = read_asset(src)
    dst = Path(src if dst is None else dst)
    done = transform(original, chosen)  # byte counts taken before `dst` (maybe `src`) changes
    summary = done.report
    if summary.status == RunStatus.ALREADY:
        pass_through(original, dst)
    else:
        buffer_uri = in_place_buffer_uri(original, dst)
        glb = dst.suffix.lower() == ".glb"
        files = {dst: done.glb} if glb else serialize(done.asset, dst, buffer_uri=buffer_uri)
        refuse_overwriting_inputs(original, dst, list(files))
        summary.file_bytes_after = write_asset(done.asset, dst, files=files)
    summary.input, summary.output = str(src), str(dst)
    summary.seconds = time.perf_counter() - started
    if report_path is not None:
        with decoded_once(original):
            write_report(report_path, summary, original, done.measured, done.plans, done.errors)
    if _left_for_exit is not None:
        _left_for_exit[:] = [original, done]
    return summary
