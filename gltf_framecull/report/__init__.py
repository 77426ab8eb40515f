"""The visual report of one `cull` run: one self-contained HTML page.

For every animation: the error of the written file at every frame and midpoint with the
bound, the kept frames on the timeline, the paper's scores per frame (sum of accelerations,
eq. 1, and their deviation, eq. 2) with T_a / T_d, and the worst time drawn as the animated
meshes seen from the front (+Z, glTF's front), the original next to the result coloured by
vertex error (after the paper's Fig. 5/6). Plus the size table.

A pure consumer of the pipeline: sampling, FK and skinning are the project's own
(`anim.sample`, `anim.pose`, `measure.probes`). Figures are drawn with matplotlib's Agg
canvas (no pyplot, no global state), built once per page and updated per animation
(creating axes costs more than drawing them), and embedded as base64 palette-PNG data
URIs. Legends and titles of the mesh images are HTML. No scripts, no network.

views: the meshes posed at a time; figures: the matplotlib images; page: the HTML.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

try:
    import matplotlib
except ImportError as exc:  # pragma: no cover - only without the `report` extra
    raise ImportError("the HTML report needs matplotlib: install gltf-framecull[report]") from exc

from ..anim.sample import frame_grid, read_samplers
from ..gltf.document import Asset, atomic_write
from ..measure.metrics import PointError
from .figures import STYLE, AnimationView, MeshFigure, TimelineFigure, _data_uri, colour_scale
from .page import Images, render_html
from .views import mesh_view, meshes_at

if TYPE_CHECKING:
    from ..plan.state import AnimationPlan
    from ..results import Report

__all__ = ["write_report"]


def _kept_frames(result: Asset, plan: AnimationPlan) -> np.ndarray:
    """[F] bool: the original frames that are key times of the written animation."""
    written = result.gltf["animations"][plan.index]
    times = frame_grid([s.times for s in read_samplers(result, written).values()])
    frames = plan.frames
    if frames.size < 2:
        return np.ones(frames.size, bool)
    after = np.clip(np.searchsorted(frames, times), 1, frames.size - 1)
    before = after - 1  # each key time's nearest frame (float32 storage may move it)
    kept = np.zeros(frames.size, bool)
    kept[np.where(times - frames[before] <= frames[after] - times, before, after)] = True
    return kept


def write_report(
    path: str | os.PathLike[str],
    summary: Report,
    original: Asset,
    result: Asset,
    plans: Sequence[AnimationPlan],
    errors: dict[int, PointError],
) -> None:
    """Write the HTML report of a run (atomically). `result` is the written file read back;
    `errors` the vertex error of each planned animation (metrics.vertex_error)."""
    names = {a.index: a for a in summary.animations}
    views = {
        p.index: AnimationView(
            errors[p.index],
            p.frames,
            _kept_frames(result, p),
            p.sums,
            p.deviations,
            names[p.index].ta,
            names[p.index].td,
        )
        for p in plans
        if names[p.index].status == "culled" and errors[p.index].times.size
    }
    images: dict[int, Images] = {}
    scale = ""
    if views:
        bound, size = summary.error_bound, summary.model_size
        vmax = bound if bound is not None else summary.max_vertex_error
        view = mesh_view(original, size)
        worst = {i: v.worst_time for i, v in views.items()}
        before, after = meshes_at(view, original, worst), meshes_at(view, result, worst)
        with matplotlib.rc_context(STYLE):
            timeline, meshes = TimelineFigure(bound), MeshFigure(vmax)
            scale = _data_uri(colour_scale(vmax, size))
            for index, animation in views.items():
                images[index] = Images(
                    _data_uri(timeline.render(animation)),
                    _data_uri(meshes.render(before[index], after[index], view.triangles))
                    if view.triangles.size
                    else None,
                    int(animation.kept.sum()),
                    worst[index],
                    float(np.linalg.norm(after[index] - before[index], axis=1).max(initial=0.0)),
                )
    atomic_write({Path(path): render_html(summary, images, scale).encode("utf-8")})
