"""Values too large to measure (pipeline/magnitude.py): finite numbers that would make the
measured error Infinity or NaN are refused with exit 2, one line and a pointer; large but
measurable ones run, and no report (summary, --json, HTML) holds a NaN or an infinity."""

from __future__ import annotations

import dataclasses
import json
import math
import re

import numpy as np
import pytest
from strict_cases import edited, edited_floats, set_path
from test_strict import assert_refused, run

from gltf_framecull.anim.sample import Sampler, sample
from gltf_framecull.pipeline import steps
from gltf_framecull.pipeline.magnitude import _curve_bound, _curve_bounds, _row_norms
from gltf_framecull.shell import cli

TOO_LARGE = ": values too large to measure"
NOT_FINITE = re.compile(r"\b(NaN|-?Infinity|nan|-?inf)\b")


def _matrix(doc: dict) -> None:
    node = doc["nodes"][0]
    for key in ("translation", "rotation", "scale"):
        node.pop(key)
    node["matrix"] = [1e300, 0, 0, 0, 0, 1e300, 0, 0, 0, 0, 1e300, 0, 0, 0, 0, 1]


def _scales(doc: dict) -> None:
    doc["nodes"][1]["scale"] = doc["nodes"][2]["scale"] = [1e10] * 3  # each measurable


JSON_EDITS = [  # (fixture, edit, pointer): numbers of the JSON (float64)
    ("chain.glb", ("/nodes/0/translation", [1e300, 0, 0]), "/nodes/0/translation"),
    ("chain.glb", ("/nodes/0/translation", [0, 0, 1e308]), "/nodes/0/translation"),
    ("chain.glb", ("/nodes/0/scale", [1e200] * 3), "/nodes/0/scale"),
    ("chain.glb", ("/nodes/2/translation", [0, 1e300, 0]), "/nodes/2/translation"),
    # the root at the limit itself, its children's 0.25 steps tip node 2 over: the root
    ("chain.glb", ("/nodes/0/translation", [1e15, 0, 0]), "/nodes/0/translation"),
    ("chain.glb", _scales, "/nodes/2/scale"),  # 2 · 1e10 · 1e10 at node 2
    ("chain.glb", _matrix, "/nodes/0/matrix"),
    ("chain.glb", ("/nodes/0/rotation", [1e300, 0, 0, 1e300]), "/nodes/0/rotation"),
    ("chain.glb", ("/nodes/0/rotation", [10**300, 0, 0, 10**300]), "/nodes/0/rotation"),
    ("quantized.glb", ("/nodes/6/translation", [1e300, 0, 0]), "/nodes/6/translation"),
    ("quantized.glb", ("/nodes/6/weights", [1e300, 1e300]), "/nodes/6/weights"),
    ("quantized.glb", ("/meshes/1/weights", [1e300, 0]), "/meshes/1/weights"),
]  # fmt: skip
FLOAT_EDITS = [  # (accessor of chain.glb, {component: value}, pointer): float32 data
    (0, {1: 3e38}, "/meshes/0/primitives/0/attributes/POSITION"),
    (0, {1: 3e38, 4: -3e38}, "/meshes/0/primitives/0/attributes/POSITION"),
    (3, {0: 3e38}, "/meshes/0/primitives/0/attributes/WEIGHTS_0"),
    (5, {13: 3e38}, "/skins/0/inverseBindMatrices"),  # a translation
    (5, {0: 1e30, 5: 1e30, 10: 1e30}, "/skins/0/inverseBindMatrices"),  # a scale
    (11, {1: 3e38}, "/animations/0/samplers/4/output"),  # node 1's translation keys
]


def _edit(change):
    if callable(change):
        return change
    return lambda doc: set_path(doc, *change)


@pytest.mark.parametrize(
    ("fixture", "change", "pointer"), JSON_EDITS, ids=[f"{p}-{i}" for i, (_, _, p) in
                                                       enumerate(JSON_EDITS)],
)  # fmt: skip
@pytest.mark.parametrize("flags", [(), ("--keys", "per-channel"), ("--keep", "0.5")])
def test_json_values_too_large_are_refused(
    capsys, synthetic, tmp_path, fixture, change, pointer, flags
) -> None:
    source = edited(synthetic / fixture, tmp_path / "in.glb", _edit(change))
    assert_refused(capsys, source, tmp_path / "out.glb", pointer + TOO_LARGE, *flags)


@pytest.mark.parametrize(("accessor", "values", "pointer"), FLOAT_EDITS)
@pytest.mark.parametrize("flags", [(), ("--keys", "per-channel"), ("--keep", "0.5")])
def test_float_data_too_large_is_refused(
    capsys, synthetic, tmp_path, accessor, values, pointer, flags
) -> None:
    source = edited_floats(synthetic / "chain.glb", tmp_path / "in.glb", accessor, values)
    assert_refused(capsys, source, tmp_path / "out.glb", pointer + TOO_LARGE, *flags)


