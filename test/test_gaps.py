"""Gaps in a recording from the publishers' sequence numbers (no ROS)."""

import pytest

from puma_osc.core.gaps import Gap, GapTracker, explained_by_gaps, missing_by_topic

pytestmark = pytest.mark.pure


def test_consecutive_numbers_make_no_gap_and_a_jump_makes_one():
    """1, 2, 3, then 9: one gap of 5 samples (4..8), between the receive times of 3 and 9."""
    t = GapTracker()
    for seq, ns in ((1, 100), (2, 200), (3, 300)):
        assert t.note('/joint_states', seq, ns) is None
    gap = t.note('/joint_states', 9, 900)
    assert gap == Gap('/joint_states', 4, 8, 5, 300, 900)
    assert t.note('/joint_states', 10, 1000) is None
    assert t.gaps == [gap] and t.missing() == {'/joint_states': 5}


def test_topics_are_followed_apart():
    """Each topic has its own count."""
    t = GapTracker()
    t.note('/a', 1, 1)
    t.note('/b', 1, 1)
    t.note('/a', 2, 2)
    assert t.note('/b', 3, 3).missing == 1
    assert t.missing() == {'/b': 1}


def test_a_new_writer_starts_the_count_anew():
    """Numbers that go back (a restarted publisher starts at 1) are no gap."""
    t = GapTracker()
    for seq in (1, 2, 3, 4):
        t.note('/osc/dynamics', seq, seq)
    assert t.note('/osc/dynamics', 1, 10) is None
    assert t.note('/osc/dynamics', 2, 11) is None
    assert t.gaps == []


def test_a_topic_with_several_publishers_is_not_checked():
    """Two writers' numbers interleave: not checked (counted as unchecked), and the count
    starts anew when one publisher is left."""
    t = GapTracker()
    t.note('/osc/goal_status', 1, 1)
    assert t.note('/osc/goal_status', 7, 2, publishers=2) is None
    assert t.note('/osc/goal_status', 2, 3, publishers=2) is None
    assert t.note('/osc/goal_status', 8, 4, publishers=1) is None
    assert t.note('/osc/goal_status', 9, 5) is None
    assert t.gaps == [] and t.unchecked == {'/osc/goal_status': 2}


def test_a_shortfall_is_explained_only_by_exactly_the_missing_samples():
    """published - recorded must equal what the gaps say was missed, topic by topic."""
    gaps = [Gap('/joint_states', 4, 8, 5, 0, 1).as_dict(),
            Gap('/joint_states', 20, 21, 2, 2, 3).as_dict()]
    assert missing_by_topic(gaps) == {'/joint_states': 7}
    ok, why = explained_by_gaps({'/joint_states': 100, '/clock': 10},
                                {'/joint_states': 93, '/clock': 10}, gaps)
    assert ok and why == []
    ok, why = explained_by_gaps({'/joint_states': 100, '/clock': 10},
                                {'/joint_states': 92, '/clock': 10}, gaps)
    assert not ok and 'published 100, recorded 92' in why[0]
    ok, why = explained_by_gaps({'/joint_states': 100, '/clock': 10},
                                {'/joint_states': 93, '/clock': 9}, gaps)
    assert not ok and why[0].startswith('/clock')
