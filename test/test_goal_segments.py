"""Goals across a servo restart (puma_osc.analysis): a restarted servo counts its goals from 1
again, so the goals are told apart by their stamps and the segments by their runs of ticks."""

import pytest

from puma_osc.analysis import metrics as A
from puma_osc.analysis.analyze import goals_with_metrics

pytestmark = pytest.mark.pure

ACROSS_A_RESTART = [0, 0, 1, 1, 1, 2, 2, 0, 0, 1, 1, 1]
"""goal_seq of the ticks: goals 1 and 2, the servo restarted (0: it holds), its goal 1."""


def test_segments_are_runs_of_ticks_and_the_last_goal_is_the_last_run():
    """Each run of one goal_seq is a goal of its own; the analysed goal starts at the first
    tick of the last run, not at the first tick that had its value."""
    assert A.goal_segments(ACROSS_A_RESTART) == [(1, 2, 5), (2, 5, 7), (1, 9, 12)]
    assert A.goal_segment(ACROSS_A_RESTART) == 9
    assert A.goal_segment([0, 0, 1, 1, 2, 2, 2]) == 4
    assert A.goal_segments([0, 0]) == [] and A.goal_segment([0, 0]) == 0


def test_goals_with_the_same_goal_seq_get_their_own_segments_by_stamp_order():
    """Three accepted goals (stamps 10, 20, 30; goal_seq 1, 2 and, after the restart, 1
    again) get the three segments' metrics in order; a rejected goal gets none."""
    goals = [{'stamp_ns': s, 'accepted': a, 'goal_seq': q}
             for s, a, q in ((10, True, 1), (15, False, 1), (20, True, 2), (30, True, 1))]
    per_goal = [{'goal_seq': q, 'goal_m': [k], 'k0': k0}
                for k, (q, k0, _) in enumerate(A.goal_segments(ACROSS_A_RESTART))]
    out = goals_with_metrics(goals, per_goal)
    assert [g['metrics'] and g['metrics']['k0'] for g in out] == [2, None, 5, 9]
    assert len(out) == 4
