"""The report's HTML: style sheet, legend, size tables and one section per animation. Every
figure comes in as a data URI; no scripts, no network."""

from __future__ import annotations

import html
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from .figures import BLUE, DARK, GRAY, GREEN, PURPLE, RED

if TYPE_CHECKING:
    from ..results import AnimationReport, Report

CSS = """
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 0;
       color: #1d232a; background: #f3f4f6; }
main { max-width: 1220px; box-sizing: border-box; margin: 0 auto; padding: 22px 26px 60px; }
h1 { font-size: 25px; margin: 0 0 2px; }
h2 { font-size: 18px; margin: 0 0 2px; }
h2 small { font-weight: 400; color: #5b6570; font-size: 14px; }
.sub { color: #5b6570; margin: 0 0 16px; }
.cards { display: flex; gap: 12px; flex-wrap: wrap; margin: 0 0 16px; }
.card { background: #fff; border-radius: 8px; padding: 8px 16px; box-shadow: 0 1px 3px #0002; }
.card b { display: block; font-size: 21px; }
.card span { color: #5b6570; font-size: 13px; }
.tables { display: flex; gap: 18px; flex-wrap: wrap; align-items: flex-start; }
table { border-collapse: collapse; background: #fff; font-size: 14px; }
th, td { padding: 4px 11px; text-align: right; border-bottom: 1px solid #e6e8eb; }
th { background: #eceef1; font-weight: 600; position: sticky; top: 0; }
td:first-child, th:first-child { text-align: left; }
.box { border-radius: 8px; overflow: auto; box-shadow: 0 1px 3px #0002; margin: 0 0 18px;
       max-height: 420px; }
section { background: #fff; border-radius: 8px; padding: 12px 16px; margin: 0 0 16px;
          box-shadow: 0 1px 3px #0002; }
.facts { color: #3c4650; margin: 0 0 6px; font-size: 14px; }
.figures { display: flex; align-items: flex-end; }
figure { margin: 0; min-width: 0; }
figure img { display: block; width: 100%; height: auto; }
.timeline { width: 60.56%; }
.mesh { width: 30.99%; }
.scale { width: 8.45%; aspect-ratio: 96 / 296; }
figcaption { font-size: 13px; color: #3c4650; }
.pair { display: flex; text-align: center; font-size: 13px; }
.pair span { width: 50%; }
.ring { color: #1f5fa8; }
.legend { display: flex; flex-wrap: wrap; gap: 4px 16px; font-size: 13px; color: #3c4650;
          margin: 0 0 10px; padding: 6px 0; position: sticky; top: 0; z-index: 1;
          background: #f3f4f6f0; }
section { scroll-margin-top: 64px; }
.legend i { display: inline-block; width: 22px; height: 0; vertical-align: middle;
            margin-right: 6px; border-top: 2px solid; }
.legend i.dash { border-top-style: dashed; }
.legend i.dot { width: 7px; height: 7px; border: 0; border-radius: 50%; }
.legend i.tick { width: 0; height: 12px; border-top: 0; border-left: 2px solid; }
.legend i.fade { border-color: #c8c8c8; }
.warn { background: #fff4e0; border-left: 4px solid #e69b00; padding: 6px 12px; margin: 0 0 8px; }
a { color: #1f5fa8; }
"""


def _swatch(kind: str, color: str, label: str) -> str:
    style = f"background: {color}" if kind == "dot" else f"border-color: {color}"
    return f'<span><i class="{kind}" style="{style}"></i>{label}</span>'


def legend(bound: bool, ta: bool, td: bool) -> str:
    """The legend of every timeline figure, as HTML (crisp, and drawn once)."""
    items = [
        _swatch("line", BLUE, "largest error over the probe points"),
        _swatch("dot", RED, "worst time (drawn on the right)"),
        _swatch("tick", DARK, "kept frame"),
        _swatch("tick fade", GRAY, "removed frame"),
    ]
    if bound:
        items.append(_swatch("line dash", RED, "error bound"))
    items += [
        _swatch("line", GREEN, "sum of accelerations (eq. 1)"),
        _swatch("line", PURPLE, "deviation (eq. 2)"),
    ]
    if ta:
        items.append(_swatch("line dash", GREEN, "T<sub>a</sub>"))
    if td:
        items.append(_swatch("line dash", PURPLE, "T<sub>d</sub>"))
    items.append("<span>dots: kept frames (up to 150 frames)</span>")
    return f'<div class="legend">{"".join(items)}</div>'


