"""The visual report of one `cull` run: one self-contained HTML page.

For every animation: the error of the written file at every frame and midpoint with the
bound, the kept frames on the timeline, the paper's scores per frame (sum of accelerations,
eq. 1, and their deviation, eq. 2) with T_a / T_d, and the worst time drawn as the animated
meshes seen from the front (+Z, glTF's front), the original next to the result coloured by
vertex error (after the paper's Fig. 5/6). Plus the size table.

A pure consumer of the pipeline: sampling, FK and skinning are the project's own
(`animation`, `skeleton`, `probes`). Figures are drawn with matplotlib's Agg canvas (no
pyplot, no global state), built once per page and updated per animation (creating axes
costs more than drawing them), and embedded as base64 palette-PNG data URIs. Legends and
titles of the mesh images are HTML. No scripts, no network.
"""

from __future__ import annotations

import base64
import html
import io
import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

try:
    import matplotlib
    from matplotlib.artist import Artist
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.cm import ScalarMappable
    from matplotlib.collections import LineCollection
    from matplotlib.colors import LinearSegmentedColormap, Normalize
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator, NullLocator
    from matplotlib.transforms import blended_transform_factory
    from PIL import Image
except ImportError as exc:  # pragma: no cover - only without the `report` extra
    raise ImportError("the HTML report needs matplotlib: install gltf-framecull[report]") from exc

from ..anim.pose import node_parents, world_matrices
from ..anim.sample import channels, frame_grid, local_transforms, read_samplers, rest_transforms
from ..gltf.accessors import read_accessor
from ..gltf.document import Asset, atomic_write
from ..measure.metrics import PointError
from ..measure.probes import Probes, build_probes, probe_positions

if TYPE_CHECKING:
    from ..pipeline import AnimationPlan, AnimationReport, Report

DPI = 80
# 688 + 352 + 96 = 1136 px: the figures are shown 1:1 in a 1280 px wide window
TIMELINE_INCHES, MESH_INCHES, SCALE_INCHES = (8.6, 4.0), (4.4, 3.7), (1.2, 3.7)
PLOT_COLORS, MESH_COLORS = 24, 64  # palette PNGs: a third of the bytes of RGB
ERROR_COLORS = ["#d9d9d9", "#fee08b", "#fdae61", "#f46d43", "#d73027", "#7f0000"]
ERROR_CMAP = LinearSegmentedColormap.from_list("vertex error", ERROR_COLORS)
LIGHT = np.array([-0.35, 0.55, 1.0]) / np.linalg.norm([-0.35, 0.55, 1.0])  # from the viewer
MARKERS_UP_TO = 150  # frames: the score curves get a dot per kept frame up to this many
ALL_VERTICES = 1 << 62  # a probe budget no asset reaches: every vertex is a probe
BLUE, RED, GREEN, PURPLE = "#1f5fa8", "#c0392b", "#2e8b57", "#7d3c98"
GRAY, DARK = "#c8c8c8", "#222222"
STYLE = {
    "font.size": 10,
    "axes.titlesize": 10,
    "axes.labelsize": 9.5,
    "xtick.labelsize": 8.5,
    "ytick.labelsize": 8.5,
    "legend.fontsize": 8.5,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.grid": True,
    "axes.grid.axis": "y",  # vertical lines would double the PNG's bytes
    "grid.color": "#c8cdd5",  # dark enough to keep its own entry in a 24-colour palette
    "grid.linewidth": 0.6,
    "path.simplify": True,
    "text.hinting": "no_hinting",  # a quarter less time per text, no visible difference here
}


# ----------------------------------------------------------------------------- meshes


@dataclass(frozen=True)
class MeshView:
    """Every vertex of the animated meshes as probes (no subsampling, no virtual points),
    their triangles [T, 3] indexing the rows of `probe_positions(probes, ...)`, and the
    primitive each run of rows comes from: parts[i] = (node, primitive index, vertices)."""

    probes: Probes
    triangles: np.ndarray
    parts: tuple[tuple[int, int, int], ...]


