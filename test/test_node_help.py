"""Every node explains itself: ``--help`` prints its parameter table and exits 0 without
starting ROS; at start it logs its effective parameters in one line; a live change logs the old
and the new value."""

import signal
import subprocess

from graph import ContextNode, Proc, command, wait_for
import pytest

from puma_osc.control.servo_config import SERVO_PARAMETERS
from puma_osc.core.parameter_level import PARAMETER_NODE_PARAMETERS
from puma_osc.core.params import changes_line, describe, values_line
from sim_bridge.core.config import SIM_PARAMETERS, SYMBOLS

TABLES = {'servo': SERVO_PARAMETERS, 'parameter': PARAMETER_NODE_PARAMETERS,
          'sim': SIM_PARAMETERS}
SYMBOL_TABLES = {'sim': SYMBOLS}


@pytest.mark.pure
@pytest.mark.parametrize('node', sorted(TABLES))
def test_help_prints_every_parameter_and_exits_0_without_ros(ros_env, node):
    """`<node> --help`: exit 0, every parameter with its default, unit text and read-only or
    live; with a domain id Fast DDS refuses (999), so ROS cannot have started."""
    env = dict(ros_env, ROS_DOMAIN_ID='999')
    done = subprocess.run(command(node) + ['--help'], env=env, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    symbols = SYMBOL_TABLES.get(node, {})
    for p in TABLES[node]:
        assert describe(p, symbols.get(p.name, '')) in done.stdout, p.name
    assert f'usage: {node}' in done.stdout


@pytest.mark.pure
def test_the_lines_say_values_in_table_order_and_only_what_changed():
    """values_line keeps the order it is given; changes_line names each changed value as
    old -> new and nothing else."""
    assert values_line({'b': 1.0, 'a': 'x'}) == "b=1.0, a='x'"
    assert changes_line({'v_max': 0.381, 'lam': 35.0}, {'v_max': 0.2, 'lam': 35.0}) == \
        'v_max: 0.381 -> 0.2'
    assert changes_line({'a': 1}, {'a': 1}) == ''


@pytest.mark.dds
def test_servo_logs_its_parameters_at_start_and_old_and_new_on_a_live_change(ros_env,
                                                                             tmp_path):
    """The servo's first lines hold every effective parameter (one line); `v_max` set live
    logs 'parameters changed: v_max: 0.381 -> 0.2'."""
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    servo = Proc('servo', ['servo', '--ros-args', '-p', 'controller:=sliding'], ros_env,
                 tmp_path)
    peer = ContextNode(ros_env, 'help_peer')
    try:
        assert wait_for(lambda: 'parameters: rate_hz=100.0' in servo.log(), 120.0), servo.log()
        line = next(s for s in servo.log().splitlines() if 'parameters: rate_hz=' in s)
        for p in SERVO_PARAMETERS:
            assert f' {p.name}=' in line or f': {p.name}=' in line, p.name
        client = AsyncParameterClient(peer.node, 'servo')
        assert client.wait_for_services(timeout_sec=60.0)
        future = client.set_parameters([Parameter('v_max', value=0.2)])
        peer.executor.spin_until_future_complete(future, timeout_sec=60.0)
        assert future.result().results[0].successful
        assert wait_for(lambda: 'parameters changed: v_max: 0.381 -> 0.2' in servo.log(),
                        60.0), servo.log()
    finally:
        peer.close()
        servo.stop(signal.SIGINT)
