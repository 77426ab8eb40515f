"""Every real asset made into a meshopt input by `gltfpack -c -noq` (EXT_meshopt_compression,
every bufferView compressed, the decoded layout in a fallback buffer without data): read,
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
def test_a_meshopt_input_is_read_and_culled(source: Path, tmp_path: Path, made) -> None:
    check_compressed_asset("meshopt", source, tmp_path / "out.glb", made)