def _primitive_triangles(asset: Asset, primitive: dict[str, Any], count: int) -> np.ndarray:
    """Triangles [T, 3] of a TRIANGLES, TRIANGLE_STRIP or TRIANGLE_FAN primitive of `count`
    vertices (none for points and lines)."""
    if "indices" in primitive:
        indices = read_accessor(asset, primitive["indices"], raw=True).ravel().astype(np.int64)
    else:
        indices = np.arange(count)
    mode = primitive.get("mode", 4)
    if mode == 4:
        triangles = indices[: indices.size // 3 * 3].reshape(-1, 3)
    elif mode in (5, 6) and indices.size >= 3:
        i = np.arange(indices.size - 2)
        first = indices[i] if mode == 5 else np.full(i.size, indices[0])
        triangles = np.stack([first, indices[i + 1], indices[i + 2]], axis=1)
    else:
        return np.zeros((0, 3), np.int64)
    return triangles[(triangles < count).all(axis=1)]


def mesh_view(asset: Asset, model_size: float) -> MeshView:
    """The animated meshes of `asset` in full: skinned ones, and rigid ones under animated
    nodes (the meshes `build_probes` measures, without its subsampling)."""
    rest = world_matrices(asset, rest_transforms(asset.gltf), node_parents(asset))[0]
    probes = build_probes(asset, rest, model_size, budget=ALL_VERTICES)
    probes = replace(
        probes, virtual_nodes=np.zeros(0, np.int64), virtual_offsets=np.zeros((0, 4, 3))
    )
    triangles, parts, start = [], [], 0
    for points in probes.static_meshes() + probes.morphed_meshes():  # probe_positions' order
        count, index = points.positions.shape[0], points.primitive
        spec = asset.gltf["meshes"][points.mesh]["primitives"][index]
        triangles.append(_primitive_triangles(asset, spec, count) + start)
        parts.append((points.node, index, count))
        start += count
    tris = np.concatenate(triangles) if triangles else np.zeros((0, 3), np.int64)
    return MeshView(probes, tris, tuple(parts))


def meshes_at(view: MeshView, asset: Asset, times: dict[int, float]) -> dict[int, np.ndarray]:
    """World positions [V, 3] of every vertex of `view` at one time per animation
    ({animation index: t in s}) of `asset`: the project's sampler, FK and skinning, as in
    metrics. Without morphing meshes, all animations are skinned in one product."""
    parents, worlds, weights = node_parents(asset), [], []
    for index, t in times.items():
        animation = asset.gltf["animations"][index]
        local = local_transforms(
            asset.gltf, read_samplers(asset, animation), channels(animation), np.array([t])
        )
        worlds.append(world_matrices(asset, local, parents))
        weights.append(local.weights)
    if not worlds:
        return {}
    if view.probes.morphed_meshes():
        positions = [
            probe_positions(view.probes, w, m)[0] for w, m in zip(worlds, weights, strict=True)
        ]
    else:
        positions = list(probe_positions(view.probes, np.concatenate(worlds), {}))
    return dict(zip(times, positions, strict=True))


def front_view(points: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, ...]:
    """The mesh seen from +Z (orthographic onto X/Y), far triangles first (painter's
    order): corners [T, 3, 2], Lambert light per corner [T, 3] from smooth vertex normals
    (two-sided), and the order [T] of the triangles drawn."""
    corners = points[triangles]  # [T, 3, 3]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    corner_of = triangles.ravel()  # each vertex's normal: the sum over its triangles
    vertex_normals = np.stack(
        [
            np.bincount(corner_of, np.repeat(normals[:, c], 3), minlength=points.shape[0])
            for c in range(3)
        ],
        axis=1,
    ).astype(float)
    length = np.linalg.norm(vertex_normals, axis=1, keepdims=True)
    vertex_normals /= np.where(length > 0, length, 1.0)
    light = np.abs(vertex_normals @ LIGHT)[triangles]  # [T, 3]
    order = np.argsort(corners[:, :, 2].mean(axis=1), kind="stable")
    return corners[order, :, :2], light[order], order


def shading(light: np.ndarray) -> np.ndarray:
    """Brightness factor of a colour under Lambert light in [0, 1]: ambient plus diffuse."""
    return 0.38 + 0.62 * light


class Triangles(Artist):
    """Triangles [T, 3, 2] with colours per corner [T, 3, 4], drawn in the given order in
    one renderer call (Gouraud shading): fast enough for every vertex of a character."""

    def __init__(self) -> None:
        super().__init__()
        self.corners = np.zeros((0, 3, 2))
        self.colors = np.zeros((0, 3, 4))

    def set_triangles(self, corners: np.ndarray, colors: np.ndarray) -> None:
        self.corners, self.colors = corners, colors
        self.stale = True

    def draw(self, renderer: Any) -> None:
        if not self.get_visible() or not self.corners.size:
            return
        gc = renderer.new_gc()
        renderer.draw_gouraud_triangles(gc, self.corners, self.colors, self.get_transform())
        gc.restore()
        self.stale = False


# ----------------------------------------------------------------------------- figures


def _png(canvas: FigureCanvasAgg, colors: int | None) -> bytes:
    """The canvas drawn and encoded as PNG: a palette of `colors` colours (None: RGB)."""
    canvas.draw()
    image = Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3])
    if colors:
        image = image.quantize(colors, method=Image.Quantize.FASTOCTREE)
        palette = np.array(image.getpalette(), np.uint8).reshape(-1, 3)
        palette[(palette >= 246).all(axis=1)] = 255  # the averaged background white is white
        image.putpalette(palette.ravel().tolist())
    buffer = io.BytesIO()
    image.save(buffer, "PNG")
    return buffer.getvalue()


