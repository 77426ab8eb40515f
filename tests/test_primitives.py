"""gltf/primitives.py: a primitive's triangles and its skin influences, one rule for
measurement and decimation.

The skin is JOINTS_0/WEIGHTS_0 … JOINTS_{n-1}/WEIGHTS_{n-1} up to the first missing pair: a
primitive with sets 0 and 2 (no set 1) is skinned by set 0 alone, by the probes the error
is measured on and by decimation alike. Before, decimation also blended set 2 in.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gltf_framecull.anim.pose import transform_points
from gltf_framecull.gltf.accessors import (
    ELEMENT_ARRAY_BUFFER,
    FLOAT,
    UNSIGNED_BYTE,
    UNSIGNED_SHORT,
    AccessorWriter,
)
from gltf_framecull.gltf.document import Asset
from gltf_framecull.gltf.primitives import (
    TRIANGLE_FAN,
    TRIANGLE_STRIP,
    TRIANGLES,
    influence_sets,
    read_influences,
    read_triangles,
    triangle_list,
)
from gltf_framecull.measure.probes import Probes, mesh_points, probe_positions, skin_data
from gltf_framecull.mesh import decimate_asset
from gltf_framecull.mesh.poses import skin_matrices
from gltf_framecull.mesh.primitive_io import blends, read_primitive

SIDE = 12  # grid vertices per side: 2 · 11² = 242 triangles
LIFT = np.array([0.0, 0.0, 1.0])  # how far the second joint moves in the pose


def gapped_skin_asset() -> Asset:
    """A flat grid [0, 1]² skinned with JOINTS_0/WEIGHTS_0 (every vertex fully on joint 0)
    and a stray JOINTS_2/WEIGHTS_2 (every vertex on joint 1 by a random weight), no set 1.
    Nodes: 0 the mesh (skin 0), 1 and 2 the skin's joints 0 and 1."""
    u, v = np.meshgrid(np.linspace(0, 1, SIDE), np.linspace(0, 1, SIDE), indexing="xy")
    positions = np.column_stack([u.ravel(), v.ravel(), np.zeros(u.size)])
    cells = np.arange(SIDE * SIDE).reshape(SIDE, SIDE)[:-1, :-1].ravel()
    quads = np.column_stack([cells, cells + 1, cells + SIDE + 1, cells + SIDE])
    triangles = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    count = positions.shape[0]
    one = np.zeros((count, 4))
    one[:, 0] = 1.0
    stray = np.zeros((count, 4))
    stray[:, 0] = np.random.default_rng(0).uniform(0.2, 1.0, count)
    doc: dict = {"asset": {"version": "2.0"}, "buffers": [{}]}
    writer = AccessorWriter(doc, 0, view_per_accessor=True)
    attributes = {
        "POSITION": writer.add_stored(positions, FLOAT, bounds=True),
        "JOINTS_0": writer.add_stored(np.zeros((count, 4)), UNSIGNED_BYTE),
        "WEIGHTS_0": writer.add_stored(one, FLOAT),
        "JOINTS_2": writer.add_stored(np.repeat([[1, 0, 0, 0]], count, axis=0), UNSIGNED_BYTE),
        "WEIGHTS_2": writer.add_stored(stray, FLOAT),
    }
    indices = writer.add_stored(
        triangles.reshape(-1, 1), UNSIGNED_SHORT, target=ELEMENT_ARRAY_BUFFER
    )
    data = writer.finish()
    doc["buffers"][0]["byteLength"] = len(data)
    doc["meshes"] = [{"primitives": [{"attributes": attributes, "indices": indices}]}]
    doc["nodes"] = [{"mesh": 0, "skin": 0}, {}, {}]
    doc["skins"] = [{"joints": [1, 2]}]
    doc["scenes"] = [{"nodes": [0, 1, 2]}]
    return Asset(Path("gapped.gltf"), doc, [data], Path("."))


def lifted_world() -> np.ndarray:
    """Every node's world matrix [1, 3, 4, 4] in a pose with joint 1 (node 2) lifted."""
    world = np.tile(np.eye(4), (1, 3, 1, 1))
    world[0, 2, :3, 3] = LIFT
    return world


def test_influence_sets_stop_at_the_first_missing_pair() -> None:
    names = {"JOINTS_0": 0, "WEIGHTS_0": 1, "JOINTS_2": 2, "WEIGHTS_2": 3, "JOINTS_1": 4}
    assert influence_sets(names) == [("JOINTS_0", "WEIGHTS_0")]
    assert influence_sets({"JOINTS_0": 0, "WEIGHTS_1": 1}) == []
    both = {f"{k}_{n}": 0 for k in ("JOINTS", "WEIGHTS") for n in (0, 1)}
    assert influence_sets(both) == [("JOINTS_0", "WEIGHTS_0"), ("JOINTS_1", "WEIGHTS_1")]


def test_gapped_sets_skin_the_same_for_measurement_and_decimation() -> None:
    """Set 2 is not skin: measurement's probes and decimation's blended matrices both move
    every vertex by joint 0 alone, which stays put, so the posed grid is the rest grid."""
    asset = gapped_skin_asset()
    attributes = asset.gltf["meshes"][0]["primitives"][0]["attributes"]
    joints, weights = read_influences(asset, attributes)
    assert joints.shape == weights.shape == (SIDE * SIDE, 4)
    world = lifted_world()
    (points,) = mesh_points(asset)
    assert np.array_equal(points.weights, weights)
    inverse_binds, skin_joints = skin_data(asset)
    probes = Probes([points], inverse_binds=inverse_binds, skin_joints=skin_joints)
    measured = probe_positions(probes, world, {})[0]
    read = read_primitive(asset, asset.gltf["meshes"][0]["primitives"][0])
    matrices = skin_matrices(asset, world, {0})[0]
    decimated = transform_points(blends(read.attributes, matrices)[0], read.positions)
    np.testing.assert_allclose(measured, read.positions, atol=1e-6)
    np.testing.assert_allclose(decimated, read.positions, atol=1e-12)


def test_gapped_sets_decimate_flat_in_the_pose() -> None:
    """Decimation measures the pose as measurement sees it: the grid stays flat there, so
    its deviations are none (blending set 2 in, every vertex rose by its own amount, and the
    halved grid deviated from that rough surface by 6% of its size, and 9% at rest)."""
    asset = gapped_skin_asset()
    done = decimate_asset(asset, 0.5, None, lifted_world())
    (report,) = done.reports
    assert report.status == "decimated", report.note
    assert report.triangles_after < report.triangles_before
    assert report.posed_deviation_rel is not None
    assert report.posed_deviation_rel < 1e-9
    assert report.deviation_rel < 1e-9


def test_triangle_modes() -> None:
    indices = np.arange(6)
    assert triangle_list(indices, TRIANGLES).tolist() == [[0, 1, 2], [3, 4, 5]]
    assert triangle_list(indices[:5], TRIANGLE_STRIP).tolist() == [[0, 1, 2], [1, 2, 3], [2, 3, 4]]
    assert triangle_list(indices[:4], TRIANGLE_FAN).tolist() == [[0, 1, 2], [0, 2, 3]]
    assert triangle_list(indices, 1).shape == (0, 3)
    asset = gapped_skin_asset()
    primitive = asset.gltf["meshes"][0]["primitives"][0]
    assert read_triangles(asset, primitive, SIDE * SIDE).shape == (2 * (SIDE - 1) ** 2, 3)
