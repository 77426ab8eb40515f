"""The HTML report (`--report`, report/): self-contained, one section per animation with
the run's numbers, every vertex posed as the independent reference poses it, the paper's
scores as eq. 1 / eq. 2 give them, and a page that headless Chromium renders."""

from __future__ import annotations

import base64
import io
import shutil
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from conftest import REAL_ASSETS
from reference import Reference, vertex_positions

from gltf_framecull import cull
from gltf_framecull.gltf.document import read_asset

report = pytest.importorskip("gltf_framecull.report", reason="matplotlib is not installed")
figures = pytest.importorskip("gltf_framecull.report.figures")
views = pytest.importorskip("gltf_framecull.report.views")
Image = pytest.importorskip("PIL.Image", reason="Pillow is not installed")

CESIUM = [p for p in REAL_ASSETS if p.id in ("CesiumMan.glb", "missing")]


class Page(HTMLParser):
    """Every start tag with its attributes, and the text of <style>."""

    def __init__(self, text: str) -> None:
        super().__init__()
        self.tags: list[tuple[str, dict[str, str]]] = []
        self.style, self._in_style = "", False
        self.feed(text)

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append((tag, {k: v or "" for k, v in attrs}))
        self._in_style = tag == "style"

    def handle_endtag(self, tag: str) -> None:
        self._in_style = False if tag == "style" else self._in_style

    def handle_data(self, data: str) -> None:
        if self._in_style:
            self.style += data

    def all(self, tag: str) -> list[dict[str, str]]:
        return [attrs for name, attrs in self.tags if name == tag]


def decode_image(uri: str) -> Image.Image:
    """A data: URI as an image; fails unless it is a PNG that decodes."""
    assert uri.startswith("data:image/png;base64,"), uri[:40]
    data = base64.b64decode(uri.split(",", 1)[1], validate=True)
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    image = Image.open(io.BytesIO(data))
    image.load()
    assert image.width > 50 and image.height > 50
    return image


def run_with_report(source: Path, tmp_path: Path, **options) -> tuple[object, Path, Page]:
    out, html = tmp_path / f"out{source.suffix}", tmp_path / "report.html"
    summary = cull(source, out, report=html, **options)
    return summary, html, Page(html.read_text(encoding="utf-8"))


def check_self_contained(page: Page) -> None:
    """No script, no external reference: every src/href is a data: URI or an anchor, every
    image decodes, and the stylesheet's url()s are data: URIs too."""
    assert not page.all("script") and not page.all("link") and not page.all("iframe")
    for _, attrs in page.tags:
        for name in ("src", "href", "srcset", "data", "poster"):
            value = attrs.get(name)
            if value is not None:
                assert value.startswith(("data:", "#")), (name, value[:60])
    for img in page.all("img"):
        decode_image(img["src"])
    assert "@import" not in page.style
    urls = page.style.split('url("')[1:]
    assert urls, "the colour scale is a CSS background"
    for part in urls:
        decode_image(part.split('")', 1)[0])


def check_sections(page: Page, summary) -> list[dict[str, str]]:
    """One section per animation, in order, carrying the Report's numbers."""
    sections = [a for a in page.all("section") if "animation" in a.get("class", "")]
    assert [int(s["data-index"]) for s in sections] == [a.index for a in summary.animations]
    for section, a in zip(sections, summary.animations, strict=True):
        assert section["data-status"] == a.status
        if a.status != "culled":
            continue
        assert int(section["data-frames-before"]) == a.frames_before
        assert int(section["data-frames-after"]) == a.frames_after
        assert int(section["data-keys-before"]) == a.keys_before
        assert int(section["data-keys-after"]) == a.keys_after
        assert float(section["data-max-vertex-error"]) == a.max_vertex_error
        # the timeline's kept frames are the written animation's key times
        assert int(section["data-kept-frames"]) == a.frames_after
    return sections


