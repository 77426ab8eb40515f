"""What a run reports: one `Report` per file, one `AnimationReport` per animation, one
`PrimitiveReport` per decimated primitive, one `FileResult` per file of a batch.

Each is filled once, by the stage that owns it. `Report.to_dict()` is the `--json` object
(docs/json.md lists its keys). Errors are in scene units unless named `_rel` (a fraction of
the model's rest bounding-box diagonal).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from enum import StrEnum
from typing import Any


class AnimationStatus(StrEnum):
    CULLED = "culled"
    UNCHANGED = "unchanged"


class RunStatus(StrEnum):
    PROCESSED = "processed"
    ALREADY = "already processed"  # passed through unchanged (gltf/record.py)


class FileStatus(StrEnum):
    """cull_many: PROCESSED, ALREADY or FAILED; check_many: UP_TO_DATE, WOULD_CHANGE or
    FAILED."""

    PROCESSED = "processed"
    ALREADY = "already processed"
    FAILED = "failed"
    UP_TO_DATE = "up to date"
    WOULD_CHANGE = "would change"


class PrimitiveStatus(StrEnum):
    DECIMATED = "decimated"
    UNCHANGED = "unchanged"


@dataclass
class AnimationReport:
    """What happened to one animation. Errors, T_a and T_d in scene units."""

    index: int
    name: str
    status: AnimationStatus
    frames_before: int
    frames_after: int
    keys_before: int
    keys_after: int
    max_joint_error: float = 0.0
    max_vertex_error: float = 0.0
    max_vertex_error_rel: float = 0.0
    ta: float | None = None
    td: float | None = None
    removed_by_sum: int = 0
    removed_by_deviation: int = 0
    keys: str = ""  # "shared" or "per-channel": how the kept keys were chosen
    note: str = ""


@dataclass
class PrimitiveReport:
    """What decimation did to one primitive. deviation: the two-sided surface distance
    (mesh.deviation) at rest and for every morph target at full weight, the largest, in the
    mesh's own units (scene units unless its node scales it); deviation_rel: that distance
    over the primitive's bounding-box diagonal; posed_deviation_rel: for a skinned primitive,
    the largest at the animated poses, over the posed primitive's diagonal."""

    mesh: int
    primitive: int
    name: str
    status: PrimitiveStatus
    triangles_before: int
    triangles_after: int
    vertices_before: int
    vertices_after: int
    deviation: float = 0.0
    deviation_rel: float = 0.0
    posed_deviation_rel: float | None = None  # skinned: largest at the animated poses
    note: str = ""


@dataclass
class Report:
    """Summary of one run; `to_dict()` is the CLI's `--json` object.

    `transform` reports the document it returns (`output` None, `file_bytes_after` the
    bytes of that document as a GLB); `cull` reports the files it wrote (`output` the path,
    `file_bytes_after` the bytes written, external buffer included)."""

    input: str
    output: str | None
    file_bytes_before: int
    file_bytes_after: int
    animation_bytes_before: int
    animation_bytes_after: int
    max_joint_error: float
    max_vertex_error: float = 0.0
    max_vertex_error_rel: float = 0.0
    model_size: float = 0.0
    error_bound: float | None = None
    probe_points: int = 0  # points evaluated: hull points, morphing vertices, virtual points
    probe_stride: int = 1  # 1: no vertex is left out (kept for readers of older reports)
    vertices_covered: int = 0  # real vertices whose error the bound covers (measure/cover.py)
    virtual_points: int = 0  # points of bare nodes, which have no geometry to measure
    animations: list[AnimationReport] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    seconds: float = 0.0
    status: RunStatus = RunStatus.PROCESSED
    settings: dict[str, Any] = field(default_factory=dict)  # the record written
    triangles_before: int = 0  # every primitive of every mesh
    triangles_after: int = 0
    primitives: list[PrimitiveReport] = field(default_factory=list)  # with decimate options

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class FileResult:
    """The outcome for one file of a batch. `report` is `Report.to_dict()` when the file
    was processed or passed through."""

    input: str
    output: str
    status: FileStatus
    error: str = ""  # failed: one line naming the file and the problem
    reason: str = ""  # check_many: why the file would change
    report: dict[str, Any] | None = None
    seconds: float = 0.0
    internal: bool = False  # failed by a bug of the tool (exit 3), not by bad input
    trace: str = ""  # internal: the traceback, as text (made in the worker; `--debug`)

    @property
    def ok(self) -> bool:
        return self.status != FileStatus.FAILED

    def to_dict(self) -> dict[str, Any]:
        """The per-file object of the CLI's `--json`: the report's keys, or the error."""
        if self.report is not None:
            return {**self.report, "status": self.status}
        return {k: v for k, v in asdict(self).items() if k not in ("report", "trace")}
