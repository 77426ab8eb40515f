"""Benchmark gltf-framecull's mesh decimation against gltfpack -si and gltf-transform simplify.

`make bench` (and `make bench-decimate` alone) runs this with the venv's Python after the peers
are installed (bench/package.json). Every tool runs as its own process, one at a time, at the
same ratio, on every real asset and on the synthetic textured fixture (textured.glb from
fixtures/generate.py). Each output is measured here: triangles, file bytes, wall time, and the
geometric deviation of the whole model from the original, at rest and at an animated frame.
Writes bench/decimation.md and prints it.

Usage: python bench/decimate.py [--shared DIR] [--results FILE] [--only TEXT] [--ratio R]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import peers  # noqa: E402  (bench/peers.py: the tools, process timing, versions)
from inputs import file_bytes  # noqa: E402
from mapping import match_nodes  # noqa: E402
from synthetic import fixtures_module  # noqa: E402

from gltf_framecull import read_asset  # noqa: E402
from gltf_framecull.anim.pose import world_matrices  # noqa: E402
from gltf_framecull.anim.sample import channels, frame_grid, read_samplers  # noqa: E402
from gltf_framecull.anim.stack import (  # noqa: E402
    LocalTransforms,
    local_transforms,
    rest_transforms,
)
from gltf_framecull.gltf.accessors import read_accessor  # noqa: E402
from gltf_framecull.gltf.document import Asset  # noqa: E402
from gltf_framecull.gltf.primitives import primitive_triangles  # noqa: E402
from gltf_framecull.gltf.scene import node_parents  # noqa: E402
from gltf_framecull.mesh import animated_poses, decimate_asset  # noqa: E402
from gltf_framecull.mesh.deviation import surface_deviation  # noqa: E402
from gltf_framecull.plan.state import unprocessable  # noqa: E402

RATIO = 0.5


def tools(ratio: float) -> dict[str, list[str]]:
    """Tool label → argv template ({src}, {dst} filled in per run)."""
    r = f"{ratio:g}"
    return {
        f"gltf-framecull --decimate {r}": [*peers.FRAMECULL, "{src}", "{dst}", "--decimate", r],
        "gltf-framecull --preset mobile": [
            *peers.FRAMECULL,
            "{src}",
            "{dst}",
            "--preset",
            "mobile",
        ],
        f"gltfpack -si {r}": [str(peers.GLTFPACK), "-i", "{src}", "-o", "{dst}", "-si", r],
        f"gltfpack -si {r} -noq": [
            str(peers.GLTFPACK),
            "-i",
            "{src}",
            "-o",
            "{dst}",
            "-si",
            r,
            "-noq",
        ],
        f"gltf-transform simplify --ratio {r} --error 1": [
            str(peers.GLTF_TRANSFORM),
            "simplify",
            "{src}",
            "{dst}",
            "--ratio",
            r,
            "--error",
            "1",
        ],
    }


# --------------------------------------------------------------------------------------------
# the whole model as one surface


def drawn_triangles(gltf: dict[str, Any]) -> int:
    """Triangles drawn: every mesh node's mesh, counted once per node (gltfpack gives a
    mesh shared by several skinned nodes one copy per node)."""
    meshes = gltf.get("meshes", [])
    return sum(
        primitive_triangles(gltf, p)
        for node in gltf.get("nodes", [])
        if "mesh" in node
        for p in meshes[node["mesh"]].get("primitives", [])
    )


def scene_surface(asset: Asset, local: LocalTransforms) -> tuple[np.ndarray, np.ndarray]:
    """Every TRIANGLES primitive of every mesh node, in world space, posed by `local` (one
    time): positions [V, 3] and triangles [T, 3]. Morph targets with the animated or default
    weights, then linear blend skinning (weights normalized, as three.js does) or the node's
    world matrix."""
    gltf = asset.gltf
    world = world_matrices(asset, local, node_parents(asset))[0]
    positions, triangles, start = [], [], 0
    for index, node in enumerate(gltf.get("nodes", [])):
        if "mesh" not in node:
            continue
        mesh = gltf["meshes"][node["mesh"]]
        for primitive in mesh.get("primitives", []):
            attributes = primitive.get("attributes", {})
            if primitive.get("mode", 4) != 4 or "POSITION" not in attributes:
                continue
            vertices = read_accessor(asset, attributes["POSITION"])[:, :3].copy()
            weights = local.weights.get(index)
            weights = (
                weights[0] if weights is not None else node.get("weights", mesh.get("weights"))
            )
            for m, target in enumerate(primitive.get("targets", [])):
                if weights is not None and "POSITION" in target and m < len(weights):
                    vertices += weights[m] * read_accessor(asset, target["POSITION"])
            homogeneous = np.concatenate([vertices, np.ones((vertices.shape[0], 1))], axis=1)
            if "skin" in node and "JOINTS_0" in attributes:
                skin = gltf["skins"][node["skin"]]
                joints = np.array(skin["joints"])
                ibm = np.tile(np.eye(4), (joints.size, 1, 1))
                if "inverseBindMatrices" in skin:
                    ibm = read_accessor(asset, skin["inverseBindMatrices"]).reshape(-1, 4, 4)
                    ibm = ibm.transpose(0, 2, 1)
                matrices = world[joints] @ ibm
                n, sets = 0, []
                while f"JOINTS_{n}" in attributes and f"WEIGHTS_{n}" in attributes:
                    sets.append(
                        (
                            read_accessor(asset, attributes[f"JOINTS_{n}"], raw=True).astype(int),
                            read_accessor(asset, attributes[f"WEIGHTS_{n}"]),
                        )
                    )
                    n += 1
                index_sets = np.concatenate([j for j, _ in sets], axis=1)
                blend = np.concatenate([w for _, w in sets], axis=1)
                blend /= np.maximum(blend.sum(axis=1, keepdims=True), 1e-12)
                moved = np.einsum("vk,vkij,vj->vi", blend, matrices[index_sets], homogeneous)
            else:
                moved = homogeneous @ world[index].T
            count = vertices.shape[0]
            if "indices" in primitive:
                flat = read_accessor(asset, primitive["indices"], raw=True).ravel().astype(int)
            else:
                flat = np.arange(count)
            positions.append(moved[:, :3])
            triangles.append(flat[: flat.size - flat.size % 3].reshape(-1, 3) + start)
            start += count
    if not positions:
        return np.zeros((0, 3)), np.zeros((0, 3), int)
    return np.concatenate(positions), np.concatenate(triangles)


def animated_pose(original: Asset) -> tuple[int, float] | None:
    """The first animation that can be played, and the time halfway through its frames."""
    for index, animation in enumerate(original.gltf.get("animations", [])):
        if unprocessable(original, animation):
            continue
        frames = frame_grid([s.times for s in read_samplers(original, animation).values()])
        middle = frames.size // 2
        return index, float(0.5 * (frames[middle] + frames[min(middle + 1, frames.size - 1)]))
    return None


def posed_locals(original: Asset, output: Asset, pose: tuple[int, float]) -> LocalTransforms:
    """The output's rest transforms, with every node the original's animation drives set to
    the original's value at that time (nodes matched by name, bench/run.py), so that every
    output is posed by the same animation, whatever its own animation became."""
    index, t = pose
    animation = original.gltf["animations"][index]
    chans = channels(animation)
    source = local_transforms(
        original.gltf, read_samplers(original, animation), chans, np.array([t])
    )
    local = rest_transforms(output.gltf)
    mapping = match_nodes(original.gltf, output.gltf)
    for channel in chans:
        target = mapping.get(channel.node)
        if target is None:
            continue
        if channel.path == "weights":
            local.weights[target] = source.weights[channel.node]
        else:
            getattr(local, channel.path)[:, target] = getattr(source, channel.path)[:, channel.node]
    return local


def deviation(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]) -> float:
    """Two-sided sampled surface distance (gltf_framecull.mesh.deviation.surface_deviation, the
    measure the tool reports) over the diagonal of `a`'s bounding box."""
    if not b[1].size:
        return float("inf")
    size = float(np.linalg.norm(np.ptp(a[0][np.unique(a[1])], axis=0)))
    return surface_deviation(a[0], a[1], b[0], b[1]) / size


