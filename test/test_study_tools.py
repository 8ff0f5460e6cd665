"""The studies' own figures on scripted records (no ROS): the holds that count as the move's
(analysis.holds_in_move, for rate_study and obstacle_demo), what a real-time obstacle run says
of the machine (obstacle_demo), the analysis window of the studies' bags
(robustness.experiment_window_s)."""

import numpy as np
import pytest

from puma_osc.analysis import metrics as analysis
from puma_osc.analysis.metrics import ServoSeries
from puma_osc.core.status import Status
from puma_osc.experiment.runs import experiment_window_s
from puma_osc.studies.obstacles import demo as obstacle_demo

pytestmark = pytest.mark.pure


def _series(status, goal_seq):
    n = len(status)
    return ServoSeries(np.arange(n, dtype=np.int64) * 1_000_000,
                       {'x': np.zeros((n, 3)),
                        'status': np.asarray(status, dtype=float).reshape(n, 1),
                        'goal_seq': np.asarray(goal_seq, dtype=float).reshape(n, 1)})


def test_holds_in_the_move_leave_out_the_holds_before_the_goal_and_after_the_sim_stopped():
    """Waiting for dynamics before the goal and holding once the sim stopped at the end are not
    the move's; a hold between two tracking ticks is."""
    T, H, W = Status.TRACKING, Status.HOLD_NO_DATA, Status.WAITING
    status = [W, W, T, T, T, H, H, T, T, H, H, H]
    goal = [0, 0, 0, 1, 1, 1, 1, 1, 1, 1, 1, 1]
    assert analysis.holds_in_move(_series(status, goal)) == 2
    assert analysis.holds_in_move(_series([T] * 5 + [H] * 3, [1] * 8)) == 0
    assert analysis.holds_in_move(_series([H] * 4, [0] * 4)) == 4  # never tracked: all held


def test_a_real_time_obstacle_run_names_what_the_machine_did():
    assert obstacle_demo._machine({'mode': 'lockstep'}) == '-'
    row = {'mode': 'realtime', 'sim_overruns': 3, 'sim_max_lag_ms': 21.94, 'watchdog_trips': 0,
           'hold_ticks': 2}
    assert obstacle_demo._machine(row) == '3 / 21.9 / 0 / 2'
    assert obstacle_demo._machine({'mode': 'realtime', 'sim_overruns': None,
                                   'hold_ticks': 0}).startswith('no /sim/stats')


def test_the_studies_analyse_the_paper_experiments_window():
    assert experiment_window_s('paper') == 3.0
