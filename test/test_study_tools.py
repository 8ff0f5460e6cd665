"""The studies' own figures on scripted records (no ROS): the holds that count as the move's
(analysis.holds_in_move, for rate_study and obstacle_demo), what a real-time obstacle run says
of the machine (obstacle_demo), the analysis window of the studies' bags
(robustness.experiment_window_s)."""

import json

import numpy as np
import pytest
import yaml

from puma_osc.analysis import metrics as analysis
from puma_osc.analysis.metrics import ServoSeries
from puma_osc.core.status import Status
from puma_osc.experiment.bringup import analysis_window_args
from puma_osc.experiment.runs import experiment_window_s
from puma_osc.ros.paths import config_path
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


EXPERIMENTS = sorted(p.stem for p in config_path('experiments').glob('*.yaml'))


@pytest.mark.parametrize('experiment', EXPERIMENTS)
def test_the_studies_window_is_the_one_bringup_gives_analyze(experiment):
    """For every experiment, the window the studies analyse over (experiment_window_s) is the
    one bringup passes to ``analyze --window``, or neither has one."""
    exp = yaml.safe_load(config_path('experiments', f'{experiment}.yaml').read_text())
    args = analysis_window_args(exp)
    window = experiment_window_s(experiment)
    assert (args == [] and window is None) or (args[0] == '--window' and
                                               float(args[1]) == window), (args, window)


def test_a_study_analyses_a_bag_over_the_window_as_analyze_does(tmp_path):
    """analyse_bag(window_s=W) and ``analyze --window W`` give the same metrics of one bag, and
    a window shorter than the move changes them (the window is applied, not ignored)."""
    from test_analyze_cli import V_MAX, write_run_bag

    from puma_osc.analysis import analyze
    from puma_osc.experiment.runs import analyse_bag
    bag = write_run_bag(tmp_path / 'bag')
    window = 0.4  # [s] of the goal's 1 s
    assert analyze.main([str(bag), '--out', str(tmp_path / 'out'), '--no-figures',
                         '--vmax', str(V_MAX), '--mode', 'lockstep', '--controller', 'sliding',
                         '--window', str(window)]) == 0
    (by_analyze,) = json.loads((tmp_path / 'out' / 'metrics.json').read_text())['runs']
    by_study, _ = analyse_bag(bag, 'sliding', V_MAX, window_s=window)
    whole, _ = analyse_bag(bag, 'sliding', V_MAX)
    numbers = [k for k, v in by_study.items() if isinstance(v, (int, float)) and
               not isinstance(v, bool) and k in by_analyze]
    assert len(numbers) > 5, numbers
    for k in numbers:
        assert by_study[k] == pytest.approx(by_analyze[k], rel=1e-12, abs=1e-12, nan_ok=True), k
    assert any(whole[k] != pytest.approx(by_study[k], nan_ok=True) for k in numbers)