@pytest.mark.parametrize(
    ("name", "options"),
    [
        ("chain.glb", {}),
        ("multi.glb", {"keep": 0.5}),
        ("rigid.gltf", {"ta": 0.001, "td": 0.0005}),
        ("quantized.glb", {}),
    ],
)
def test_synthetic_report_is_self_contained_with_the_runs_numbers(
    synthetic: Path, tmp_path: Path, name: str, options: dict
) -> None:
    summary, html, page = run_with_report(synthetic / name, tmp_path, **options)
    check_self_contained(page)
    sections = check_sections(page, summary)
    text = html.read_text(encoding="utf-8")
    culled = [a for a in summary.animations if a.status == "culled"]
    assert len(page.all("img")) == 2 * len(culled)  # timeline and mesh per animation
    assert f"{summary.file_bytes_before:,}" in text and f"{summary.file_bytes_after:,}" in text
    assert f"{summary.animation_bytes_before:,}" in text
    assert f"{summary.animation_bytes_after:,}" in text
    for a in culled:
        assert f"frames {a.frames_before} → {a.frames_after}" in text
        assert f"keys {a.keys_before:,} → {a.keys_after:,}" in text
    worst = {int(s["data-index"]): float(s["data-worst-time"]) for s in sections}
    assert set(worst) == {a.index for a in summary.animations}


@pytest.mark.parametrize("source", CESIUM)
def test_real_asset_report(source: Path, tmp_path: Path) -> None:
    summary, html, page = run_with_report(source, tmp_path)
    check_self_contained(page)
    check_sections(page, summary)
    assert html.stat().st_size < 400_000


def _captured(monkeypatch: pytest.MonkeyPatch) -> dict:
    """What `cull` hands to write_report, captured (the report is written as well)."""
    seen: dict = {}
    original = report.write_report

    def capture(path, summary, before, after, plans, errors):
        seen.update(summary=summary, original=before, result=after, plans=plans, errors=errors)
        original(path, summary, before, after, plans, errors)

    monkeypatch.setattr(report, "write_report", capture)
    return seen


@pytest.mark.parametrize("name", ["chain.glb", "multi.glb", "quantized.glb", "rigid.gltf"])
def test_every_vertex_is_posed_as_the_reference_poses_it(
    synthetic: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, name: str
) -> None:
    """The error image's vertices at each worst time, in both files, against the independent
    implementation (scipy slerp, numpy interp, its own decoder and skinning)."""
    seen = _captured(monkeypatch)
    out = tmp_path / f"out{Path(name).suffix}"
    cull(synthetic / name, out, report=tmp_path / "r.html", keep=0.5)
    original = seen["original"]
    view = views.mesh_view(original, seen["summary"].model_size)
    worst = {
        p.index: float(seen["errors"][p.index].times[np.argmax(seen["errors"][p.index].per_time)])
        for p in seen["plans"]
    }
    ours = {
        "original": views.meshes_at(view, original, worst),
        "result": views.meshes_at(view, read_asset(out), worst),
    }
    size = seen["summary"].model_size
    for side, path in (("original", synthetic / name), ("result", out)):
        ref = Reference(path)
        offsets, start = {}, 0  # the reference lists every primitive of every mesh node
        for node_index, node in enumerate(ref.gltf.nodes or []):
            if node.mesh is None:
                continue
            for k, primitive in enumerate(ref.gltf.meshes[node.mesh].primitives):
                count = ref.gltf.accessors[primitive.attributes.POSITION].count
                offsets[(node_index, k)] = start
                start += count
        for index, t in worst.items():
            expected = vertex_positions(ref, index, np.array([t]))[0]
            rows = np.concatenate(
                [np.arange(offsets[(n, k)], offsets[(n, k)] + c) for n, k, c in view.parts]
            )
            np.testing.assert_allclose(
                ours[side][index], expected[rows], atol=1e-5 * size, err_msg=f"{side} {index}"
            )
    assert view.triangles.max() < sum(c for _, _, c in view.parts)


