"""The law under a loop delay, closed loop without ROS (the harness of
test_control_closed_loop.py: the production ServoRule on the Pinocchio PUMA 560): the servo acts
on joint states that are 5, 10 and 20 ms old at 100 Hz and 1 kHz. With the delay guard it stays
on its line at V_max and arrives; without it the 20 ms loop at 100 Hz leaves the line (the
defect the guard removes, so that this test can fail)."""

import numpy as np
import pytest
from test_control_closed_loop import RISE, path_deviation, simulate

from puma_osc.control import delay as D

pytestmark = pytest.mark.closed_loop

V_MAX = 0.381  # [m/s] the Table 1 V_max of SlidingGains.from_table1


def _figures(run) -> dict:
    speed = np.linalg.norm(run.xdot[:, :2], axis=1)
    return {'path_mm': path_deviation(run) * 1e3, 'peak': speed.max() / V_MAX,
            'final_mm': abs(run.x[-1, 1] - run.x_goal[1]) * 1e3,
            'saturated': int(np.count_nonzero(run.saturated))}


@pytest.mark.parametrize('servo_every', [10, 1], ids=['100Hz', '1kHz'])
@pytest.mark.parametrize('delay_ms', [5, 10, 20])
def test_with_the_guard_the_delayed_loop_stays_on_its_line_and_arrives(servo_every, delay_ms):
    run = simulate('sliding', servo_every=servo_every, state_delay=delay_ms,
                   delay=D.DelayLimits())
    f = _figures(run)
    # the targets of every delayed run; at 1 kHz with 10 ms, path <= 1 mm
    path_mm = 1.0 if (servo_every, delay_ms) == (1, 10) else 5.0
    assert f['path_mm'] <= path_mm and f['peak'] <= 1.1 and f['saturated'] == 0, f
    assert f['final_mm'] <= 0.1, f
    assert RISE > 0


def test_without_the_guard_20_ms_at_100_hz_leaves_the_line():
    f = _figures(simulate('sliding', servo_every=10, state_delay=20, delay=None))
    assert f['path_mm'] > 5.0 or f['peak'] > 1.1 or f['saturated'] > 0, f
