"""puma_osc.nodes.common: the start-up of every node."""

import gc

from puma_osc.nodes import common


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
