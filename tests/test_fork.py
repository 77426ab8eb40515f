"""Tasks spread over forked copies (gltf_framecull/fork.py): the same results, the same
bytes, the same refusals, as one by one."""

from __future__ import annotations

import mmap
import os
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from strict_cases import edited_floats, glb_parts, run

from gltf_framecull import fork, read_asset
from gltf_framecull.anim.pose import world_matrices
from gltf_framecull.anim.stack import Stacked, rest_transforms
from gltf_framecull.gltf.scene import node_parents
from gltf_framecull.measure import metrics
from gltf_framecull.measure.probes import build_probes, model_size
from gltf_framecull.pipeline import steps


def _pid_or_raise(item: int) -> tuple[int, int]:
    if item == 5:
        raise ValueError("item 5 fails")
    return item, os.getpid()


def test_spread_raises_in_order(monkeypatch) -> None:
    monkeypatch.setattr(fork, "cores", lambda: 2)
    found = []
    with (
        pytest.raises(ValueError, match="item 5 fails"),
        fork.spread(_pid_or_raise, list(range(7)), True) as result,
    ):
        for item in range(7):
            found.append(result(item))
    assert [item for item, _ in found] == [0, 1, 2, 3, 4]  # in order, up to the failing one


def _slow_first(item: int) -> tuple[int, int]:
    time.sleep(0.5 if item == 0 else 0.01)
    return item, os.getpid()


def test_spread_shares_the_items_as_they_are_done(monkeypatch) -> None:
    """Equal weights would give this process items 0 to 3 and the copy 4 to 7; item 0 takes
    50 times longer than the others, so while this process makes it, the copy makes every
    other item, from the last down, and this process finds them made."""
    monkeypatch.setattr(fork, "cores", lambda: 2)
    with fork.spread(_slow_first, list(range(8)), True) as result:
        found = [result(item) for item in range(8)]
    assert [item for item, _ in found] == list(range(8))
    assert found[0][1] == os.getpid()
    assert {pid for _, pid in found[1:]} == {found[7][1]} != {os.getpid()}


def _unpicklable_in_copies(item: int) -> tuple[int, int, object]:
    return item, os.getpid(), lambda: item  # a local function does not pickle


def test_a_result_a_copy_cannot_send_is_made_here(monkeypatch) -> None:
    monkeypatch.setattr(fork, "cores", lambda: 2)
    with fork.spread(_unpicklable_in_copies, [0, 1], True) as result:
        found = [result(0), result(1)]
    here = os.getpid()
    assert [(item, pid, f()) for item, pid, f in found] == [(0, here, 0), (1, here, 1)]


def test_spread_runs_everything_here_where_forking_does_not_pay(monkeypatch) -> None:
    monkeypatch.setattr(fork, "cores", lambda: 2)
    for items, pays in (([0, 1, 2], False), ([0], True)):
        with fork.spread(_pid_or_raise, items, pays) as result:
            assert {result(i)[1] for i in items} == {os.getpid()}
    monkeypatch.setattr(fork, "cores", lambda: 1)
    with fork.spread(_pid_or_raise, [0, 1], True) as result:
        assert {result(i)[1] for i in (0, 1)} == {os.getpid()}


@pytest.mark.parametrize(
    ("weights", "count", "expected"),
    [
        ([1, 1, 1, 1], 2, [(0, 2), (2, 4)]),
        ([1, 1, 1], 2, [(0, 2), (2, 3)]),
        ([10, 1, 1, 1], 2, [(0, 1), (1, 4)]),
        ([1, 1, 1, 10], 2, [(0, 3), (3, 4)]),
        ([5, 0, 0], 3, [(0, 1), (1, 2), (2, 3)]),  # none empty
        ([0, 0], 2, [(0, 1), (1, 2)]),
    ],
)
def test_runs_share_the_weight(weights, count, expected) -> None:
    assert [(r.start, r.stop) for r in fork._runs(weights, count)] == expected


