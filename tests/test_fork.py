"""Tasks spread over forked copies (gltf_framecull/fork.py): the same results, the same
bytes, the same refusals, as one by one."""

from __future__ import annotations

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


def _threads_started(monkeypatch, threads: bool) -> list[threading.Thread]:
    """Slices of rows on two threads (threads) or on one; the threads `on_threads` starts."""
    assert threading.active_count() == 1, f"threads left by other tests: {threading.enumerate()}"
    monkeypatch.setattr(fork, "cores", lambda: 2 if threads else 1)
    started: list[threading.Thread] = []

    class Counted(threading.Thread):
        def start(self) -> None:
            started.append(self)
            super().start()

    monkeypatch.setattr(fork.threading, "Thread", Counted)
    return started


@pytest.mark.parametrize("flags", [(), ("--compress", "meshopt")])
def test_row_slices_on_threads_write_the_same_bytes(
    capsys, monkeypatch, synthetic: Path, tmp_path: Path, flags
) -> None:
    """One animation, its rows cut into many small slices: measured on one thread, or on
    two; the same bytes, and no thread left afterwards."""
    monkeypatch.setattr(metrics, "ROW_FLOATS", 2_000)
    outputs = []
    for threads in (False, True):
        started = _threads_started(monkeypatch, threads)
        out = tmp_path / f"out_{threads}.glb"
        code, lines = run(capsys, synthetic / "chain.glb", out, *flags)
        assert code == 0, lines
        assert bool(started) == threads  # slices were shared with another thread
        assert threading.active_count() == 1
        outputs.append(out.read_bytes())
    assert outputs[0] == outputs[1]


def test_on_threads_gives_the_loops_results_and_raises_what_it_raises(monkeypatch) -> None:
    """Results in item order whichever thread made them; the first item that fails, in
    order, raises here as in the loop, though later items ran; no thread is left."""
    started = _threads_started(monkeypatch, True)
    seen: set[int] = set()

    def square(k: int) -> int:
        seen.add(threading.get_ident())
        time.sleep(0.002)  # lets the other thread take items too
        return k * k

    assert fork.on_threads(square, 12, True) == [k * k for k in range(12)]
    assert len(started) == 1 and len(seen) == 2 and threading.active_count() == 1
    assert fork.on_threads(square, 12, False) == [k * k for k in range(12)]
    ran: list[int] = []

    def failing(k: int) -> int:
        ran.append(k)
        if k in (3, 7):
            raise ValueError(f"item {k}")
        return k

    with pytest.raises(ValueError, match="item 3"):
        fork.on_threads(failing, 10, True)
    assert set(ran) >= set(range(10)) and threading.active_count() == 1


def sliced_poser(monkeypatch, synthetic: Path) -> tuple[metrics.Poser, Stacked]:
    """The generated chain's first animation, its `Poser` cutting rows into small slices
    (at least 4 of them) and its sampler values at every evaluation time."""
    asset = read_asset(synthetic / "chain.glb")
    parents = node_parents(asset)
    rest = world_matrices(asset, rest_transforms(asset.gltf), parents)[0]
    probes = build_probes(asset, rest, model_size(asset, rest))
    monkeypatch.setattr(metrics, "ROW_FLOATS", 2_000)
    poser = metrics.Poser(asset, 0, parents, probes)
    return poser, poser.sample(metrics.evaluation_times(asset, 0))


def test_poses_made_on_threads_are_those_made_at_once(monkeypatch, synthetic: Path) -> None:
    """`Poser.pose_all` in slices on two threads: the same bits as one `pose` of every row;
    a slice whose pose fails on the other thread is posed again here."""
    poser, values = sliced_poser(monkeypatch, synthetic)
    assert len(poser.slices(values.rows)) >= 4
    whole = poser.pose(values)
    started = _threads_started(monkeypatch, True)
    sliced = poser.pose_all(values)
    assert len(started) == 1
    for field in ("bones", "points", "joints"):
        here, there = getattr(whole, field), getattr(sliced, field)
        assert here.shape == there.shape and here.tobytes() == there.tobytes()
    main, made = threading.get_ident(), metrics.Poser.pose

    def failing_elsewhere(self, *args, **kwargs):
        if threading.get_ident() != main:
            raise RuntimeError("the other thread fails")
        return made(self, *args, **kwargs)

    monkeypatch.setattr(metrics.Poser, "pose", failing_elsewhere)
    again = poser.pose_all(values)
    assert again.bones.tobytes() == whole.bones.tobytes()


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


def test_on_threads_keeps_to_one_thread_where_it_would_not_fork(monkeypatch) -> None:
    """In a forked copy, or beside threads of the caller's own (a batch's thread pool, a Dask
    worker), the items run here, one by one."""
    started = _threads_started(monkeypatch, True)
    monkeypatch.setattr(fork, "_in_copy", True)
    assert fork.on_threads(lambda k: k, 4, True) == [0, 1, 2, 3] and not started
    monkeypatch.setattr(fork, "_in_copy", False)
    release = threading.Event()
    other = threading.Thread(target=release.wait)
    other.start()
    try:
        assert fork.on_threads(lambda k: k, 4, True) == [0, 1, 2, 3]
    finally:
        release.set()
        other.join()
    assert started == [other]  # only the caller's own thread was started
    assert fork.on_threads(lambda k: k, 4, True) == [0, 1, 2, 3] and len(started) == 2