def test_scores_on_the_plan_are_eq_1_and_eq_2(
    synthetic: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The sums and deviations the report plots, against eq. 1 and eq. 2 written out here on
    the reference's joint positions."""
    seen = _captured(monkeypatch)
    source = synthetic / "chain.glb"
    cull(source, tmp_path / "o.glb", report=tmp_path / "r.html")
    ref = Reference(source)
    joints = sorted({j for s in ref.gltf.skins or [] for j in s.joints})
    for plan in seen["plans"]:
        animated = {c.target.node for c in ref.gltf.animations[plan.index].channels}
        nodes = sorted(set(joints) | animated)
        positions = ref.world_positions(plan.index, plan.frames)
        p = np.stack([positions[n] for n in nodes], axis=1)  # [F, J, 3]
        t = plan.frames[:, None, None]
        alpha = (t[1:-1] - t[:-2]) / (t[2:] - t[:-2])
        x = np.linalg.norm(2 * (p[1:-1] - (p[:-2] + alpha * (p[2:] - p[:-2]))), axis=-1)
        sums, deviations = np.full(t.size, np.nan), np.full(t.size, np.nan)
        sums[1:-1] = x.sum(axis=1)  # eq. 1, summed over the joints
        deviations[1:-1] = np.abs(x - x.mean(axis=1, keepdims=True)).sum(axis=1) / len(nodes)
        np.testing.assert_allclose(plan.sums, sums, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(plan.deviations, deviations, rtol=1e-6, atol=1e-9)


def test_error_image_shows_the_worst_time_and_no_more_than_the_probes_saw(
    synthetic: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every vertex is a probe here (stride 1), so the image's largest distance at the worst
    time is at most the probe error there, and the worst time is a time the error was
    measured at with the largest error."""
    seen = _captured(monkeypatch)
    source = synthetic / "chain.glb"
    summary, _, page = run_with_report(source, tmp_path, keep=0.4)
    assert summary.probe_stride == 1
    sections = {int(s["data-index"]): s for s in page.all("section") if "data-worst-time" in s}
    view = views.mesh_view(seen["original"], summary.model_size)
    for plan in seen["plans"]:
        error = seen["errors"][plan.index]
        t = float(sections[plan.index]["data-worst-time"])
        assert error.per_time[np.flatnonzero(error.times == t)[0]] == error.maximum
        before = views.meshes_at(view, seen["original"], {plan.index: t})[plan.index]
        after = views.meshes_at(view, seen["result"], {plan.index: t})[plan.index]
        assert np.linalg.norm(after - before, axis=1).max() <= error.maximum * (1 + 1e-6) + 1e-12


def test_painters_order_and_front_projection() -> None:
    """Seen from +Z: x to the right, y up, the nearer of two overlapping triangles on top,
    whatever order they are listed in."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    points = np.array(
        [
            [0.0, 0.0, 1.0],  # near triangle, z = 1 (listed first)
            [1.0, 0.0, 1.0],
            [0.0, 1.0, 1.0],
            [0.0, 0.0, -1.0],  # far triangle, z = -1, covers the same corner
            [1.0, 0.0, -1.0],
            [0.0, 1.0, -1.0],
        ]
    )
    triangles = np.array([[0, 1, 2], [3, 4, 5]])
    corners, light, order = views.front_view(points, triangles)
    assert order.tolist() == [1, 0]  # the far one first
    assert light.shape == (2, 3) and np.allclose(light, abs(views.LIGHT[2]))
    colours = np.array([[1.0, 0.0, 0.0, 1.0], [0.0, 0.0, 1.0, 1.0]])[order]  # near red
    figure = Figure(figsize=(1, 1), dpi=100)
    canvas = FigureCanvasAgg(figure)
    ax = figure.add_axes((0, 0, 1, 1))
    ax.set_axis_off()
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    artist = figures.Triangles()
    artist.set_transform(ax.transData)
    ax.add_artist(artist)
    artist.set_triangles(corners, np.repeat(colours[:, None], 3, axis=1))
    canvas.draw()
    pixels = np.asarray(canvas.buffer_rgba())
    assert tuple(pixels[75, 20, :3]) == (255, 0, 0)  # lower left (image rows run down): red
    assert tuple(pixels[20, 75, :3]) == (255, 255, 255)  # upper right: nothing drawn


def test_asset_without_meshes_gets_timelines_only(synthetic: Path, tmp_path: Path) -> None:
    from gltf_framecull.gltf.document import write_asset

    asset = read_asset(synthetic / "rigid.gltf")
    for node in asset.gltf["nodes"]:
        node.pop("mesh", None)
    asset.gltf.pop("meshes")
    source = tmp_path / "bare.gltf"
    write_asset(asset, source)
    summary, html, page = run_with_report(source, tmp_path)
    check_self_contained(page)
    check_sections(page, summary)
    culled = [a for a in summary.animations if a.status == "culled"]
    assert culled and len(page.all("img")) == len(culled)
    assert "No animated mesh to draw" in html.read_text(encoding="utf-8")


def test_already_processed_input_gets_a_report_too(synthetic: Path, tmp_path: Path) -> None:
    first = tmp_path / "first.glb"
    cull(synthetic / "chain.glb", first)
    summary, _, page = run_with_report(first, tmp_path)
    assert summary.status == "already processed"
    sections = check_sections(page, summary)
    assert sections and all(s["data-status"] == "unchanged" for s in sections)


def cli(*args: object) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "gltf_framecull", *map(str, args)],
        capture_output=True,
        text=True,
        check=False,
    )


