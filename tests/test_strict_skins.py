"""Skins the strict reader refuses (gltf/semantics.py): duplicate joints, fewer inverse bind
matrices than joints, non-finite, singular or non-affine inverse bind matrices; and the
ones it keeps: any uniform scale (millimetre or kilometre rigs), stretched axes."""

from __future__ import annotations

from pathlib import Path

import pytest
from strict_cases import assert_refused, edited, edited_floats, run, set_path

IBM = 5  # chain.glb's inverse bind matrices: 5 identities translated by (0, -0.25 k, 0)
M3 = 16 * 3  # the first component of matrix 3 (column-major)
SCALE = (0, 5, 10)  # the diagonal of a matrix's 3×3 part
TRANSLATION_Y = 13  # its y translation


def matrix3(values: dict[int, float]) -> dict[int, float]:
    return {M3 + k: v for k, v in values.items()}


def scaled(factors: tuple[float, float, float]) -> dict[int, float]:
    """Every matrix k with its 3×3 part diag(factors), its translation −0.25 k · factor y."""
    values = {}
    for k in range(5):
        for axis, component in enumerate(SCALE):
            values[16 * k + component] = factors[axis]
        values[16 * k + TRANSLATION_Y] = -0.25 * k * factors[1]
    return values


WHERE = "/skins/0/inverseBindMatrices: "
REFUSED = [
    ("zero", matrix3({0: 0.0, 5: 0.0, 10: 0.0}), "matrix 3 is singular"),
    ("flat", matrix3({10: 0.0}), "matrix 3 is singular"),
    ("parallel", matrix3({4: 1.0, 5: 0.0}), "matrix 3 is singular"),  # column 1 = column 0
    ("nearly", matrix3({10: 1e-7}), "matrix 3 is singular"),  # 1e-7 < 1e-6 × 1
    ("nan", {16 * 2 + 5: float("nan")}, "holds values that are not finite"),
    ("last-row", matrix3({3: 0.5}), "matrix 3 has the last row (0.5, 0, 0, 1), not (0, 0, 0, 1)"),
    ("w", matrix3({15: 2.0}), "matrix 3 has the last row (0, 0, 0, 2), not (0, 0, 0, 1)"),
]


@pytest.mark.parametrize(("name", "values", "expected"), REFUSED, ids=[r[0] for r in REFUSED])
def test_bad_inverse_bind_matrices_are_refused(
    capsys, synthetic: Path, tmp_path: Path, name: str, values: dict, expected: str
) -> None:
    source = edited_floats(synthetic / "chain.glb", tmp_path / "in.glb", IBM, values)
    assert_refused(capsys, source, tmp_path / "out.glb", WHERE + expected)


def test_fewer_matrices_than_joints_are_refused(capsys, synthetic: Path, tmp_path: Path) -> None:
    source = edited(
        synthetic / "chain.glb", tmp_path / "in.glb", lambda d: set_path(d, "/accessors/5/count", 4)
    )
    assert_refused(capsys, source, tmp_path / "out.glb", WHERE + "4 matrices for 5 joints")


def test_a_duplicate_joint_is_named_by_its_pointer(capsys, synthetic, tmp_path) -> None:
    source = edited(
        synthetic / "chain.glb", tmp_path / "in.glb", lambda d: set_path(d, "/skins/0/joints/4", 2)
    )
    expected = "/skins/0/joints/4: node 2 is joint 1 already"
    assert_refused(capsys, source, tmp_path / "out.glb", expected)


KEPT = [
    ("millimetre", scaled((1e-3, 1e-3, 1e-3))),  # |det| = 1e-9: no absolute epsilon
    ("kilometre", scaled((1e3, 1e3, 1e3))),
    ("stretched", scaled((1.0, 1e-3, 1.0))),  # σ_min / σ_max = 1e-3
    ("last-row-noise", matrix3({3: 1e-7, 7: -1e-7})),  # within LAST_ROW_TOLERANCE
]


@pytest.mark.parametrize(("name", "values"), KEPT, ids=[k[0] for k in KEPT])
def test_sound_inverse_bind_matrices_are_kept(capsys, synthetic, tmp_path, name, values) -> None:
    source = edited_floats(synthetic / "chain.glb", tmp_path / "in.glb", IBM, values)
    code, lines = run(capsys, source, tmp_path / "out.glb")
    assert code == 0, lines
    assert (tmp_path / "out.glb").exists()
