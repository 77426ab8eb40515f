"""Defects found reading the strict reader (framing.py, source.py, semantics.py): inputs that
raised something other than the reader's error, or blew up memory from a small file."""

from __future__ import annotations

import json
import re

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from strict_cases import assert_refused, edited, glb_parts, json_text_glb, run, set_path

from gltf_framecull.gltf.framing import has_digit_run, nesting_depth

HUGE = "1" + "0" * 400  # an integer literal beyond float64 (OverflowError in numpy before)


@pytest.mark.parametrize(
    "where",
    ["/nodes/0/translation/0", "/nodes/0/scale/1", "/nodes/0/rotation/3", "/nodes/6/weights/0",
     "/accessors/0/min/0"],
)  # fmt: skip
def test_integers_beyond_float64_are_not_finite(capsys, synthetic, tmp_path, where) -> None:
    doc, binary = glb_parts(synthetic / "chain.glb")
    doc["nodes"][6]["weights"] = [0]
    set_path(doc, where, "@@")
    source = json_text_glb(tmp_path / "in.glb", json.dumps(doc).replace('"@@"', HUGE), binary)
    assert_refused(capsys, source, tmp_path / "out.glb", f"{where}: number is not finite")


def test_integers_within_float64_stay_integers(capsys, synthetic, tmp_path) -> None:
    """A 308-digit integer is a float64 (1e307): kept as the number it is, no refusal."""
    doc, binary = glb_parts(synthetic / "chain.glb")
    doc["extras"] = {"big": "@@"}
    text = json.dumps(doc).replace('"@@"', "1" + "0" * 307)
    source = json_text_glb(tmp_path / "in.glb", text, binary)
    assert run(capsys, source, tmp_path / "out.glb")[0] == 0
    written, _ = glb_parts(tmp_path / "out.glb")
    assert written["extras"]["big"] == 10**307


def test_has_digit_run_by_hand() -> None:
    assert [has_digit_run(t, 4) for t in (b"", b"ab", b"a12b3456c", b"a12b345c", b"7" * 400)] == [
        False, False, True, False, True,
    ]  # fmt: skip


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=64), st.integers(min_value=0, max_value=8))
def test_has_digit_run_matches_a_regex(text, length) -> None:
    """Against the longest run of [0-9] found by a regular expression, on any bytes."""
    longest = max((len(run) for run in re.findall(rb"[0-9]+", text)), default=0)
    assert has_digit_run(text, length) == (longest >= length)


def _depth_by_characters(text: str) -> int:
    """The nesting depth of JSON text, one character at a time (the reference)."""
    depth = deepest = 0
    in_string = escaped = False
    for char in text:
        if in_string:
            in_string = escaped or char != '"'
            escaped = not escaped and char == "\\"
        elif char == '"':
            in_string = True
        elif char in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif char in "]}":
            depth -= 1
    return deepest


_TRICKY = st.text(alphabet='[]{}"\\\\ab\u00e9\u2028', max_size=8)  # brackets, quotes in strings
_JSON = st.recursive(
    st.none() | st.integers() | _TRICKY,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(_TRICKY, inner, max_size=4),
    max_leaves=30,
)


@settings(max_examples=300, deadline=None)
@given(_JSON, st.booleans())
def test_nesting_depth_skips_strings(value, ascii_only) -> None:
    """Brackets inside strings, escaped quotes and backslashes do not count."""
    text = json.dumps(value, ensure_ascii=ascii_only)
    assert nesting_depth(text.encode()) == _depth_by_characters(text)


@pytest.mark.parametrize("uri", ["//[x/a.png", "http://[::1"])
@pytest.mark.parametrize("holder", ["/images", "/buffers/1"])
def test_a_malformed_uri_is_bad_input(capsys, synthetic, tmp_path, uri, holder) -> None:
    """urlsplit raises ValueError on an unclosed IPv6 host (exit 3 before)."""

    def edit(doc):
        if holder == "/images":
            doc["images"] = [{"uri": uri}]
        else:
            doc["buffers"].append({"byteLength": 4, "uri": uri})

    source = edited(synthetic / "chain.glb", tmp_path / "in.glb", edit)
    where = "/images/0/uri" if holder == "/images" else "/buffers/1/uri"
    assert_refused(capsys, source, tmp_path / "out.glb", f"{where}: URI {uri!r} is not a valid URI")


def test_accessors_without_data_are_bounded_together(capsys, synthetic, tmp_path) -> None:
    """Each accessor without a bufferView stands for zeros: 80 MB each is under the limit
    of one (128 MiB), two are over it in all. (A 22 KB file of such accessors used as 30
    morph targets took 4 GB before.)"""

    def edit(doc):
        first = len(doc["accessors"])
        doc["accessors"] += [{"componentType": 5126, "count": 5_000_000, "type": "VEC4"}] * 2
        doc["extras"] = {"first": first}

    source = edited(synthetic / "chain.glb", tmp_path / "in.glb", edit)
    first = glb_parts(source)[0]["extras"]["first"]
    expected = f"/accessors/{first + 1}: 5000000 elements without data (over 134217728 bytes"
    assert_refused(capsys, source, tmp_path / "out.glb", expected)


def _with_text(synthetic, tmp_path, where: str, literal: str):
    """chain.glb with the JSON text `literal` at `where` (a string JSON itself would not
    write as given)."""
    doc, binary = glb_parts(synthetic / "chain.glb")
    set_path(doc, where, "@@")
    text = json.dumps(doc).replace('"@@"', literal)
    return json_text_glb(tmp_path / "in.glb", text, binary)


def test_a_lone_surrogate_is_refused(capsys, synthetic, tmp_path) -> None:
    """\\ud800 alone is no character: UTF-8 cannot write it back (exit 3 before)."""
    source = _with_text(synthetic, tmp_path, "/nodes/0/name", '"a\\ud800b"')
    assert_refused(capsys, source, tmp_path / "out.glb", "/nodes/0/name: a \\u escape is half")
    source = _with_text(synthetic, tmp_path, "/extras", '{"\\udfff": 1}')
    assert_refused(capsys, source, tmp_path / "out.glb", "/extras/\\udfff: a \\u escape is half")


def test_a_surrogate_pair_is_one_character(capsys, synthetic, tmp_path) -> None:
    source = _with_text(synthetic, tmp_path, "/nodes/0/name", '"a\\ud83d\\ude00b"')
    assert run(capsys, source, tmp_path / "out.glb")[0] == 0
    assert glb_parts(tmp_path / "out.glb")[0]["nodes"][0]["name"] == "a\U0001f600b"


def test_a_refusal_is_one_line_whatever_the_names_hold(capsys, synthetic, tmp_path) -> None:
    source = edited(
        synthetic / "chain.glb", tmp_path / "in.glb",
        lambda d: set_path(d, "/meshes/0/primitives/0/attributes/_A\nB", 99),
    )  # fmt: skip
    expected = "/meshes/0/primitives/0/attributes/_A\\nB: 99 is not a valid index"
    assert_refused(capsys, source, tmp_path / "out.glb", expected)