def test_cli_report_flag(synthetic: Path, tmp_path: Path) -> None:
    html = tmp_path / "r.html"
    done = cli(synthetic / "chain.glb", tmp_path / "o.glb", "--report", html)
    assert done.returncode == 0, done.stderr
    check_sections(
        Page(html.read_text(encoding="utf-8")),
        cull(synthetic / "chain.glb", tmp_path / "again.glb"),
    )
    missing = tmp_path / "nowhere" / "r.html"
    done = cli(synthetic / "chain.glb", tmp_path / "p.glb", "--report", missing)
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1
    assert "nowhere" in done.stderr and not (tmp_path / "p.glb").exists()


def test_cli_report_without_matplotlib_exits_2(
    synthetic: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    from gltf_framecull.shell import cli as command

    monkeypatch.setitem(sys.modules, "matplotlib", None)  # `import matplotlib` fails
    monkeypatch.delitem(sys.modules, "gltf_framecull.report")
    out = tmp_path / "o.glb"
    with pytest.raises(SystemExit) as exit_info:
        command.main([str(synthetic / "chain.glb"), str(out), "--report", str(tmp_path / "r.html")])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "install gltf-framecull[report]" in err
    assert not out.exists() and not (tmp_path / "r.html").exists()


CHROMIUM = shutil.which("chromium")


@pytest.mark.skipif(
    CHROMIUM is None, reason="Debian's chromium is not installed (make test installs it as root)"
)
@pytest.mark.parametrize("source", CESIUM)
def test_headless_chromium_renders_the_report(source: Path, tmp_path: Path) -> None:
    _, html, _ = run_with_report(source, tmp_path)
    shot = tmp_path / "shot.png"
    done = subprocess.run(
        [
            CHROMIUM,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={tmp_path / 'profile'}",
            f"--screenshot={shot}",
            "--window-size=1280,2000",
            html.resolve().as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert shot.exists(), done.stderr[-2000:]
    image = Image.open(shot).convert("RGB")
    assert image.size == (1280, 2000)
    pixels = np.asarray(image, float)
    assert pixels.std() > 20  # not blank
    # the section's images are drawn: the error colours of the result and the plot's blue
    error_colours = (pixels[..., 0] > 200) & (pixels[..., 1] > 150) & (pixels[..., 2] < 140)
    blue = abs(pixels - [31, 95, 168]).sum(axis=2) < 60
    assert error_colours.sum() > 500 and blue.sum() > 200
