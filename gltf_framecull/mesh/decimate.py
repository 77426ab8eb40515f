"""Mesh decimation of a whole asset: every triangle primitive simplified, and written back.

`decimate_asset` applies `simplify.simplify_stored` to every triangle primitive of an asset
(primitives with the same data once) and `Decimation.apply` writes the results into a
document. See the package docstring for the steps one primitive goes through.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..gltf.accessors import ELEMENT_ARRAY_BUFFER, AccessorWriter
from ..gltf.document import Asset, AssetError
from ..gltf.draco import NAME as DRACO
from ..gltf.primitives import TRIANGLES, primitive_triangles
from ..results import PrimitiveReport, PrimitiveStatus
from .poses import mesh_skins, skin_matrices
from .primitive_io import NewPrimitive

if TYPE_CHECKING:
    from .simplify import Simplified

MIN_TRIANGLES = 8  # smaller primitives (a card, a quad) pass through: halved, they lose shape
# no geometry inside, or geometry the accessor reader decodes (a decimated Draco primitive
# is written uncompressed: `Decimation.apply`)
KNOWN_PRIMITIVE_EXTENSIONS = frozenset({"KHR_materials_variants", DRACO})


@dataclass(eq=False)
class Decimation:
    """Simplified primitives by (mesh, primitive) index, a report for every primitive of
    every mesh, and warnings. `apply` writes them into a document."""

    primitives: dict[tuple[int, int], NewPrimitive] = field(default_factory=dict)
    reports: list[PrimitiveReport] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def apply(self, doc: dict[str, Any], buffer_index: int) -> bytes:
        """Point the simplified primitives of `doc` at new accessors whose data goes in a new
        buffer `buffer_index` (returned; the caller adds the buffer), each accessor in its own
        bufferView. The old accessors stay until the repack prunes what is no longer used.
        A Draco primitive is written uncompressed, without its extension: its data was
        decoded to be simplified, and re-encoding it would add Draco's quantization error
        to a mesh change that was measured without it."""
        writer = AccessorWriter(doc, buffer_index, view_per_accessor=True)
        written: dict[int, tuple[dict[str, int], int, list[dict[str, int]]]] = {}
        for (mesh, index), new in self.primitives.items():
            if id(new) not in written:  # primitives with the same data share the result
                written[id(new)] = (
                    {k: a.write(writer) for k, a in new.attributes.items()},
                    new.indices.write(writer, ELEMENT_ARRAY_BUFFER),
                    [{k: a.write(writer) for k, a in t.items()} for t in new.targets],
                )
            attributes, indices, targets = written[id(new)]
            primitive = doc["meshes"][mesh]["primitives"][index]
            primitive["attributes"] = dict(attributes)
            primitive["indices"] = indices
            if targets:
                primitive["targets"] = [dict(t) for t in targets]
            extensions = primitive.get("extensions", {})
            if extensions.pop(DRACO, None) is not None and not extensions:
                del primitive["extensions"]
        return writer.finish()


def _vertex_count(gltf: dict[str, Any], primitive: dict[str, Any]) -> int:
    return gltf["accessors"][primitive["attributes"]["POSITION"]]["count"]


def _unsupported(gltf: dict[str, Any], primitive: dict[str, Any]) -> str:
    """Why a primitive passes through unchanged ('' when it can be simplified)."""
    mode = primitive.get("mode", TRIANGLES)
    if mode != TRIANGLES:
        return f"not a triangle list (mode {mode})"
    if "POSITION" not in primitive.get("attributes", {}):
        return "has no POSITION"
    unknown = set(primitive.get("extensions", {})) - KNOWN_PRIMITIVE_EXTENSIONS
    if unknown:
        return f"uses {', '.join(sorted(unknown))}"
    if primitive_triangles(gltf, primitive) < MIN_TRIANGLES:
        return f"fewer than {MIN_TRIANGLES} triangles"
    return ""


_Result = tuple[NewPrimitive, "Simplified"] | None


@dataclass(eq=False)
class _Primitives:
    """The simplified form of primitives of one asset, each distinct one made once.
    matrices: each skin's joint matrices [P, J, 4, 4] at the animated poses."""

    asset: Asset
    ratio: float | None
    max_error_rel: float | None
    matrices: dict[int, np.ndarray]
    cache: dict[str, _Result] = field(default_factory=dict)

    def simplified(self, primitive: dict[str, Any], skin: int | None, free_border: bool) -> _Result:
        """`simplify_stored` of a primitive drawn with `skin` (None: measured at rest);
        raises AssetError (cannot be read) or RuntimeError (the simplifier's result did not
        check out)."""
        # the simplifier stack (trimesh, scipy, fast-simplification) takes seconds to
        # import: it is loaded here, so that runs without decimation do not load it
        from .simplify import simplify_stored

        key = json.dumps(
            [
                primitive["attributes"],
                primitive.get("indices"),
                primitive.get("targets"),
                skin,
                free_border,
            ],
            sort_keys=True,
        )
        if key not in self.cache:
            self.cache[key] = simplify_stored(
                self.asset,
                primitive,
                self.ratio,
                self.max_error_rel,
                self.matrices.get(skin),
                free_border,
            )
        return self.cache[key]