# --------------------------------------------------------------------------------------------
# runs


@dataclass
class Row:
    """One tool on one input."""

    input: str
    tool: str
    triangles_before: int
    file_bytes_before: int
    triangles: int | None = None
    file_bytes: int | None = None
    wall: float | None = None
    rest: float | None = None  # deviation at rest, fraction of the model's size
    animated: float | None = None  # at the animated pose
    stage: float | None = None  # gltf-framecull: seconds of the decimation stage alone
    failure: str = ""
    notes: list[str] = field(default_factory=list)


def bench_input(name: str, path: Path, work: Path, ratio: float) -> list[Row]:
    original = read_asset(path)
    rest = scene_surface(original, rest_transforms(original.gltf))
    pose = animated_pose(original)
    posed = scene_surface(original, posed_locals(original, original, pose)) if pose else None
    before = drawn_triangles(original.gltf)
    rows = []
    started = time.perf_counter()
    parents = node_parents(original)
    playable = [
        i
        for i, a in enumerate(original.gltf.get("animations", []))
        if not unprocessable(original, a)
    ]
    decimate_asset(original, ratio, None, animated_poses(original, parents, playable))
    stage = time.perf_counter() - started
    for label, template in tools(ratio).items():
        row = Row(name, label, before, file_bytes(original))
        dst = work / f"{''.join(c if c.isalnum() else '_' for c in name + label)}.glb"
        argv = [a.format(src=path, dst=dst) for a in template]
        process = peers.run_process(argv)
        row.wall = process.wall
        if process.returncode != 0 or not dst.exists():
            lines = process.output.strip().splitlines() or [""]
            row.failure = f"exit {process.returncode}: {lines[-1][:120]}"
            rows.append(row)
            continue
        output = read_asset(dst)
        row.triangles = drawn_triangles(output.gltf)
        row.file_bytes = file_bytes(output)
        row.rest = deviation(rest, scene_surface(output, rest_transforms(output.gltf)))
        if pose:
            row.animated = deviation(
                posed, scene_surface(output, posed_locals(original, output, pose))
            )
        if label.startswith("gltf-framecull --decimate"):
            row.stage = stage
        rows.append(row)
        dst.unlink()
    return rows