def _forced(monkeypatch, forking: bool) -> list[int]:
    """Fork whatever the work (forking) or never; the position each copy began at."""
    # a process with threads forks nothing (fork._forkable): name the cause if one is left
    assert threading.active_count() == 1, f"threads left by other tests: {threading.enumerate()}"
    monkeypatch.setattr(fork, "cores", lambda: 2)
    monkeypatch.setattr(steps, "FORK_MIN_KEYS", 0 if forking else 10**12)
    monkeypatch.setattr(steps, "FORK_MIN_MOVED_WORK", 0 if forking else 10**12)
    copies: list[int] = []
    made = fork._claiming

    def counted(task, items, last, claims, mark):
        copies.append(last)
        return made(task, items, last, claims, mark)

    monkeypatch.setattr(fork, "_claiming", counted)
    return copies


@pytest.mark.parametrize("flags", [(), ("--compress", "meshopt"), ("--keep", "0.5")])
def test_forked_animations_write_the_same_bytes(
    capsys, monkeypatch, synthetic: Path, tmp_path: Path, flags
) -> None:
    outputs = []
    for forking in (False, True):
        copies = _forced(monkeypatch, forking)
        out = tmp_path / f"out_{forking}.glb"
        code, lines = run(capsys, synthetic / "multi.glb", out, *flags)
        assert code == 0, lines
        assert bool(copies) == forking  # plans and measures did come from copies
        outputs.append(out.read_bytes())
    assert outputs[0] == outputs[1]


@pytest.mark.parametrize("keep_invalid", [False, True])
def test_forked_animations_refuse_as_one_by_one(
    capsys, monkeypatch, synthetic: Path, tmp_path: Path, keep_invalid: bool
) -> None:
    """The second animation's last sampler has key times that do not increase (found when
    it is planned, in the copy, not by the reader)."""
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


@pytest.mark.parametrize("flags", [(), ("--compress", "meshopt")])
def test_row_slices_in_copies_write_the_same_bytes(
    capsys, monkeypatch, synthetic: Path, tmp_path: Path, flags
) -> None:
    """One animation, its rows cut into many small slices: measured here, or in copies."""
    monkeypatch.setattr(metrics, "ROW_FLOATS", 2_000)
    outputs = []
    for forking in (False, True):
        copies = _forced(monkeypatch, forking)
        monkeypatch.setattr(steps, "FORK_MIN_KEYS", 10**12)  # no animation in a copy
        monkeypatch.setattr(steps, "FORK_MIN_MOVED_WORK", 10**12)
        monkeypatch.setattr(metrics, "FORK_MIN_STEPS", 2 if forking else 10**9)
        out = tmp_path / f"out_{forking}.glb"
        code, lines = run(capsys, synthetic / "chain.glb", out, *flags)
        assert code == 0, lines
        assert bool(copies) == forking  # some slices were measured in copies
        outputs.append(out.read_bytes())
    assert outputs[0] == outputs[1]


def _base_is_shared_memory(array: np.ndarray) -> bool:
    """The array's memory is a mapping (mmap.mmap), through views and buffers."""
    base = array
    while not isinstance(base, mmap.mmap) and base is not None:
        base = base.obj if isinstance(base, memoryview) else base.base
    return base is not None


