"""Mesh decimation: fewer triangles per primitive, every vertex attribute carried, seams
neither torn nor smeared.

One primitive goes through four steps, each a pure function over arrays, each in its module:

1. `weld.weld`: the vertices that share a position, skin influences and morph-target offsets
   become one vertex, so the simplifier sees one connected surface. glTF splits vertices
   along UV seams and hard edges; unwelded, those splits would be holes. The remaining
   attributes (texture coordinates, normal, tangent, colour, ...) make the *wedges*: the
   distinct attribute sets at one welded vertex. Triangles that share an edge with the same
   wedges at both ends form a *chart* (a UV island within one smoothing group).
2. `collapse.collapse`: fast-simplification's quadric edge collapse (Forstmann's Fast Quadric
   Mesh Simplification) on the welded surface, with its collapse history. Open borders are
   locked (`preserve_border`): an open border of a primitive is often where it meets another
   one (a head on a neck) or where vertices with other skin influences touch it, and moving
   it would open a crack. Each welded vertex follows its collapses to the vertex that
   survives; that vertex takes fast-simplification's quadric-optimal position. Collapses
   that fold two triangles onto the same three vertices, same winding, keep one. When that
   stops short of the target, `attempts` lists the next tries: the bounding box's unit cube
   (long thin triangles block every collapse otherwise) and, for the only primitive of its
   mesh, borders that slide along themselves (`border_walls`). A skinned primitive is also
   collapsed as its most bent pose shows it (`simplify.posed_collapses`);
   `simplify.simplify_primitive` keeps whichever of the two deviates least at rest and posed.
3. `unweld.unweld`: every corner of a surviving triangle takes the attributes of an original
   vertex of its triangle's chart: the surviving vertex's own wedge on that chart (the one
   nearest in attribute space to the corner's original wedge, when a seam runs inside the
   chart) or, where a collapse moved the seam, the wedge on that chart of the collapsed
   vertex nearest to the surviving position. Corners of different charts never share a
   vertex, so a seam stays split and no triangle takes texture coordinates from across it.
   All wedges of a surviving vertex share its position, skin influences and morph offsets,
   so no crack opens, at rest or animated.
4. `deviation.surface_deviation`: the two-sided distance between the original and the
   simplified surface, at area-weighted random samples of each surface plus all its
   vertices, to the exact closest point of the other (trimesh). `simplify_primitive` takes
   it at rest, for every morph target at full weight and, for skinned primitives, at the
   most bent frames of the animations (`poses.animated_poses`); `max_error_rel` bounds all
   of them.

`decimate.decimate_asset` applies this to every triangle primitive of an asset (read and
written by `primitive_io`) and `Decimation.apply` writes the results into a document.

Module order (each imports only those before it): weld, collapse, unweld, deviation,
primitive_io, simplify, poses, decimate. Importing this package does not load the
simplifier stack (trimesh, scipy, fast-simplification): `decimate_asset` does.
"""

from ..gltf.primitives import triangle_count
from .decimate import Decimation, PrimitiveReport, decimate_asset
from .poses import animated_poses

__all__ = [
    "Decimation",
    "PrimitiveReport",
    "animated_poses",
    "decimate_asset",
    "triangle_count",
]
