"""The byte layout of accessor elements (glTF 2.0 §3.6.2): component types, element types,
matrix column padding. Shared by the accessor reader (accessors.py) and the strict reader."""

from __future__ import annotations

from typing import Any

import numpy as np

COMPONENT_DTYPES: dict[int, np.dtype[Any]] = {
    5120: np.dtype("<i1"),
    5121: np.dtype("<u1"),
    5122: np.dtype("<i2"),
    5123: np.dtype("<u2"),
    5125: np.dtype("<u4"),
    5126: np.dtype("<f4"),
}
TYPE_COMPONENTS: dict[str, int] = {
    "SCALAR": 1,
    "VEC2": 2,
    "VEC3": 3,
    "VEC4": 4,
    "MAT2": 4,
    "MAT3": 9,
    "MAT4": 16,
}


def column_layout(type_name: str, component_size: int) -> tuple[int, int, int]:
    """(columns, rows, padded column bytes) of one element; vectors are one column."""
    if type_name.startswith("MAT"):
        n = int(type_name[3])
        return n, n, (n * component_size + 3) & ~3
    count = TYPE_COMPONENTS[type_name]
    return 1, count, count * component_size


def element_size(accessor: dict[str, Any]) -> int:
    """Bytes of one element, including the matrix column padding the spec requires."""
    dtype = COMPONENT_DTYPES[accessor["componentType"]]
    columns, _, column_bytes = column_layout(accessor["type"], dtype.itemsize)
    return columns * column_bytes