def _share(after: int, before: int) -> str:
    return f"{100.0 * after / before:.1f}%" if before else "-"


def _row(label: str, before: int, after: int) -> str:
    return (
        f"<tr><td>{label}</td><td>{before:,}</td><td>{after:,}</td>"
        f"<td>{_share(after, before)}</td></tr>"
    )


def _mode_text(summary: Report) -> str:
    if summary.error_bound is not None:
        return (
            f"error bound E = {summary.error_bound:.4g} scene units "
            f"({100.0 * summary.error_bound / summary.model_size:.3g}% of the model size "
            f"{summary.model_size:.4g})"
        )
    return "the paper's criteria (thresholds T_a, T_d per animation), no error bound"


def _facts(a: AnimationReport) -> str:
    thresholds = ""
    if a.ta is not None or a.td is not None:
        ta = "-" if a.ta is None else f"{a.ta:.4g}"
        td = "-" if a.td is None else f"{a.td:.4g}"
        thresholds = f" · T<sub>a</sub> {ta}, T<sub>d</sub> {td}"
    return (
        f"frames {a.frames_before} → {a.frames_after} · keys {a.keys_before:,} → "
        f"{a.keys_after:,} ({a.keys}) · largest vertex error {a.max_vertex_error:.4g} "
        f"({100.0 * a.max_vertex_error_rel:.3g}% of the model size) · joint error "
        f"{a.max_joint_error:.4g}{thresholds}"
    )


@dataclass(frozen=True)
class Images:
    """The figures of one animation as data URIs, and what the mesh image shows."""

    timeline: str
    mesh: str | None  # None: no triangles to draw
    kept_frames: int  # frames of the original that are key times of the written animation
    worst_time: float
    mesh_error: float  # largest distance over every vertex at worst_time (scene units)


def _section(a: AnimationReport, images: Images | None, size: float) -> str:
    name = html.escape(a.name)
    head = f'<section class="animation" id="animation-{a.index}" data-index="{a.index}"'
    small = "" if a.name == f"animation {a.index}" else f" <small>animation {a.index}</small>"
    title = f"<h2>{name}{small}</h2>"
    if a.status != "culled" or images is None:
        note = html.escape(a.note or "nothing to measure")
        facts = f'<p class="facts">unchanged: {note}</p>'
        return f'{head} data-status="{a.status}">{title}{facts}</section>'
    data = (
        f' data-status="culled" data-frames-before="{a.frames_before}"'
        f' data-frames-after="{a.frames_after}" data-keys-before="{a.keys_before}"'
        f' data-keys-after="{a.keys_after}" data-max-vertex-error="{a.max_vertex_error!r}"'
        f' data-worst-time="{images.worst_time!r}" data-kept-frames="{images.kept_frames}"'
    )
    error = images.mesh_error
    mesh = (
        f'<figure class="mesh"><figcaption>Front view at the worst time, t = '
        f"{images.worst_time:.4g} s<br>largest vertex distance {error:.3g} "
        f"({100.0 * error / size:.2g}%)</figcaption>"
        '<div class="pair"><span>original</span><span>result, <b class="ring">○</b> '
        "farthest vertex</span></div>"
        f'<img alt="{name}: the original and the result at the worst time, coloured by '
        f'vertex error" src="{images.mesh}"></figure>'
        '<div class="scale" role="img" aria-label="colour scale of the vertex error"></div>'
        if images.mesh
        else '<figure class="mesh"><figcaption>No animated mesh to draw: the error is that '
        "of the nodes' virtual points.</figcaption></figure>"
    )
    return (
        f'{head}{data}>{title}<p class="facts">{_facts(a)}</p><div class="figures">'
        f'<figure class="timeline"><img alt="{name}: error, kept frames and the paper\'s '
        f'scores over time" src="{images.timeline}"></figure>{mesh}</div></section>'
    )


