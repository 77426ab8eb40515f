"""Pruning and repacking (gltf/prune.py): extensions that may hold indices we cannot see."""

from __future__ import annotations

from pathlib import Path

from strict_cases import edited, glb_parts

from gltf_framecull.gltf.prune import hidden_reference_extensions
from gltf_framecull.shell import cli


def test_unknown_extensions_holding_integers_are_found_wherever_they_sit() -> None:
    """An unknown extension with an integer anywhere in its body is found on the document,
    in an array of objects, and deep inside objects; known extensions, KHR_materials_*
    ones, unknown ones holding no integer, and objects inside an array of numbers (no glTF
    object) are not."""
    doc = {
        "extensions": {"ACME_root": {"lookup": [{"accessor": 3}]}},
        "nodes": [
            {"translation": [0.0, 1.0, 2.0]},
            {"extensions": {"ACME_node": {"name": "x", "scale": 1.5}}},  # no integer
            {"extensions": {"KHR_texture_transform": {"texCoord": 1}}},  # known
        ],
        "materials": [
            {
                "pbrMetallicRoughness": {
                    "baseColorTexture": {"index": 0, "extensions": {"ACME_deep": {"n": 2}}}
                },
                "extensions": {"KHR_materials_variants": {"variant": 1}},
            }
        ],
        "extras": {"list": [0, {"extensions": {"ACME_in_data": {"n": 1}}}]},
    }
    assert hidden_reference_extensions(doc) == ["ACME_deep", "ACME_root"]
    assert hidden_reference_extensions({"nodes": [], "accessors": [{"min": [0], "max": [1]}]}) == []


def test_an_unknown_extension_with_indices_keeps_every_accessor_where_it_was(
    capsys, synthetic: Path, tmp_path: Path
) -> None:
    """With an unknown extension that may point at accessors, nothing is renumbered: every
    accessor of the input stays at its index (the old animation data too, with a warning),
    and the extension is written back as it came."""
    body = {"accessor": 0, "note": "points at an accessor by index"}

    def add(doc: dict) -> None:
        doc.setdefault("extensionsUsed", []).append("ACME_lookup")
        doc["nodes"][0].setdefault("extensions", {})["ACME_lookup"] = body

    source = edited(synthetic / "chain.glb", tmp_path / "in.glb", add)
    out = tmp_path / "out.glb"
    assert cli.main([str(source), str(out)]) == 0
    printed = capsys.readouterr()
    assert "ACME_lookup may reference accessors by index" in printed.out + printed.err
    before, _ = glb_parts(source)
    after, _ = glb_parts(out)
    assert after["nodes"][0]["extensions"]["ACME_lookup"] == body
    count = len(before["accessors"])
    assert len(after["accessors"]) > count  # the new keys are appended
    for old, new in zip(before["accessors"], after["accessors"][:count], strict=True):
        assert {k: old[k] for k in ("count", "type", "componentType")} == {
            k: new[k] for k in ("count", "type", "componentType")
        }