def _percent(value: float | None) -> str:
    return "n/a" if value is None or not np.isfinite(value) else f"{100 * value:.2f}%"


def summary_table(rows: list[Row], labels: list[str]) -> list[str]:
    lines = [
        "| tool | inputs | triangles kept | file bytes | rest deviation, median / worst | "
        "animated deviation, median / worst | median wall s | failed |",
        "|---|--:|--:|--:|--:|--:|--:|---|",
    ]
    for label in labels:
        mine = [r for r in rows if r.tool == label]
        done = [r for r in mine if not r.failure]
        if not done:
            lines.append(f"| {label} | {len(mine)} | - | - | - | - | - | {len(mine)} |")
            continue
        kept = sum(r.triangles for r in done) / sum(r.triangles_before for r in done)
        size = sum(r.file_bytes for r in done) / sum(r.file_bytes_before for r in done)
        rest = [r.rest for r in done]
        moving = [r.animated for r in done if r.animated is not None]
        lines.append(
            f"| {label} | {len(done)} | {100 * kept:.1f}% | {100 * size:.1f}% | "
            f"{_percent(statistics.median(rest))} / {_percent(max(rest))} | "
            + (
                f"{_percent(statistics.median(moving))} / {_percent(max(moving))}"
                if moving
                else "-"
            )
            + f" | {statistics.median(r.wall for r in done):.2f} | "
            f"{', '.join(r.input for r in mine if r.failure) or '-'} |"
        )
    return lines


def input_table(rows: list[Row]) -> list[str]:
    lines = [
        "| input | tool | triangles | file bytes | rest deviation | animated deviation | "
        "wall s | decimation stage s |",
        "|---|---|--:|--:|--:|--:|--:|--:|",
    ]
    for r in rows:
        if r.failure:
            lines.append(f"| {r.input} | {r.tool} | failed: {r.failure} | | | | | |")
            continue
        lines.append(
            f"| {r.input} | {r.tool} | {r.triangles_before:,} → {r.triangles:,} "
            f"({100 * r.triangles / r.triangles_before:.0f}%) | {r.file_bytes_before:,} → "
            f"{r.file_bytes:,} | {_percent(r.rest)} | {_percent(r.animated)} | {r.wall:.2f} | "
            + ("" if r.stage is None else f"{r.stage:.2f}")
            + " |"
        )
    return lines


