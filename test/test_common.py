"""puma_osc.ros.node: the start-up of every node."""

import gc

import pytest

from puma_osc.ros import node as common

pytestmark = pytest.mark.pure


def test_freeze_garbage_collector_moves_the_startup_objects_out_of_reach():
    """After the freeze a full collection no longer walks the objects that existed."""
    gc.unfreeze()
    assert gc.get_freeze_count() == 0
    try:
        common.freeze_garbage_collector()
        assert gc.get_freeze_count() > 1000  # numpy, pinocchio and rclpy are loaded here
        tracked = len(gc.get_objects())
        assert tracked < gc.get_freeze_count()  # what a collection still walks
    finally:
        gc.unfreeze()


def test_run_freezes_before_it_spins():
    """run() freezes after the node and its on_start exist, before the first spin."""
    import inspect
    source = inspect.getsource(common.run)
    assert source.index('freeze_garbage_collector()') < source.index('spin_once')
    assert source.index('start()') < source.index('freeze_garbage_collector()')


def test_stall_windows_cover_torque_gaps_and_sim_lags():
    """A 40 ms torque gap and a sim lag of 30 ms make two windows, widened by the margins;
    regular 10 ms ticks and a 15 ms lag make none."""
    from puma_osc.bench.graph import STALL_MARGIN_NS, stall_windows
    ms = 1_000_000
    recv = [k * 10 * ms for k in range(50)] + [530 * ms + k * 10 * ms for k in range(50)]
    torques = [(0, r) for r in recv]
    windows = stall_windows(torques, [(900 * ms, 0.03), (300 * ms, 0.015)], 10 * ms)
    assert windows == [(490 * ms - STALL_MARGIN_NS[0], 530 * ms + STALL_MARGIN_NS[1]),
                       (800 * ms - STALL_MARGIN_NS[0], 900 * ms + STALL_MARGIN_NS[1])]
    assert stall_windows([(0, k * 10 * ms) for k in range(100)], [(5, 0.001)], 10 * ms) == []