def test_poses_made_in_copies_are_written_into_shared_memory(
    monkeypatch, synthetic: Path
) -> None:
    """`Poser.pose_all` in slices over copies: every copy writes its slices into arrays
    this process sees (an anonymous shared mapping), the same bits as posed here; a slice
    whose copy fails is posed here."""
    asset = read_asset(synthetic / "chain.glb")
    parents = node_parents(asset)
    rest = world_matrices(asset, rest_transforms(asset.gltf), parents)[0]
    probes = build_probes(asset, rest, model_size(asset, rest))
    monkeypatch.setattr(metrics, "ROW_FLOATS", 2_000)
    poser = metrics.Poser(asset, 0, parents, probes)
    times = metrics.evaluation_times(asset, 0)
    values = poser.sample(times)
    assert len(poser.slices(values.rows)) >= 4
    poses = []
    for forking in (False, True):
        copies = _forced(monkeypatch, forking)
        monkeypatch.setattr(metrics, "FORK_MIN_STEPS", 2 if forking else 10**9)
        poses.append(poser.pose_all(values))
        assert bool(copies) == forking
        assert _base_is_shared_memory(poses[-1].bones) == forking
    for field in ("bones", "points", "joints"):
        here, there = getattr(poses[0], field), getattr(poses[1], field)
        assert here.shape == there.shape and here.tobytes() == there.tobytes()
    whole = poser.pose(values)
    assert np.array_equal(whole.bones, poses[1].bones)
    pid, made = os.getpid(), poser.pose

    def failing_in_copies(*args, **kwargs):
        if os.getpid() != pid:
            raise RuntimeError("a copy fails")
        return made(*args, **kwargs)

    monkeypatch.setattr(poser, "pose", failing_in_copies)
    again = poser.pose_all(values)
    assert again.bones.tobytes() == poses[0].bones.tobytes()


def test_poses_carried_back_are_those_of_the_same_probes(synthetic: Path) -> None:
    """A plan made in a copy brings back the original's poses only for the probes it was
    asked about; ones the process keeps already are left as they are."""
    asset = read_asset(synthetic / "chain.glb")
    mine, other = object(), object()
    times = np.arange(3.0)
    values = Stacked(np.zeros((3, 1, 4)), np.zeros((3, 2)))
    asset.decoded[metrics.POSES_KEY] = {(0, True): (times, other, "posed", values)}
    assert metrics.kept_poses(asset, 0, mine) == {}
    metrics.keep_poses(asset, 0, {True: (times, "posed in a copy", values)}, mine)
    entry = asset.decoded[metrics.POSES_KEY][(0, True)]
    assert entry[1] is mine and entry[2] == "posed in a copy"
    assert metrics.kept_poses(asset, 0, mine) == {True: (times, "posed in a copy", values)}
    metrics.keep_poses(asset, 0, {True: (times, "again", values)}, mine)
    assert asset.decoded[metrics.POSES_KEY][(0, True)] is entry


def test_planning_work_counts_frames_keys_and_plans() -> None:
    """An animation's estimated work: its longest sampler's keys, a 40th of all its keys,
    and 15 per plan (hand-computed)."""
    accessors = [{"count": 150}, {"count": 2}, {"count": 30}]
    gltf = {
        "accessors": accessors,
        "animations": [
            {"samplers": [{"input": 0}, {"input": 1}, {"input": 1}]},  # 150 frames, 154 keys
            {"samplers": [{"input": 2}, {"input": 2}]},  # 30 frames, 60 keys
        ],
    }
    work = steps.planning_work(gltf, [0, 1])
    assert work == pytest.approx([150 + 154 / 40 + 15, 30 + 60 / 40 + 15])


@pytest.mark.parametrize("forking", [False, True])
def test_the_plans_check_up_front_only_where_they_do_not_fork(
    capsys, monkeypatch, synthetic: Path, tmp_path: Path, forking: bool
) -> None:
    """All animations checked at once before planning where the plans stay here (also where
    they would pay but cannot fork: one core); none where copies plan, each checks its own."""
    from gltf_framecull.pipeline import magnitude

    copies = _forced(monkeypatch, forking)
    monkeypatch.setattr(steps, "FORK_MIN_MOVED_WORK", 0)  # they would pay
    if not forking:
        monkeypatch.setattr(fork, "cores", lambda: 1)
    checked: list = []
    check = magnitude.check_measurable

    def counted(asset, parents, probes=None, animation=None):
        checked.append(animation)
        return check(asset, parents, probes, animation)

    monkeypatch.setattr(steps, "check_measurable", counted)
    code, lines = run(capsys, synthetic / "multi.glb", tmp_path / "out.glb")
    assert code == 0, lines
    assert bool(copies) == forking
    at_once = [a for a in checked if isinstance(a, list) and len(a) > 1]
    assert bool(at_once) != forking
