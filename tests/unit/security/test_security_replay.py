"""Anti-replay window: each seq at most once, in-order always, older than the window never."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wavepeer.security.replay import MAX_SEQ, ReplayWindow, Verdict

seqs = st.lists(st.integers(0, 2000), max_size=300)


@given(seqs, st.sampled_from([1, 8, 64, 128]))
@settings(max_examples=300)
def test_never_accepts_a_seq_twice_and_matches_a_model(order: list[int], size: int) -> None:
    w = ReplayWindow(size)
    accepted: set[int] = set()
    top = -1
    for s in order:
        # reference model: accepted iff above the highest, or unseen and within `size` of it
        expected = (
            Verdict.ACCEPTED if s > top else
            Verdict.TOO_OLD if top - s >= size else
            Verdict.DUPLICATE if s in accepted else Verdict.ACCEPTED
        )  # fmt: skip
        peek = w.check(s)
        v = w.check_and_update(s)
        assert peek is v is expected  # check() predicts without changing anything
        if s in accepted:
            assert v is not Verdict.ACCEPTED
        if v is Verdict.ACCEPTED:
            accepted.add(s)
            top = max(top, s)
        assert w.highest == top  # never moves backwards


@given(st.integers(0, MAX_SEQ - 1000), st.integers(1, 500))
def test_in_order_stream_is_always_accepted(start: int, n: int) -> None:
    w = ReplayWindow()
    assert all(w.check_and_update(start + i) is Verdict.ACCEPTED for i in range(n))
    assert w.highest == start + n - 1


@given(st.integers(128, 10**6), st.integers(128, 10**4))
def test_older_than_the_window_is_refused(top: int, back: int) -> None:
    w = ReplayWindow(128)
    w.check_and_update(top)
    seq = top - back
    if seq >= 0:
        assert w.check_and_update(seq) is Verdict.TOO_OLD
    assert w.check_and_update(top - 127) is Verdict.ACCEPTED  # the window's oldest slot
    assert w.check_and_update(top) is Verdict.DUPLICATE


def test_out_of_order_inside_window_and_big_jumps() -> None:
    w = ReplayWindow(64)
    for s in (10, 8, 9, 12, 11):
        assert w.check_and_update(s) is Verdict.ACCEPTED
    assert w.check_and_update(9) is Verdict.DUPLICATE
    assert w.check_and_update(10_000) is Verdict.ACCEPTED  # jump past the whole window
    assert w.check_and_update(12) is Verdict.TOO_OLD
    assert w.check_and_update(9_999) is Verdict.ACCEPTED
    assert w.check_and_update(MAX_SEQ) is Verdict.ACCEPTED
    assert w.check_and_update(MAX_SEQ) is Verdict.DUPLICATE
    w.reset()
    assert w.highest == -1 and w.check_and_update(0) is Verdict.ACCEPTED


def test_bad_arguments() -> None:
    for size in (0, -1, 5000, True):
        with pytest.raises(ValueError):
            ReplayWindow(size)
    w = ReplayWindow()
    with pytest.raises(ValueError):
        w.check_and_update(MAX_SEQ + 1)
    w.check_and_update(5)
    with pytest.raises(ValueError):
        w.check_and_update(-1)
