"""The adapting parameter node over real DDS, in its own process: the declared payload as live
parameters (a bad one refused with its reason, nothing changed), ~/reset_estimate, and the
estimate on /osc/estimate learnt from the joint states it receives."""

from pathlib import Path

from builtin_interfaces.msg import Time
from conftest import next_domain_id
from graph import ContextNode, Proc, wait_for
import numpy as np
import pytest

from puma_osc.core import estimator as E
from puma_osc.core import robot
from puma_osc.ros import qos
from puma_osc.ros.joints import joint_state_msg
from puma_osc.ros.osc_msgs import decode_estimate

pytestmark = pytest.mark.dds

CONFIG = Path(__file__).resolve().parents[1] / 'config'


@pytest.fixture
def graph(ros_env, tmp_path):
    """A lockstep parameter node with adaptation on, and a client node on its domain."""
    env = dict(ros_env)
    env['ROS_DOMAIN_ID'] = str(next_domain_id())
    proc = Proc('parameter', ['parameter', '--ros-args', '--params-file',
                              str(CONFIG / 'parameter.yaml'), '-p', 'clock_mode:=lockstep',
                              '-p', 'adaptation:=true'], env, tmp_path)
    client = ContextNode(env, 'adaptation_test')
    try:
        yield proc, client
    finally:
        client.close()
        proc.stop()


def _spin_until(client, future, timeout=20.0):
    ok = wait_for(lambda: (client.executor.spin_once(timeout_sec=0.05), future.done())[1],
                  timeout)
    assert ok, 'no answer from the parameter node'
    return future.result()


def _set(client, params: dict):
    """set_parameters_atomically: a payload is declared by its parameters together."""
    from rcl_interfaces.srv import SetParametersAtomically
    from rclpy.parameter import Parameter
    cli = client.node.create_client(SetParametersAtomically,
                                    '/parameter/set_parameters_atomically')
    assert wait_for(lambda: cli.wait_for_service(timeout_sec=0.1), 30.0)
    req = SetParametersAtomically.Request()
    req.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in params.items()]
    return [_spin_until(client, cli.call_async(req)).result]


def _get(client, names):
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python
    cli = client.node.create_client(GetParameters, '/parameter/get_parameters')
    assert wait_for(lambda: cli.wait_for_service(timeout_sec=0.1), 30.0)
    req = GetParameters.Request()
    req.names = list(names)
    return [parameter_value_to_python(v) for v in _spin_until(client, cli.call_async(req))
            .values]


@pytest.mark.parametrize('bad', [
    {'payload_mass': -1.0},
    {'payload_mass': float('nan')},
    {'payload_mass': 1.0, 'payload_com': [10.0, 0.0, 0.0]},
])
def test_a_bad_declared_payload_is_refused_and_nothing_changes(graph, bad):
    """Negative mass, NaN, a centre of mass 10 m away: set_parameters fails with a reason that
    names the parameter, and the parameters keep their values."""
    proc, client = graph
    (res,) = _set(client, {'payload_mass': 0.5})[:1]
    assert res.successful, res.reason
    results = _set(client, bad)
    assert not all(r.successful for r in results)
    reason = ' '.join(r.reason for r in results)
    assert any(name in reason for name in bad), reason
    mass, com = _get(client, ['payload_mass', 'payload_com'])
    assert mass == 0.5 and list(com) == [0.0, 0.0, 0.0]
    assert proc.alive()


def test_the_estimate_is_learnt_published_and_reset(graph):
    """Joint states of a 2 kg payload held at rest (the effort is its gravity torque) make the
    published payload mass the truth's; ~/reset_estimate brings the prior back."""
    import pinocchio as pin
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger
    proc, client = graph
    truth = E.DynamicsEstimator().theta0.copy()
    truth[E.PAYLOAD] = E.inertial_parameters(2.0, [0.0, 0.0, 0.0])
    model = E.model_from_parameters(truth)
    q = robot.Q_PAPER_START
    tau = pin.computeGeneralizedGravity(model, model.createData(), q)
    got = []
    client.node.create_subscription(Float64MultiArray, '/osc/estimate',
                                    lambda m: got.append(decode_estimate(m)), qos.DYNAMICS)
    pub = client.node.create_publisher(JointState, '/joint_states', qos.JOINT_STATES)
    assert wait_for(lambda: (client.executor.spin_once(timeout_sec=0.05),
                             pub.get_subscription_count() > 0)[1], 30.0)
    stamp = 0
    for k in range(1, 41):  # 0.4 s at 100 Hz; every other one on the 50 Hz grid
        stamp = k * 10_000_000
        pub.publish(joint_state_msg(Time(sec=0, nanosec=stamp), q, np.zeros(6), tau))
        client.executor.spin_once(timeout_sec=0.01)
    assert wait_for(lambda: (client.executor.spin_once(timeout_sec=0.05),
                             bool(got) and got[-1]['stamp'] == stamp)[1], 30.0)
    last = got[-1]
    assert last['adaptation'][0] == 1.0 and last['updates'][0] > 10
    assert last['theta'][0] == pytest.approx(2.0, rel=0.02)
    cli = client.node.create_client(Trigger, '/parameter/reset_estimate')
    assert wait_for(lambda: cli.wait_for_service(timeout_sec=0.1), 30.0)
    assert _spin_until(client, cli.call_async(Trigger.Request())).success
    stamp += 20_000_000
    pub.publish(joint_state_msg(Time(sec=0, nanosec=stamp), q, np.zeros(6), tau))
    assert wait_for(lambda: (client.executor.spin_once(timeout_sec=0.05),
                             got[-1]['stamp'] == stamp)[1], 30.0)
    assert got[-1]['theta'][0] == 0.0 and got[-1]['updates'][0] == 0
