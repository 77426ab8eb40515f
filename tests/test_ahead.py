"""Work begun ahead in a forked copy (gltf_framecull/fork.py, `ahead`): what the copy
emitted and nothing else, its core lent while it works and taken back by a spread that
would fork, and the per-channel search made ahead writing the same bytes."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest
from strict_cases import run
from test_fork import _pid_or_raise, _threads_started, sliced_poser

from gltf_framecull import fork
from gltf_framecull.pipeline import steps


def test_poses_made_while_an_ahead_copy_holds_a_core_are_right(
    monkeypatch, synthetic: Path
) -> None:
    """While an ahead copy that has sent a value holds the second core, `pose_all` poses on
    this thread alone (and asks the copy for the core); after that, on two threads; the
    same bits as posed at once."""
    poser, values = sliced_poser(monkeypatch, synthetic)
    expected = poser.pose(values)
    started = _threads_started(monkeypatch, True)
    with fork.ahead(_emit_slowly, True) as made_ahead:
        assert made_ahead.get(0) is not None
        first = poser.pose_all(values)
        assert not started  # the copy held the core: one thread
        second = poser.pose_all(values)
        assert len(started) == 1  # the copy gave it back
    for posed in (first, second):
        assert posed.bones.tobytes() == expected.bones.tobytes()
        assert posed.points.tobytes() == expected.points.tobytes()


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
