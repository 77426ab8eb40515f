"""Animations planned and measured in forked processes (pipeline/fork.py): the same bytes,
the same refusals, as one by one."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from strict_cases import edited_floats, glb_parts, run

from gltf_framecull.pipeline import fork, steps


def _pid_or_raise(item: int) -> int:
    if item == 3:
        raise ValueError("item 3 fails")
    return os.getpid()


def test_ahead_runs_in_other_processes_and_leaves_failures_to_the_caller(monkeypatch) -> None:
    monkeypatch.setattr(fork, "cores", lambda: 2)
    done = fork.ahead(_pid_or_raise, [0, 1, 2, 3, 4], fork.FORK_MIN_KEYS)
    assert sorted(done) == [0, 1, 2, 4]  # the failing item is the caller's to run and raise
    assert os.getpid() not in done.values()


def test_ahead_does_nothing_where_forking_does_not_pay(monkeypatch) -> None:
    monkeypatch.setattr(fork, "cores", lambda: 2)
    assert fork.ahead(_pid_or_raise, [0, 1], fork.FORK_MIN_KEYS - 1) == {}  # too little work
    assert fork.ahead(_pid_or_raise, [0], 10**9) == {}  # one task
    monkeypatch.setattr(fork, "cores", lambda: 1)
    assert fork.ahead(_pid_or_raise, [0, 1], 10**9) == {}  # one core


def _forced(monkeypatch, forking: bool) -> list[int]:
    """Fork whatever the work (forking) or never; the sizes of what came back forked."""
    monkeypatch.setattr(fork, "cores", lambda: 2)
    monkeypatch.setattr(fork, "FORK_MIN_KEYS", 0 if forking else 10**12)
    sizes: list[int] = []

    def counted(task, items, keys):
        found = fork.ahead(task, items, keys)
        sizes.append(len(found))
        return found

    monkeypatch.setattr(steps, "ahead", counted)
    return sizes


@pytest.mark.parametrize("flags", [(), ("--compress", "meshopt"), ("--keep", "0.5")])
def test_forked_animations_write_the_same_bytes(
    capsys, monkeypatch, synthetic: Path, tmp_path: Path, flags
) -> None:
    outputs = []
    for forking in (False, True):
        sizes = _forced(monkeypatch, forking)
        out = tmp_path / f"out_{forking}.glb"
        code, lines = run(capsys, synthetic / "multi.glb", out, *flags)
        assert code == 0, lines
        assert (max(sizes) > 0) == forking  # plans and measures did come from other processes
        outputs.append(out.read_bytes())
    assert outputs[0] == outputs[1]


@pytest.mark.parametrize("keep_invalid", [False, True])
def test_forked_animations_refuse_as_one_by_one(
    capsys, monkeypatch, synthetic: Path, tmp_path: Path, keep_invalid: bool
) -> None:
    """The second animation's last sampler has key times that do not increase (found when
    it is planned, not by the reader)."""
    doc, _ = glb_parts(synthetic / "multi.glb")
    times = doc["animations"][1]["samplers"][4]["input"]
    assert all(s["input"] != times for s in doc["animations"][0]["samplers"])
    source = edited_floats(synthetic / "multi.glb", tmp_path / "bad.glb", times, {1: 0.0})
    flags = ("--keep-invalid",) if keep_invalid else ()
    seen = []
    for forking in (False, True):
        _forced(monkeypatch, forking)
        out = tmp_path / f"out_{forking}.glb"
        code, lines = run(capsys, source, out, *flags)
        seen.append((code, lines, out.read_bytes() if out.exists() else None))
    assert seen[0] == seen[1]
    code, lines, written = seen[0]
    if keep_invalid:
        assert code == 0 and written is not None
    else:
        assert code == 2 and written is None
        expected = "/animations/1/samplers/4/input: key times are negative or not strictly"
        assert expected in lines[0], lines