def _report(
    gltf: dict[str, Any], mesh_index: int, index: int, name: str, primitive: dict[str, Any]
) -> PrimitiveReport:
    """The report of a primitive left unchanged, with why when it cannot be simplified."""
    triangles = primitive_triangles(gltf, primitive)
    attributes = primitive.get("attributes", {})
    vertices = _vertex_count(gltf, primitive) if "POSITION" in attributes else 0
    report = PrimitiveReport(
        mesh_index, index, name, PrimitiveStatus.UNCHANGED, triangles, triangles, vertices, vertices
    )
    report.note = _unsupported(gltf, primitive)
    return report


def _decimate_primitive(
    done: Decimation,
    primitives: _Primitives,
    report: PrimitiveReport,
    primitive: dict[str, Any],
    skin: int | None,
    free_border: bool,
) -> None:
    """Simplify one primitive into `done` and fill in its report (or why it is unchanged)."""
    where = f"{report.name} primitive {report.primitive}"
    try:
        result = primitives.simplified(primitive, skin, free_border)
    except AssetError as exc:
        report.note = f"cannot be read ({exc.problem})"
        done.warnings.append(f"{where} {report.note}; left unchanged")
        return
    except RuntimeError as exc:  # the simplifier's result did not check out
        report.note = str(exc)
        done.warnings.append(f"{where}: {exc}; left unchanged")
        return
    if result is None:
        report.note = (
            "no collapse keeps the surface from folding"
            if primitives.max_error_rel is None
            else "no collapse stays within the error bound"
        )
        return
    new, simplified = result
    done.primitives[(report.mesh, report.primitive)] = new
    report.status = PrimitiveStatus.DECIMATED
    report.triangles_after = int(simplified.result.triangles.shape[0])
    report.vertices_after = int(simplified.result.positions.shape[0])
    report.deviation = simplified.deviation
    report.deviation_rel = simplified.deviation / simplified.diagonal
    report.posed_deviation_rel = simplified.posed_deviation_rel


def decimate_asset(
    asset: Asset,
    ratio: float | None = None,
    max_error_rel: float | None = None,
    world: np.ndarray | None = None,
) -> Decimation:
    """Simplify every triangle primitive of `asset` (see `simplify_primitive` for ratio and
    max_error_rel). world [P, N, 4, 4]: every node's world matrix at P animated poses
    (`animated_poses`): skinned primitives are measured there too. Primitives that are not
    triangle lists, have fewer than MIN_TRIANGLES triangles, use an extension that may hold
    geometry, or cannot be read pass through unchanged (the last with a warning)."""
    gltf = asset.gltf
    done = Decimation()
    skins = mesh_skins(gltf) if world is not None and len(world) else {}
    matrices: dict[int, np.ndarray] = {}
    if skins:
        try:
            matrices = skin_matrices(asset, world, set(skins.values()))
        except (AssetError, ValueError) as exc:
            done.warnings.append(f"the skins cannot be posed ({exc}); measured at rest")
    primitives = _Primitives(asset, ratio, max_error_rel, matrices)
    for mesh_index, mesh in enumerate(gltf.get("meshes", [])):
        name = mesh.get("name") or f"mesh {mesh_index}"
        skin = skins.get(mesh_index) if matrices else None
        for index, primitive in enumerate(mesh.get("primitives", [])):
            report = _report(gltf, mesh_index, index, name, primitive)
            done.reports.append(report)
            if not report.note:
                free_border = len(mesh["primitives"]) == 1
                _decimate_primitive(done, primitives, report, primitive, skin, free_border)
    return done