def _data_uri(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


@dataclass(frozen=True)
class AnimationView:
    """What one animation's figures show. Times in s; errors and scores in scene units."""

    error: PointError  # at the evaluation times (every frame and midpoint)
    frames: np.ndarray  # [F] the original frame times
    kept: np.ndarray  # [F] bool: the frame is a key time of the written animation
    sums: np.ndarray | None  # [F] sum of accelerations (eq. 1), NaN at the ends
    deviations: np.ndarray | None  # [F] deviation of the accelerations (eq. 2)
    ta: float | None
    td: float | None

    @property
    def worst_time(self) -> float:
        return float(self.error.times[int(np.argmax(self.error.per_time))])


def _nice_top(value: float) -> float:
    return value * 1.15 if value > 0 else 1.0


class TimelineFigure:
    """Over the clip's time: the error with the bound and the kept frames (a rug below the
    curve), then the paper's two scores per frame (log scale) with T_a and T_d. The legend
    is the page's (`legend`): text is what costs time when 76 clips are drawn."""

    def __init__(self, bound: float | None) -> None:
        self.bound = bound
        self.figure = Figure(figsize=TIMELINE_INCHES, dpi=DPI, facecolor="white")
        self.canvas = FigureCanvasAgg(self.figure)
        self.ax_error = self.figure.add_axes((0.095, 0.53, 0.875, 0.41))
        self.ax_score = self.figure.add_axes((0.095, 0.125, 0.875, 0.31))
        ax = self.ax_error
        (self.error_line,) = ax.plot([], [], color=BLUE, lw=1.1)
        self.bound_line = ax.axhline(bound or 0.0, color=RED, ls="--", lw=1.1)
        self.bound_line.set_visible(bound is not None)
        (self.worst,) = ax.plot([], [], "o", color=RED, ms=5)
        ax.axhline(0.0, color="#888888", lw=0.6)
        self.removed = ax.add_collection(LineCollection([], colors=GRAY, lw=0.8))
        self.kept = ax.add_collection(LineCollection([], colors=DARK, lw=1.0))
        self.rug_label = ax.text(
            -0.008,
            0.0,
            "kept",
            ha="right",
            va="center",
            fontsize=8.5,
            color=DARK,
            transform=blended_transform_factory(ax.transAxes, ax.transData),
        )
        ax.set_title("vertex error at every frame and midpoint", loc="left", y=1.0, pad=4)
        ax.set_ylabel("scene units")
        ax.yaxis.set_label_coords(-0.075, 0.6)
        ax.xaxis.set_major_locator(NullLocator())  # the rug marks the frames; time below
        ax = self.ax_score
        ax.set_yscale("log")
        self.scores = []
        for color in (GREEN, PURPLE):
            (line,) = ax.plot([], [], color=color, lw=1.0)
            (dots,) = ax.plot([], [], "o", color=color, ms=2.6)
            threshold = ax.axhline(1.0, color=color, ls="--", lw=1.1)
            self.scores.append((line, dots, threshold))
        ax.set_title(
            "the paper's scores per frame: sum of accelerations (eq. 1), deviation (eq. 2)",
            loc="left",
            y=1.0,
            pad=4,
        )
        ax.yaxis.set_major_locator(LogLocator(numticks=5))
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.yaxis.set_minor_locator(NullLocator())
        ax.set_ylabel("scene units")
        ax.yaxis.set_label_coords(-0.075, 0.5)
        ax.set_xlabel("time (s)")
        ax.xaxis.set_label_coords(0.5, -0.2)
        ax.xaxis.set_major_locator(MaxNLocator(8))

    def render(self, view: AnimationView) -> bytes:
        times, per_time = view.error.times, view.error.per_time
        self.error_line.set_data(times, per_time)
        worst = float(per_time.max(initial=0.0))
        self.worst.set_data([view.worst_time], [worst])
        self.worst.set_visible(worst > 0)
        top = _nice_top(max(worst, self.bound or 0.0))
        ax = self.ax_error
        ax.set_ylim(-0.16 * top, top)
        ax.set_yticks([v for v in MaxNLocator(4).tick_values(0.0, top) if 0 <= v <= top])
        span = max(float(view.frames[-1] - view.frames[0]), 1e-6)
        for each in (ax, self.ax_score):  # one time axis (not shared: no ticks up here)
            each.set_xlim(view.frames[0] - 0.01 * span, view.frames[-1] + 0.01 * span)
        segments = np.zeros((view.frames.size, 2, 2))
        segments[:, :, 0] = view.frames[:, None]
        segments[:, 0, 1], segments[:, 1, 1] = -0.14 * top, -0.03 * top
        self.kept.set_segments(segments[view.kept])
        self.removed.set_segments(segments[~view.kept])
        self.rug_label.set_y(-0.085 * top)
        markers = view.frames.size <= MARKERS_UP_TO
        positive = []
        for (line, dots, threshold_line), scores, threshold in zip(
            self.scores, (view.sums, view.deviations), (view.ta, view.td), strict=True
        ):
            values = np.full(view.frames.size, np.nan) if scores is None else scores
            positive.append(values[np.isfinite(values) & (values > 0)])
            shown = threshold is not None and threshold > 0
            threshold_line.set_visible(shown)
            if shown:
                positive.append(np.array([threshold]))
                threshold_line.set_ydata([threshold, threshold])
            line.set_data(view.frames, values)
            dots.set_data(view.frames[view.kept], values[view.kept])
            dots.set_visible(markers)
        every = np.concatenate(positive)
        high = float(every.max(initial=1.0))
        floor = max(float(every.min(initial=high)), high * 1e-4) / 1.6
        self.ax_score.set_ylim(floor, high * 1.6)
        for line, dots, _ in self.scores:  # a zero score (no acceleration) sits on the floor
            for artist in (line, dots):
                y = np.asarray(artist.get_ydata(), float)  # NaN at the ends: no score
                artist.set_ydata(np.where(np.isnan(y) | (y > 0), y, floor))
        return _png(self.canvas, PLOT_COLORS)


class MeshFigure:
    """The worst time from the front: original (neutral grey) | result coloured by the
    vertex error. Titles are the page's (no text in the image)."""

    def __init__(self, vmax: float) -> None:
        self.norm = Normalize(0.0, vmax if vmax > 0 else 1.0)
        self.figure = Figure(figsize=MESH_INCHES, dpi=DPI, facecolor="white")
        self.canvas = FigureCanvasAgg(self.figure)
        self.axes, self.meshes = [], []
        box = (0.48, 0.98)  # of the figure
        self.box_aspect = box[1] * MESH_INCHES[1] / (box[0] * MESH_INCHES[0])  # height / width
        for k in range(2):
            ax = self.figure.add_axes((0.01 + 0.5 * k, 0.01, *box))
            ax.set_axis_off()
            mesh = Triangles()
            mesh.set_transform(ax.transData)
            ax.add_artist(mesh)
            self.axes.append(ax)
            self.meshes.append(mesh)
        # a ring around the vertex with the largest distance, drawn over the mesh: it may be
        # hidden from the front (a tail, a back)
        (self.worst,) = self.axes[1].plot(
            [], [], "o", ms=13, mfc="none", mec="#1f5fa8", mew=2.0, zorder=3, clip_on=False
        )

    def render(self, original: np.ndarray, result: np.ndarray, triangles: np.ndarray) -> bytes:
        """original, result: [V, 3] every vertex at the same time; triangles [T, 3]."""
        vertex_error = np.linalg.norm(result - original, axis=1)
        corners, light, _ = front_view(original, triangles)
        grey = np.broadcast_to(ERROR_CMAP(0.0), (*light.shape, 4)).copy()
        grey[..., :3] *= shading(light)[..., None]
        self.meshes[0].set_triangles(corners, grey)
        corners, light, order = front_view(result, triangles)
        colors = ERROR_CMAP(self.norm(vertex_error[triangles[order]]))  # [T, 3, 4]
        colors[..., :3] *= shading(light)[..., None]
        self.meshes[1].set_triangles(corners, colors)
        worst = int(np.argmax(vertex_error)) if vertex_error.size else 0
        self.worst.set_data(result[worst : worst + 1, 0], result[worst : worst + 1, 1])
        self.worst.set_visible(bool(vertex_error.size) and vertex_error[worst] > 0)
        both = np.concatenate([original, result])[:, :2] if original.size else np.zeros((1, 2))
        low, high = both.min(axis=0), both.max(axis=0)
        centre, half = (low + high) / 2, np.maximum((high - low) / 2 * 1.03, 1e-9)
        half = np.maximum(half, half[::-1] * np.array([1 / self.box_aspect, self.box_aspect]))
        for ax in self.axes:  # equal scale on X and Y, the model centred in the box
            ax.set_xlim(centre[0] - half[0], centre[0] + half[0])
            ax.set_ylim(centre[1] - half[1], centre[1] + half[1])
        return _png(self.canvas, MESH_COLORS)


def colour_scale(vmax: float, size: float) -> bytes:
    """The colour bar of the error images: % of the model size on the left, scene units on
    the right. One image for the page: every mesh image uses this scale."""
    figure = Figure(figsize=SCALE_INCHES, dpi=DPI, facecolor="white")
    canvas = FigureCanvasAgg(figure)
    ax = figure.add_axes((0.4, 0.03, 0.17, 0.84))
    norm = Normalize(0.0, vmax if vmax > 0 else 1.0)
    bar = figure.colorbar(ScalarMappable(norm=norm, cmap=ERROR_CMAP), cax=ax, extend="max")
    bar.ax.tick_params(labelsize=8)
    bar.ax.yaxis.set_major_locator(MaxNLocator(6))
    left = ax.secondary_yaxis(
        "left", functions=(lambda e: 100 * e / size, lambda p: p * size / 100)
    )
    left.tick_params(labelsize=8)
    figure.text(0.5, 0.995, "vertex error", ha="center", va="top", fontsize=9)
    figure.text(0.33, 0.935, "% of\nmodel", ha="right", va="top", fontsize=8, color="#444444")
    figure.text(0.64, 0.935, "scene\nunits", ha="left", va="top", fontsize=8, color="#444444")
    return _png(canvas, None)


# ----------------------------------------------------------------------------- HTML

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


def render_html(summary: Report, images: dict[int, Images], scale: str) -> str:
    """The page: headline numbers, size table, animation list, one section per animation."""
    culled = [a for a in summary.animations if a.status == "culled"]
    keys = (sum(a.keys_before for a in culled), sum(a.keys_after for a in culled))
    frames = (sum(a.frames_before for a in culled), sum(a.frames_after for a in culled))
    rows = "".join(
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
    stride = summary.probe_stride
    sampled = "every vertex" if stride == 1 else f"one vertex in {stride}"
    triangles, decimated = "", ""
    if getattr(summary, "triangles_before", 0):  # the mesh decimation's counts
        triangles = _row("triangles", summary.triangles_before, summary.triangles_after)
        if summary.triangles_after != summary.triangles_before:
            decimated = (
                " The meshes were decimated: both images draw the original's mesh, posed by"
                " each file's animation, so they show the animation's error."
            )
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
<p class="sub">Errors are measured on {summary.probe_points:,} probe points ({sampled}
and virtual points on bones). The images draw every vertex of
the animated meshes at each animation's worst time, seen from the front (+Z), all in one
colour scale.{decimated}</p>
{key}
{sections}
</main></body></html>
"""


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
