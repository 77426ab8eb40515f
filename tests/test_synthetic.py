"""The whole pipeline on the repo's generated fixtures, checked against the generator's own
key data, the independent reference evaluator and the Khronos glTF-Validator."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
from conftest import ANIMATED_SYNTHETIC, ROOT, assert_valid_output, validate
from reference import Reference, joint_error, load_document

from gltf_framecull import cull, read_asset
from gltf_framecull.anim.sample import channels, read_samplers
from gltf_framecull.gltf.accessors import read_accessor

_spec = importlib.util.spec_from_file_location("generate", ROOT / "fixtures" / "generate.py")
generate = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(generate)

FILES = ANIMATED_SYNTHETIC
UNTOUCHED = [
    "asset",
    "scene",
    "scenes",
    "nodes",
    "meshes",
    "materials",
    "skins",
    "cameras",
    "textures",
    "images",
    "samplers",
    "extensionsUsed",
    "extensionsRequired",
    "extensions",
    "extras",
]


@pytest.fixture(scope="module")
def culled(synthetic: Path, tmp_path_factory: pytest.TempPathFactory) -> dict:
    out_dir = tmp_path_factory.mktemp("culled")
    results = {}
    for name in FILES:
        out = out_dir / name
        results[name] = (synthetic / name, out, cull(synthetic / name, out, keep=0.5))
    return results


def test_generated_fixtures_are_valid(synthetic: Path) -> None:
    for report in validate(*(synthetic / f for f in FILES)):
        assert report["errors"] == 0, report["messages"][:3]


@pytest.mark.parametrize("name", FILES)
def test_output_is_valid(culled: dict, name: str) -> None:
    source, out, _ = culled[name]
    assert_valid_output(source, out)
    assert validate(out)[0]["warnings"] == validate(source)[0]["warnings"]


def test_reader_decodes_what_the_generator_wrote(synthetic: Path) -> None:
    """Normalized shorts/bytes, sparse outputs (with and without bufferView), float times."""
    for name in FILES:
        asset = read_asset(synthetic / name)
        names = [n.get("name") for n in asset.gltf["nodes"]]
        for animation in asset.gltf["animations"]:
            tracks = generate.ANIMATIONS[name][animation["name"]]
            for chan in animation["channels"]:
                node, path = names[chan["target"]["node"]], chan["target"]["path"]
                track = next(t for t in tracks if (t.node, t.path) == (node, path))
                sampler = animation["samplers"][chan["sampler"]]
                np.testing.assert_array_equal(
                    read_accessor(asset, sampler["input"])[:, 0], track.times
                )
                decoded = read_accessor(asset, sampler["output"]).reshape(track.decoded.shape)
                np.testing.assert_allclose(decoded, track.decoded, rtol=0, atol=1e-7)


@pytest.mark.parametrize("name", FILES)
def test_untouched_parts_are_equal(culled: dict, name: str) -> None:
    source, out, _ = culled[name]
    before, after = load_document(source)[0], load_document(out)[0]
    extras = after["asset"].pop("extras")
    assert "gltf-framecull" in extras  # the record of what was done (settings.py)
    if len(extras) > 1 or "extras" in before["asset"]:
        after["asset"]["extras"] = {k: v for k, v in extras.items() if k != "gltf-framecull"}
    for key in UNTOUCHED:
        assert before.get(key) == after.get(key), key
    ref_a, ref_b = Reference(source), Reference(out)
    for index, (a, b) in enumerate(
        zip(before.get("animations", []), after["animations"], strict=True)
    ):
        assert a.get("name") == b.get("name") and a.get("extras") == b.get("extras")
        targets_b = [c["target"] for c in b["channels"]]
        for channel in a["channels"]:
            if channel["target"] in targets_b:
                continue
            # A dropped channel held the node's rest value all along, and no other
            # animation drives that property: the node keeps that value without it.
            node, path = channel["target"]["node"], channel["target"]["path"]
            rest = {"translation": [0, 0, 0], "rotation": [0, 0, 0, 1], "scale": [1, 1, 1]}
            value = before["nodes"][node].get(path, rest[path])
            keys = ref_a.accessor(a["samplers"][channel["sampler"]]["output"])
            np.testing.assert_allclose(keys, np.tile(value, (len(keys), 1)), atol=1e-7)
            others = [
                c["target"]
                for i, o in enumerate(before["animations"])
                if i != index
                for c in o["channels"]
            ]
            assert channel["target"] not in others
    for mesh_a, mesh_b in zip(before.get("meshes", []), after.get("meshes", []), strict=True):
        for prim_a, prim_b in zip(mesh_a["primitives"], mesh_b["primitives"], strict=True):
            pairs = [
                (prim_a["attributes"][k], prim_b["attributes"][k]) for k in prim_a["attributes"]
            ]
            if "indices" in prim_a:
                pairs.append((prim_a["indices"], prim_b["indices"]))
            for i, j in pairs:
                np.testing.assert_array_equal(ref_a.accessor(i), ref_b.accessor(j))
    for skin_a, skin_b in zip(before.get("skins", []), after.get("skins", []), strict=True):
        np.testing.assert_array_equal(
            ref_a.accessor(skin_a["inverseBindMatrices"]),
            ref_b.accessor(skin_b["inverseBindMatrices"]),
        )


@pytest.mark.parametrize("name", FILES)
def test_kept_frames_play_exactly_as_the_original(culled: dict, name: str) -> None:
    """Read back and sampled at the kept frames, every channel equals the original there."""
    source, out, _ = culled[name]
    ref_a, ref_b = Reference(source), Reference(out)
    result, original = read_asset(out), read_asset(source)
    for index, animation in enumerate(result.gltf["animations"]):
        samplers = read_samplers(result, animation)
        source_sampler = {
            (c.node, c.path): c.sampler for c in channels(original.gltf["animations"][index])
        }
        for chan in channels(animation):
            kept = samplers[chan.sampler].times
            a = ref_a.sample(index, source_sampler[chan.node, chan.path], chan.path, kept)
            b = ref_b.sample(index, chan.sampler, chan.path, kept)
            if chan.path == "rotation":  # q and −q are the same rotation
                b = b * np.sign(np.sum(a * b, axis=1, keepdims=True))
            quantum = (
                1 / 127
                if result.gltf["accessors"][animation["samplers"][chan.sampler]["output"]].get(
                    "normalized"
                )
                else 1e-6
            )
            np.testing.assert_allclose(b, a, atol=quantum, err_msg=f"{name} {index} {chan}")


@pytest.mark.parametrize("name", FILES)
def test_reported_error_equals_an_independent_measure(culled: dict, name: str) -> None:
    source, out, report = culled[name]
    ref = Reference(source)
    for a in report.animations:
        nodes = {j for s in ref.gltf.skins or [] for j in s.joints}
        nodes |= {c.target.node for c in ref.gltf.animations[a.index].channels}
        independent = joint_error(source, out, a.index, sorted(nodes))
        assert a.max_joint_error == pytest.approx(independent, rel=1e-6, abs=1e-9), a.name


def test_rewritten_samplers_follow_the_rules(culled: dict) -> None:
    out = culled["chain.glb"][1]
    doc = load_document(out)[0]
    by_name = {a["name"]: a for a in doc["animations"]}
    accessors = doc["accessors"]
    # Wave: 60 frames, keep 0.5 → 30 shared LINEAR keys, one input accessor with min/max.
    wave = by_name["Wave"]
    inputs = {s["input"] for s in wave["samplers"]}
    assert len(inputs) == 1
    times = Reference(out).accessor(inputs.pop())[:, 0]
    assert times.size == 30
    np.testing.assert_array_equal(times[[0, -1]], generate.WAVE_TIMES[[0, -1]])
    acc = accessors[wave["samplers"][0]["input"]]
    assert acc["min"] == [float(times.min())] and acc["max"] == [float(times.max())]
    # Steps: the STEP rotation stays STEP and keeps only the keys that change the value.
    steps = by_name["Steps"]
    step = next(s for s in steps["samplers"] if s.get("interpolation") == "STEP")
    angles = generate.STEPS_ANGLES_DEG
    changing = np.concatenate([[True], angles[1:] != angles[:-1]])
    changing[-1] = True
    assert accessors[step["input"]]["count"] == changing.sum()
    # Hold: the rest-valued constant translations of J1 and J2 are dropped (no other clip
    # moves them); their rest-valued rotations stay, as Wave rotates J1 and J2; J3's
    # constant 25° (not its rest value) keeps one key; the moving track 10; the clip keeps
    # its length.
    hold = by_name["Hold"]
    names = [n["name"] for n in doc["nodes"]]
    targets = {(names[c["target"]["node"]], c["target"]["path"]) for c in hold["channels"]}
    assert targets == {
        ("J1", "rotation"),
        ("J2", "rotation"),
        ("J3", "rotation"),
        ("J4", "rotation"),
    }
    counts = sorted(accessors[s["input"]]["count"] for s in hold["samplers"])
    assert counts[0] == 1 and counts[-1] == 10
    end = max(accessors[s["input"]]["max"][0] for s in hold["samplers"])
    assert end == pytest.approx(float(generate.HOLD_TIMES[-1]))
    # Rotations unit length and sign-continuous.
    ref = Reference(out)
    for animation in doc["animations"]:
        for chan in animation["channels"]:
            if chan["target"]["path"] == "rotation":
                q = ref.accessor(animation["samplers"][chan["sampler"]]["output"])
                np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)
                assert np.all(np.sum(q[1:] * q[:-1], axis=1) >= 0)


def test_quantized_outputs_keep_their_component_type(culled: dict) -> None:
    source, out, _ = culled["quantized.glb"]
    before, after = load_document(source)[0], load_document(out)[0]
    for anim_a, anim_b in zip(before["animations"], after["animations"], strict=True):
        for s_a, s_b in zip(anim_a["samplers"], anim_b["samplers"], strict=True):
            a, b = before["accessors"][s_a["output"]], after["accessors"][s_b["output"]]
            assert (a["componentType"], a.get("normalized")) == (
                b["componentType"],
                b.get("normalized"),
            )


@pytest.mark.parametrize("name", FILES)
def test_buffer_is_repacked_without_orphaned_bytes(culled: dict, name: str) -> None:
    _, out, _ = culled[name]
    doc = load_document(out)[0]
    assert len(doc["buffers"]) == 1
    views = doc["bufferViews"]
    used = sum(v["byteLength"] for v in views)
    assert used <= doc["buffers"][0]["byteLength"] < used + 4 * len(views)
    referenced = set()
    for animation in doc["animations"]:
        for s in animation["samplers"]:
            referenced |= {s["input"], s["output"]}
    for mesh in doc.get("meshes", []):
        for p in mesh["primitives"]:
            referenced |= set(p["attributes"].values()) | (
                {p["indices"]} if "indices" in p else set()
            )
            for t in p.get("targets", []):
                referenced |= set(t.values())
    referenced |= {
        s["inverseBindMatrices"] for s in doc.get("skins", []) if "inverseBindMatrices" in s
    }
    assert referenced == set(range(len(doc["accessors"])))


def test_gltf_output_from_glb_and_back(synthetic: Path, tmp_path: Path) -> None:
    as_gltf = tmp_path / "chain.gltf"
    cull(synthetic / "chain.glb", as_gltf, keep=0.5)
    assert (tmp_path / "chain.bin").exists() is False  # the GLB had no external buffer
    doc = json.loads(as_gltf.read_text())
    assert doc["buffers"][0]["uri"].startswith("data:")
    as_glb = tmp_path / "layouts.glb"
    cull(synthetic / "layouts.gltf", as_glb, keep=0.5)
    external = tmp_path / "layouts_out.gltf"
    cull(synthetic / "layouts.gltf", external, keep=0.5)
    assert (tmp_path / "layouts_out.bin").is_file()
    for report in validate(as_gltf, as_glb, external):
        assert report["errors"] == 0, report["messages"][:3]
