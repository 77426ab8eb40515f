"""Tasks spread over forked copies (gltf_framecull/fork.py): the same results, the same
bytes, the same refusals, as one by one."""

from __future__ import annotations

import json
import mmap
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from strict_cases import edited_floats, glb_parts, run

from gltf_framecull import fork, machine, read_asset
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


def test_poses_made_while_an_ahead_copy_holds_a_core_are_right(
    monkeypatch, synthetic: Path
) -> None:
    """`pose_all` decides once whether it forks, and so whether its arrays are shared: while
    an ahead copy that has sent a value holds the second core, it poses here (and the copy
    is asked for the core), and after that in copies, into shared memory; the same bits."""
    asset = read_asset(synthetic / "chain.glb")
    parents = node_parents(asset)
    rest = world_matrices(asset, rest_transforms(asset.gltf), parents)[0]
    probes = build_probes(asset, rest, model_size(asset, rest))
    monkeypatch.setattr(metrics, "ROW_FLOATS", 2_000)
    monkeypatch.setattr(metrics, "FORK_MIN_STEPS", 2)
    poser = metrics.Poser(asset, 0, parents, probes)
    values = poser.sample(metrics.evaluation_times(asset, 0))
    expected = poser.pose(values)
    monkeypatch.setattr(fork, "cores", lambda: 2)
    with fork.ahead(_emit_slowly, True) as made:
        assert made.get(0) is not None
        first = poser.pose_all(values)
        assert not _base_is_shared_memory(first.bones)
        second = poser.pose_all(values)
        assert _base_is_shared_memory(second.bones)
    for posed in (first, second):
        assert posed.bones.tobytes() == expected.bones.tobytes()
        assert posed.points.tobytes() == expected.points.tobytes()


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


def _emit_pids_then_raise(emit) -> None:
    """Emit (k, this process's pid) for k = 0, 1, 2, then fail."""
    for k in range(3):
        emit(k, (k, os.getpid()))
    raise ValueError("the copy fails after three")


def test_ahead_gives_what_the_copy_emitted_and_none_for_the_rest(monkeypatch) -> None:
    monkeypatch.setattr(fork, "cores", lambda: 2)
    with fork.ahead(_emit_pids_then_raise, True) as made:
        assert fork._free_cores() <= 1 or not made.pid  # its core is lent while it works
        found = [made.get(k) for k in (2, 0, 1, 3)]
        assert made.get(4) is None
    values = dict(v for v in found if v is not None)
    assert sorted(values) == [0, 1, 2] and found[3] is None
    assert len(set(values.values())) == 1 and os.getpid() not in values.values()
    assert fork._free_cores() == 2  # the copy reaped, its core free again


@pytest.mark.parametrize("pays, cores", [(False, 2), (True, 1)])
def test_ahead_without_a_copy_has_nothing(monkeypatch, pays: bool, cores: int) -> None:
    monkeypatch.setattr(fork, "cores", lambda: cores)
    called = []
    with fork.ahead(called.append, pays) as made:
        assert made.get(0) is None
    assert called == []  # produce never ran, here or in a copy


def _work_long(emit) -> None:
    time.sleep(30)


def test_spread_forks_no_copy_while_an_ahead_copy_works(monkeypatch) -> None:
    monkeypatch.setattr(fork, "cores", lambda: 2)
    with fork.ahead(_work_long, True) as made:
        assert made.running()
        with fork.spread(_pid_or_raise, [0, 1], True) as result:
            assert {result(k)[1] for k in (0, 1)} == {os.getpid()}


def _emit_slowly(emit) -> None:
    for k in range(50):
        emit(k, os.getpid())
        time.sleep(0.05)


def _emit_late(emit) -> None:
    time.sleep(0.3)
    for k in range(3):
        emit(k, k)


def test_a_spread_that_would_fork_takes_back_the_core_of_an_ahead_copy(monkeypatch) -> None:
    """A copy that has emitted a value ends as soon as a spread wants its core (which then
    forks); one that has not ends after its first value. What they sent stays readable."""
    monkeypatch.setattr(fork, "cores", lambda: 2)
    with fork.ahead(_emit_slowly, True) as made:
        assert made.get(0) not in (None, os.getpid())  # the first value, from the copy
        assert not fork.spreads(2, True)  # its core is lent; asking changes nothing
        assert made.running()
        with fork.spread(_pid_or_raise, [0, 1], True) as result:  # not now, but asked back
            assert {result(k)[1] for k in (0, 1)} == {os.getpid()}
        assert fork._free_cores() == 2 and fork.spreads(2, True)
        assert made.get(1) in (None, made.get(0)) and made.get(49) is None
    with fork.ahead(_emit_late, True) as made:
        with fork.spread(_pid_or_raise, [0, 1], True) as result:
            assert {result(k)[1] for k in (0, 1)} == {os.getpid()}
        assert made.get(0) == 0 and made.get(1) is None and made.get(2) is None


