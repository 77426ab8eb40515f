"""One output measured against its original: keys, bytes (animation bytes as stored), the
error by the project's own measure (`metrics.vertex_error`, or `mapping.mapped_error` for the
peers), the error gltf-framecull reports (its --json summary), and for gltf-framecull's
default and `--compress meshopt` outputs the strict error, re-measured by
tests/reference.py."""

from __future__ import annotations

import json
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from inputs import Original, animation_bytes, file_bytes, key_count
from mapping import mapped_error
from peers import FRAMECULL_COMPRESS, FRAMECULL_DEFAULT, ROOT, Process

from gltf_framecull import read_asset
from gltf_framecull.gltf.document import Asset
from gltf_framecull.measure.metrics import vertex_error

if str(ROOT / "tests") not in sys.path:  # tests/reference.py, the independent measure
    sys.path.insert(0, str(ROOT / "tests"))

import reference

STRICT_PER_INTERVAL = 8  # the strict error: times per frame interval of the original
STRICT_CLIP_INTERVAL_STEP = 4  # the large synthetic clip: every 4th frame interval only
# the outputs measured strictly, and also by `mapped_error` as a check of the mapping
STRICT_TOOLS = (FRAMECULL_DEFAULT, FRAMECULL_COMPRESS)


@dataclass
class Measured:
    """One output file measured against its original."""

    keys: int = 0
    animation_bytes: int = 0  # as stored (`inputs.animation_bytes`)
    file_bytes: int = 0
    error: float | None = None  # largest probe distance over the measured animations
    notes: list[str] = field(default_factory=list)
    mapped: float | None = None  # gltf-framecull default: the peers' mapped error, as a check
    strict: float | None = None  # tests/reference.py's vertex error (STRICT_TOOLS)
    strict_seconds: float = 0.0  # the time the strict measure took (s)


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
    bound_given: float | None = None  # the --max-error (-rel) given (the tools at a peer's error)
    reported: float | None = None  # gltf-framecull: the max vertex error it reports
    bound: float | None = None  # gltf-framecull: the bound it reports (scene units)

    @property
    def error(self) -> float | None:
        return None if self.measured is None else self.measured.error


def read_report(row: Row) -> None:
    """The error and bound gltf-framecull reports, from the JSON summary (--json) in its
    output; left None when there is none."""
    text = row.process.output if row.process else ""
    found = re.search(r"^\{", text, re.MULTILINE)
    try:
        summary = json.JSONDecoder().raw_decode(text[found.start() :])[0] if found else None
    except ValueError:
        summary = None
    if isinstance(summary, dict):
        row.reported = summary.get("max_vertex_error")
        row.bound = summary.get("error_bound")


def library_error(original: Original, output: Asset) -> float:
    """The project's metric as is (same node and animation order): metrics.vertex_error."""
    return max(
        (
            vertex_error(original.asset, output, i, original.probes).maximum
            for i in original.measured
        ),
        default=0.0,
    )


def strict_error(original: Original, path: Path, notes: list[str]) -> float | None:
    """The error of a same-layout output re-measured by independent code: tests/reference.py's
    `vertex_error` of each animation (through `vertex_errors`, which reads each file once;
    its own decoding, sampling, forward kinematics, morphing and skinning), on every vertex
    of every mesh node, at STRICT_PER_INTERVAL evenly spaced times per frame
    interval of the original (of every original.strict_step-th interval), the largest over
    the measured animations, in scene units. None, with a note, if the reference cannot."""
    try:
        errors = reference.vertex_errors(
            original.path,
            path,
            original.measured,
            per_interval=STRICT_PER_INTERVAL,
            interval_step=original.strict_step,
        )
        return max(errors, default=0.0)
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


def fmt_error(value: float | None, size: float) -> str:
    if value is None:
        return "n/a"
    return f"{value:.3g} ({100 * value / size:.3g}%)"


def pct(part: float, whole: float) -> str:
    return f"{100.0 * part / whole:.1f}%" if whole else "-"
