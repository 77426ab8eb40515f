"""The report's figures, drawn with matplotlib's Agg canvas (no pyplot, no global state):
the timeline of one animation, the front view of the meshes coloured by vertex error and
the colour scale, each encoded as a (palette) PNG. Built once per page and updated per
animation: creating axes costs more than drawing them.
"""

from __future__ import annotations

import base64
import io
from dataclasses import dataclass
from typing import Any

import numpy as np

try:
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

from ..measure.metrics import PointError
from .views import front_view, shading

DPI = 80
# 688 + 352 + 96 = 1136 px: the figures are shown 1:1 in a 1280 px wide window
TIMELINE_INCHES, MESH_INCHES, SCALE_INCHES = (8.6, 4.0), (4.4, 3.7), (1.2, 3.7)
PLOT_COLORS, MESH_COLORS = 24, 64  # palette PNGs: a third of the bytes of RGB
ERROR_COLORS = ["#d9d9d9", "#fee08b", "#fdae61", "#f46d43", "#d73027", "#7f0000"]
ERROR_CMAP = LinearSegmentedColormap.from_list("vertex error", ERROR_COLORS)
MARKERS_UP_TO = 150  # frames: the score curves get a dot per kept frame up to this many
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


@dataclass(frozen=True, eq=False)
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
