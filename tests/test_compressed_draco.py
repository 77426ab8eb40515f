"""Every real asset made into a Draco input by `gltf-transform draco` (KHR_draco_mesh_compression:
every mesh primitive one Draco bitstream, its vertices reordered and deduplicated): read,
measured as the uncompressed file, culled, the mesh data written back as it came
(compressed_inputs.check_compressed_asset). Skipped with the reason when ../shared is absent."""

from __future__ import annotations

from pathlib import Path

import pytest
from compressed_inputs import check_compressed_asset, maker
from conftest import REAL_ASSETS


@pytest.fixture(scope="module")
def made(tmp_path_factory: pytest.TempPathFactory):
    return maker(tmp_path_factory)


@pytest.mark.parametrize("source", REAL_ASSETS)
def test_a_draco_input_is_read_and_culled(source: Path, tmp_path: Path, made) -> None:
    check_compressed_asset("draco", source, tmp_path / "out.glb", made)