@pytest.mark.parametrize("name", ["chain.glb", "multi.glb"])
def test_per_channel_search_made_ahead_writes_the_same_bytes(
    capsys, monkeypatch, synthetic: Path, tmp_path: Path, name: str
) -> None:
    """The per-channel search begun in a copy while the shared frames are selected: the
    same file as the search made here alone, with some attempt taken from the copy. The
    search's fixed part (lossless samplers, curves) is made here once per search that makes
    an attempt here, and not at all by one whose every attempt the copy made."""
    from gltf_framecull.plan import planner, share

    monkeypatch.setattr(fork, "cores", lambda: 2)
    monkeypatch.setattr(steps, "FORK_MIN_KEYS", 10**12)  # every animation planned here
    monkeypatch.setattr(steps, "FORK_MIN_MOVED_WORK", 10**12)
    taken, made, pid = [], [], os.getpid()
    attempt, curves = share.ShareSearch.attempt, share.channel_curves

    def counted(self, factor, bytes_first):
        known = self.known is not None and self.known(factor) is not None
        taken.append((self.plan.index, known))  # one search per animation (an id is reused)
        return attempt(self, factor, bytes_first)

    def made_here(*args, **kwargs):
        if os.getpid() == pid:
            made.append(args[1].index)
        return curves(*args, **kwargs)

    monkeypatch.setattr(share.ShareSearch, "attempt", counted)
    monkeypatch.setattr(share, "channel_curves", made_here)
    outputs = []
    for ahead in (False, True):
        monkeypatch.setattr(planner, "AHEAD_MIN_KEYS", 0 if ahead else 10**12)
        taken.clear()
        made.clear()
        out = tmp_path / f"out_{ahead}.glb"
        code, lines = run(capsys, synthetic / name, out)
        assert code == 0, lines
        assert any(known for _, known in taken) == ahead
        searches_here = {s for s, known in taken if not known}
        assert len(made) == len(set(made)) == len(searches_here)
        outputs.append(out.read_bytes())
    assert outputs[0] == outputs[1]


def test_the_command_line_puts_numpy_arrays_on_small_pages(capsys, synthetic, tmp_path) -> None:
    setter = np._core.multiarray._set_madvise_hugepage
    before = setter(True)  # huge pages on, as numpy starts where the kernel offers them
    try:
        code, lines = run(capsys, synthetic / "chain.glb", tmp_path / "out.glb")
        assert code == 0, lines
        assert setter(True) is False  # the run turned them off
    finally:
        setter(before)


def _free_cores_here(item: int) -> tuple[int, int]:
    return fork._free_cores(), os.getpid()


def test_a_copy_counts_its_own_core_not_the_ahead_copies_it_inherited(monkeypatch) -> None:
    """With 3 cores, a `spread` copy forked while an `ahead` copy works inherits the record
    of that copy, which is not its child: it still answers, in the copy."""
    monkeypatch.setattr(fork, "cores", lambda: 3)
    with (
        fork.ahead(_work_long, True) as made,
        fork.spread(_free_cores_here, [0, 1], True) as result,
    ):
        assert made.running()
        free, pid = result(1)
    assert pid != os.getpid() and free == 1


def test_freed_memory_is_reused_without_new_faults() -> None:
    """After `reuse_freed_memory`, arrays of 8-16 MiB made and freed again fault (the kernel
    giving fresh zeroed pages) only the first time: the second round of the same sizes
    faults at most a tenth as often. In a fresh process, so that its heap is known."""
    probe = """
import resource, numpy as np
from gltf_framecull.machine import reuse_freed_memory
reuse_freed_memory()
def rounds():
    start = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for mib in (8, 12, 16):
        a = np.ones((mib << 20) // 8); b = a * 2; del a, b
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - start
print(rounds(), rounds())
"""
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    first, second = map(int, done.stdout.split())
    assert first > 1000 and second <= first / 10, (first, second)


BLAS_THREADS_PROBE = """
import json, sys
{setup}
import numpy, threadpoolctl
from gltf_framecull.machine import one_blas_thread
outside = [i["num_threads"] for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas"]
with one_blas_thread():
    inside = [i["num_threads"] for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas"]
print(json.dumps([outside, inside]))
"""


def _blas_threads(setup: str) -> tuple[list[int], list[int]]:
    """BLAS threads (per BLAS library numpy loaded) outside and inside `one_blas_thread`,
    in a fresh process of two BLAS threads or more unless `setup` changes that."""
    env = {k: v for k, v in os.environ.items() if k not in machine.BLAS_THREAD_VARIABLES}
    env["OPENBLAS_NUM_THREADS"] = env["OMP_NUM_THREADS"] = "2"  # as on a machine of 2 cores
    probe = BLAS_THREADS_PROBE.format(setup=setup)
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env)
    assert done.returncode == 0, done.stderr
    outside, inside = json.loads(done.stdout)
    assert outside, "numpy loaded no BLAS that threadpoolctl knows"
    return outside, inside


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="BLAS runs one thread on one core anyway")
def test_one_blas_thread_from_start_sets_blas_before_numpy_loads() -> None:
    """Called before numpy is imported (as the command does), BLAS has one thread from the
    start; called after, it changes nothing, and `one_blas_thread` limits it itself."""
    before = "from gltf_framecull import machine\nmachine.one_blas_thread_from_start()"
    outside, inside = _blas_threads(before)
    assert outside == inside == [1] * len(outside)
    after = "import numpy\n" + before
    outside, inside = _blas_threads(after)
    assert min(outside) >= 2 and inside == [1] * len(inside)


def test_the_command_loads_numpy_after_its_set_up() -> None:
    """The command's module imports nothing that loads numpy, so that `console` can set
    BLAS up first (the package exports its names at their first use)."""
    probe = "import sys, gltf_framecull.shell.entry; print('numpy' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout.strip() == "False", done.stderr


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