METHOD = """\
- Every tool runs as its own process (bench/run.py's launcher: wall time from spawn to exit),
  one after another, writing a `.glb`. gltf-framecull's wall time includes its whole run: the
  animation is culled too (in its default bound, 0.1% of the model's size; the preset: 0.2%);
  the *decimation stage* column is `mesh.decimate_asset` alone, in this process.
- gltfpack runs with its defaults besides `-si` (its error limit `-se 0.01`, quantization,
  animation resampling); `-noq` leaves the vertex data unquantized, so its file bytes compare
  with the others'. gltf-transform simplify gets `--error 1` so that only the ratio stops it,
  as for the others (its default error, 0.0001, stops it long before).
- *Triangles*: drawn, every TRIANGLES primitive of every mesh node, once per node (strips
  and fans as n − 2): gltfpack gives a mesh that several skinned nodes share one copy each.
  *File bytes*: the file and the buffers it references.
- *Deviation*: the whole model as one surface in world space: every mesh node's primitives,
  morphed (default or animated weights) and skinned (weights normalized to sum 1) or moved by
  its node's world matrix. Original and output are compared by gltf-framecull's own measure
  (`mesh.deviation.surface_deviation`: area-weighted random samples and all vertices of each
  surface, exact closest point on the other, the largest distance either way), as a
  fraction of the diagonal of the original's bounding box in that pose. *At rest*: each file's
  own rest pose. *Animated*: the original's first playable animation halfway through its
  frames, played on every output (the nodes it drives matched by name, as in run.py), so that
  an output's own animation changes (gltfpack resamples and quantizes) do not count here.
- The per-primitive deviation gltf-framecull reports is relative to each primitive's own
  size; the numbers here are relative to the whole model's, so they are smaller.
"""


def report(rows: list[Row], labels: list[str], notes: list[str], seconds: float) -> str:
    lines = [
        "# Benchmark: mesh decimation — gltf-framecull vs gltfpack -si vs gltf-transform simplify",
        "",
        f"Written by `make bench` (`bench/decimate.py`); this run took {seconds:.0f} s. Every "
        "measurement below comes from that run.",
        "",
        *peers.machine(),
        "",
        *[f"- {n}" for n in notes],
        "",
        "## Summary",
        "",
        "Totals over the inputs each tool processed (triangles and bytes: sums, % of the same "
        "inputs' sums before).",
        "",
        *summary_table(rows, labels),
        "",
        "## Method",
        "",
        METHOD.rstrip(),
        "",
        "## Per input",
        "",
        *input_table(rows),
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shared", type=Path, default=peers.ROOT.parent / "shared" / "fixtures")
    parser.add_argument("--results", type=Path, default=HERE / "decimation.md")
    parser.add_argument("--only", help="only inputs whose name contains this (development)")
    parser.add_argument("--ratio", type=float, default=RATIO)
    args = parser.parse_args(argv)
    missing = [str(p) for p in (peers.GLTF_TRANSFORM, peers.GLTFPACK) if not p.exists()]
    if missing:
        print(f"bench: missing {', '.join(missing)}; run `make bench`", file=sys.stderr)
        return 2
    started = time.perf_counter()
    notes: list[str] = []
    inputs = [
        (str(p.relative_to(args.shared / "real")), p)
        for g, p in peers.discover(args.shared)
        if g == "real"
    ]
    if not inputs:
        notes.append(f"{args.shared / 'real'} not found: only the synthetic fixture was run")
    labels = list(tools(args.ratio))
    rows: list[Row] = []
    with tempfile.TemporaryDirectory(prefix="framecull-decimate-") as temp:
        work = Path(temp)
        textured = work / "textured.glb"
        textured.write_bytes(fixtures_module().build_textured()["textured.glb"])
        inputs.append(("textured.glb (synthetic)", textured))
        notes.append(
            "synthetic input: textured.glb from fixtures/generate.py (a skinned, morphing, "
            "textured vase with a UV seam and hard cap edges, 816 triangles)"
        )
        face = work / "face.glb"  # 52 morph targets, each measured at every candidate
        face.write_bytes(fixtures_module().faces.build_face()["face.glb"])
        inputs.append(("face.glb (synthetic)", face))
        notes.append(
            "synthetic input: face.glb from fixtures/faces.py (a head of 3,002 vertices and "
            "6,000 triangles with 52 morph targets, skinned to 3 joints)"
        )
        if args.only:
            inputs = [(n, p) for n, p in inputs if args.only in n]
            notes.append(f"partial run: only inputs whose name contains {args.only!r}")
        warm = read_asset(textured)  # warm-up: imports, not measured
        decimate_asset(warm, args.ratio, None, animated_poses(warm, node_parents(warm), [0]))
        for label in labels:  # warm-up: every tool once on the smallest input, not measured
            template = tools(args.ratio)[label]
            peers.run_process([a.format(src=textured, dst=work / "warm.glb") for a in template])
        for name, path in inputs:
            print(name, file=sys.stderr, flush=True)
            rows += bench_input(name, path, work, args.ratio)
    text = report(rows, labels, notes, time.perf_counter() - started)
    args.results.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
