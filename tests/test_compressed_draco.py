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


def test_a_draco_input_of_quantized_attributes_is_read(synthetic: Path, tmp_path: Path, made):
    """gltf-transform draco of a KHR_mesh_quantization file (int16 positions, int8 normals):
    Draco's decoder gives those attributes as floats holding the integers, which are the
    accessors' values; the file is read and culled like the uncompressed one (it was
    refused as "decodes to float32 values, accessor 1 stores int16")."""
    check_compressed_asset("draco", synthetic / "quantized.glb", tmp_path / "out.glb", made)