def test_keep_invalid_leaves_an_animation_too_large_unchanged(capsys, synthetic, tmp_path):
    source = edited_floats(synthetic / "chain.glb", tmp_path / "in.glb", 11, {1: 3e38})
    code = cli.main([str(source), str(tmp_path / "out.glb"), "--keep-invalid", "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert not NOT_FINITE.search(out)
    animation = json.loads(out)["animations"][0]
    assert animation["status"] == "unchanged"
    assert "/animations/0/samplers/4/output: values too large to measure" in animation["note"]


KEPT = [  # large or small, but measurable
    ("/nodes/0/translation", [1e12, 0, 0]),  # far from the origin
    ("/nodes/0/scale", [1e-200] * 3),  # everything collapsed to a point
    ("/nodes/0/scale", [1e6] * 3),  # 2 · 1e6 · the chain's 1.1 m
]


@pytest.mark.parametrize(("where", "value"), KEPT, ids=[f"{w}={v[0]:g}" for w, v in KEPT])
def test_large_but_measurable_values_give_finite_reports(
    capsys, synthetic, tmp_path, where, value
) -> None:
    source = edited(
        synthetic / "chain.glb", tmp_path / "in.glb", lambda d: set_path(d, where, value)
    )
    for flags in ((), ("--keep", "0.5"), ("--json",), ("--json", "--keys", "per-channel")):
        assert cli.main([str(source), str(tmp_path / "out.glb"), *flags]) == 0
        out = capsys.readouterr().out
        assert not NOT_FINITE.search(out), out
        if "--json" in flags:
            report = json.loads(out, parse_constant=lambda name: pytest.fail(name))
            assert np.isfinite([report["max_vertex_error"], report["model_size"]]).all()


def test_the_html_report_holds_no_nan(capsys, synthetic, tmp_path) -> None:
    pytest.importorskip("matplotlib")
    source = edited(
        synthetic / "chain.glb", tmp_path / "in.glb",
        lambda d: set_path(d, "/nodes/0/translation", [1e12, 0, 0]),
    )  # fmt: skip
    page = tmp_path / "report.html"
    assert cli.main([str(source), str(tmp_path / "out.glb"), "--report", str(page)]) == 0
    text = re.sub(r"data:[^\"')]+", "", page.read_text())  # embedded images aside
    assert not NOT_FINITE.search(text)


def test_a_nan_in_the_report_is_a_bug_not_a_result(capsys, synthetic, tmp_path, monkeypatch):
    """What the bounds miss must not print a NaN with exit 0: exit 3, one line."""
    measure = steps.vertex_error

    def broken(*args):
        return dataclasses.replace(measure(*args), joint_maximum=float("nan"))

    monkeypatch.setattr(steps, "vertex_error", broken)
    code, lines = run(capsys, synthetic / "chain.glb", tmp_path / "out.glb")
    assert code == 3 and len(lines) == 1, lines
    assert "internal error, please report" in lines[0] and "max_joint_error is nan" in lines[0]
    assert not (tmp_path / "out.glb").exists()


def test_the_cubic_bound_holds_the_curve() -> None:
    """Keys 1 at t = 0 and 1 at t = 2, out-tangent 5 at the first, in-tangent −5 at the
    second: a bump to 1 + 2 · 5 · u(1 − u) = 3.5 at t = 1, within the bound max |v| +
    2 · Δt · max |tangent| = 1 + 2 · 2 · 5 = 21."""
    values = np.array([[[0.0], [1.0], [5.0]], [[-5.0], [1.0], [0.0]]])
    spline = Sampler(np.array([0.0, 2.0]), values, "CUBICSPLINE", "translation")
    assert _curve_bound(spline).tolist() == [21.0]
    curve = sample(spline, np.linspace(0.0, 2.0, 2001))
    assert np.abs(curve).max() == pytest.approx(3.5)


def test_row_norms_are_the_lengths_without_overflow() -> None:
    """Against math.hypot (exact to an ulp, no overflow), from 1e-300 to 1e307; rows
    beyond float64 are infinite, as hypot's are; zero rows are zero."""
    rng = np.random.default_rng(3)
    rows = rng.standard_normal((3000, 3)) * 10.0 ** rng.integers(-300, 307, (3000, 1))
    rows[::5, 1] = 0.0
    rows[7] = 0.0
    expected = [math.hypot(*row) for row in rows]
    np.testing.assert_allclose(_row_norms(rows), expected, rtol=1e-15, atol=0.0)
    huge = np.full((1, 3), 1.7e308)
    assert _row_norms(huge)[0] == math.hypot(*huge[0]) == math.inf


def test_curve_bounds_of_an_animation_are_each_samplers_own() -> None:
    """The samplers' bounds made at once (STEP and LINEAR ones grouped by width, splines
    alone) equal `_curve_bound` of each."""
    rng = np.random.default_rng(4)
    samplers = {}
    for index, (width, kind, keys) in enumerate(
        [(3, "LINEAR", 5), (4, "STEP", 1), (3, "STEP", 7), (4, "LINEAR", 3), (2, "LINEAR", 4),
         (3, "CUBICSPLINE", 4)]
    ):  # fmt: skip
        shape = (keys, 3, width) if kind == "CUBICSPLINE" else (keys, width)
        values = rng.standard_normal(shape) * 10.0 ** rng.integers(-3, 4)
        samplers[index] = Sampler(np.arange(keys, dtype=float), values, kind, "translation")
    found = _curve_bounds(samplers)
    assert found.keys() == samplers.keys()
    for index, sampler in samplers.items():
        assert np.array_equal(found[index], _curve_bound(sampler)), index