def _animation_rows(summary: Report) -> str:
    """The rows of the animation table: one per animation, linked to its section."""
    return "".join(
        f'<tr><td><a href="#animation-{a.index}">{html.escape(a.name)}</a></td>'
        + (
            f"<td>{a.frames_before} → {a.frames_after}</td>"
            f"<td>{a.keys_before:,} → {a.keys_after:,}</td>"
            f"<td>{a.max_vertex_error:.4g}</td><td>{100.0 * a.max_vertex_error_rel:.3g}%</td>"
            f"<td>{a.keys}</td>"
            if a.status == "culled"
            else '<td colspan="5">unchanged</td>'
        )
        + "</tr>"
        for a in summary.animations
    )


def _decimation(summary: Report) -> tuple[str, str]:
    """The size table's triangle row and the note on the images, if the meshes were
    decimated (empty strings otherwise)."""
    triangles, decimated = "", ""
    if getattr(summary, "triangles_before", 0):  # the mesh decimation's counts
        triangles = _row("triangles", summary.triangles_before, summary.triangles_after)
        if summary.triangles_after != summary.triangles_before:
            decimated = (
                " The meshes were decimated: both images draw the original's mesh, posed by"
                " each file's animation, so they show the animation's error."
            )
    return triangles, decimated


def render_html(summary: Report, images: dict[int, Images], scale: str) -> str:
    """The page: headline numbers, size table, animation list, one section per animation."""
    culled = [a for a in summary.animations if a.status == "culled"]
    keys = (sum(a.keys_before for a in culled), sum(a.keys_after for a in culled))
    frames = (sum(a.frames_before for a in culled), sum(a.frames_after for a in culled))
    rows = _animation_rows(summary)
    warnings = "".join(f'<p class="warn">{html.escape(w)}</p>' for w in summary.warnings)
    size = summary.model_size
    sections = "".join(_section(a, images.get(a.index), size) for a in summary.animations)
    css = CSS + (
        f'.scale {{ background: url("{scale}") left bottom / 100% auto no-repeat; }}'
        if scale
        else ""
    )
    key = (
        legend(
            summary.error_bound is not None,
            any(a.ta is not None for a in culled),
            any(a.td is not None for a in culled),
        )
        if images
        else ""
    )
    source, output = html.escape(Path(summary.input).name), html.escape(Path(summary.output).name)
    triangles, decimated = _decimation(summary)
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>gltf-framecull report: {source}</title>
<style>{css}</style></head>
<body><main>
<h1>{source} → {output}</h1>
<p class="sub">gltf-framecull · {_mode_text(summary)} · errors of the written file against the
original, at every frame and midpoint</p>
<div class="cards">
<div class="card"><b>{_share(summary.animation_bytes_after, summary.animation_bytes_before)}</b>
<span>animation bytes kept</span></div>
<div class="card"><b>{_share(keys[1], keys[0])}</b><span>keys kept</span></div>
<div class="card"><b>{summary.max_vertex_error:.4g}</b><span>largest vertex error
({100.0 * summary.max_vertex_error_rel:.3g}% of the model size)</span></div>
<div class="card"><b>{len(culled)} of {len(summary.animations)}</b><span>animations
culled</span></div>
<div class="card"><b>{summary.seconds:.2f} s</b><span>run time</span></div>
</div>
{warnings}
<div class="tables">
<div class="box"><table class="sizes">
<tr><th>size</th><th>before</th><th>after</th><th>after / before</th></tr>
{_row("file bytes", summary.file_bytes_before, summary.file_bytes_after)}
{_row("animation bytes", summary.animation_bytes_before, summary.animation_bytes_after)}
{_row("keys", *keys)}
{_row("frames", *frames)}
{triangles}
</table></div>
<div class="box"><table class="animations"><tr><th>animation</th><th>frames</th>
<th>keys</th><th>vertex error</th><th>% of model</th><th>keys chosen</th></tr>
{rows}
</table></div>
</div>
<p class="sub">The error bound covers all {summary.vertices_covered:,} vertices (through
{summary.probe_points:,} points: joint hull points, morphing vertices and
{summary.virtual_points:,} virtual points on bare nodes). The images draw every vertex of
the animated meshes at each animation's worst time, seen from the front (+Z), all in one
colour scale.{decimated}</p>
{key}
{sections}
</main></body></html>
"""
