"""Benchmark of the controller nodes: compute per tick in-process, then the live graph.

    python -m puma_osc.bench.graph [--seconds 10] [--skip-graph]

(a) In-process (rclpy initialised, nothing spinning): a closed loop of the PyBullet plant
    (1 kHz, joints 1, 4, 6 held), ``ParameterNode._evaluate`` every 20 ms and
    ``ServoNode._tick`` every 10 ms records the inputs of the paper move down and back up; the
    recorded (joint state, dynamics) pairs are then replayed into a fresh ServoNode and timed:
    ``_tick`` whole, and its parts (kinematics, the law alone, F and J^T F, encoding the
    /osc/state record, the two publishes - publishers without subscribers); the parameter
    node's ``_evaluate`` per evaluation and the model evaluation alone.
(b) REALTIME graph: sim, parameter and servo in their own processes (loopback, a random
    ROS_DOMAIN_ID in 150-200), the paper move down and up again for ``--seconds`` while the
    package's recorder (``record``, its own process, as in bringup) records /osc/state,
    /osc/dynamics, /joint_torques, /osc/goal_status and /sim/stats; the figures are read from
    its bag, whose log times are the DDS receive times. Figures:
      - rates: messages per second of /osc/state and /osc/dynamics, counted by their receive
        times, and from their stamps (records over the stamp span);
      - tick jitter: |interval - 10 ms| of consecutive /joint_torques, with the DDS receive
        timestamps of the recorder (MessageInfo.received_timestamp, system clock) - the
        servo's own stamps are joint-state stamps, quantised to the sim's 1 ms samples;
      - latency: received_timestamp of a /joint_torques minus its header.stamp (the stamp of
        the joint state it answers, the sim's ROS clock = the system clock in realtime).
    The servo's own compute summary (its log line at exit) and the sim's real-time factor are
    printed too.
Targets: servo compute p99 <= 100 us; rates >= 99.5 % of nominal; jitter p99 <= 1 ms;
latency p50 <= 1 ms, p99 <= 2 ms. No asserts: the figures depend on the machine and its load.
"""

import argparse
import json
import os
from pathlib import Path
import re
import sys
import tempfile
import time

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
import numpy as np
import rclpy
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from puma_osc.core import goals, robot
from puma_osc.core.stamps import NS_PER_S as NS
from puma_osc.core.stamps import stamp_to_ns
from puma_osc.experiment.bringup import matched_publishers
from puma_osc.experiment.process import Process
from puma_osc.ros import bag, domains, qos
from puma_osc.ros.joints import joint_state_msg, read_joint_state
from puma_osc.ros.node import ContextNode, freeze_garbage_collector
from puma_osc.ros.osc_msgs import DynamicsReader, decode_state, encode_output
from puma_osc.ros.paths import ExecutableNotFound, executable, with_dds_profile
from puma_osc.ros.records import decode_record
from sim_bridge.core.report import rtf

SERVO_PERIOD_NS = 10_000_000
PARAMETER_PERIOD_NS = 20_000_000
PLANE_Y = -0.15005
MOVE = 0.30  # [m]
TARGETS = {'tick_p99_us': 150.0, 'law_p99_us': 100.0, 'rate_fraction': 0.995, 'jitter_p99_ms': 1.0,
           'latency_p50_ms': 1.0, 'latency_p99_ms': 2.0}


def _stats(us) -> str:
    us = np.asarray(us, dtype=float)
    return f'median {np.median(us):8.1f}   p99 {np.percentile(us, 99):8.1f}'


def _row(label: str, us, target=None):
    line = f'  {label:44} {_stats(us)} us'
    if target is not None:
        p99 = float(np.percentile(us, 99))
        line += f'   (target p99 <= {target:g} us: {"met" if p99 <= target else "MISSED"})'
    print(line)


def _stamp(ns: int) -> Time:
    return Time(sec=ns // NS, nanosec=ns % NS)


def _goal_msg(x_goal) -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = 'base_link'
    msg.header.stamp = _stamp(time.time_ns())
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = \
        float(x_goal[0]), PLANE_Y, float(x_goal[1])
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = goals.pitch_quaternion(float(x_goal[2]))
    return msg


# -- (a) in-process -------------------------------------------------------------------------


def record_inputs(seconds_per_move: float = 2.0):
    """Closed loop plant + parameter + servo in this process; the servo's inputs per tick.

    Returns [(joint-state msg, Dynamics, goal msg or None)] and the parameter node's inputs.
    """
    from puma_osc.nodes.parameter import ParameterNode
    from puma_osc.nodes.servo import ServoNode
    from sim_bridge.core.plant import Plant, PlantOptions

    servo, param = ServoNode(), ParameterNode()
    reader = DynamicsReader(servo.osm.m)
    plant = Plant(PlantOptions(held_joints=tuple(robot.PLANAR_HELD)))
    try:
        plant.release_brakes()
        x0 = servo.osm.forward(robot.Q_PAPER_START)
        goal_list = [x0 - np.array([0.0, MOVE, 0.0]), x0]
        ticks_per_move = int(seconds_per_move * NS / SERVO_PERIOD_NS)
        inputs, dyn = [], None
        sent = []
        publish = servo.torque_pub.publish
        servo.torque_pub.publish = lambda msg: (sent.append(msg), publish(msg))
        for k in range(ticks_per_move * len(goal_list)):
            s = plant.state()
            js = joint_state_msg(_stamp(k * SERVO_PERIOD_NS), s.q, s.qdot, s.effort)
            if (k * SERVO_PERIOD_NS) % PARAMETER_PERIOD_NS == 0:
                param._evaluate((k * SERVO_PERIOD_NS, s.q.copy(), s.qdot.copy()))
                dyn = reader.read(param.last_msg)  # serialized /osc/dynamics
            goal = None
            if k % ticks_per_move == 0 and k > 0 or k == 1:
                goal = _goal_msg(goal_list[(k // ticks_per_move)])
                servo._on_goal(goal)
            servo._tick((k * SERVO_PERIOD_NS, s.q.copy(), s.qdot.copy()), dyn)
            inputs.append((js, dyn, goal))
            if sent:
                plant.set_command(np.array(deserialize_message(sent[-1], JointState).effort))
            plant.step(10)
        return inputs, servo.desk.goal_seq
    finally:
        plant.close()
        servo.destroy_node()
        param.destroy_node()


def _timed(fn, args_list, repeat: int = 1) -> np.ndarray:
    clock = time.perf_counter
    out = []
    for _ in range(repeat):
        for args in args_list:
            t0 = clock()
            fn(*args)
            out.append(clock() - t0)
    return np.array(out) * 1e6


def bench_in_process(repeat: int = 5):
    """(a): the servo's tick on recorded inputs, whole and in parts, and the parameter
    level's evaluation, all in this process."""
    inputs, n_goals = record_inputs()
    print(f'(a) in-process, {len(inputs)} recorded servo ticks (paper move down and up, '
          f'{n_goals} goals accepted), replayed {repeat} times')
    raws = [serialize_message(js) for js, _, _ in inputs]
    servo, times, to_torque, ticks_ok = _servo_ticks(inputs, raws, repeat)
    try:
        _row('servo tick whole (serialized joint state in -> torque and /osc/state out)',
             np.array(times) * 1e6, TARGETS['tick_p99_us'])
        _row('  up to the /joint_torques publish', np.array(to_torque) * 1e6)
        print(f'    (ticks that published torques, per pass: {ticks_ok[1:]} of {len(inputs)})')
        _servo_parts(servo, inputs, raws, repeat)
    finally:
        servo.destroy_node()
    _parameter_evaluation(inputs, repeat)


def _servo_ticks(inputs, raws, repeat: int) -> tuple:
    """Replay the inputs through a fresh ServoNode per pass (every goal new to it; pass 0
    warms up): (the last node, whole tick times [s], times up to the /joint_torques publish
    [s], torque ticks per pass), of the ticks that command."""
    from puma_osc.nodes.servo import ServoNode
    clock = time.perf_counter
    times, to_torque, ticks_ok = [], [], []
    for r in range(repeat + 1):
        servo = ServoNode()
        freeze_garbage_collector()  # as puma_osc.ros.node.run does before the node spins
        publish = servo.torque_pub.publish
        published_at = []

        def timed_publish(msg, publish=publish, published_at=published_at):
            published_at.append(clock())
            publish(msg)

        servo.torque_pub.publish = timed_publish
        for raw, (_, dyn, goal) in zip(raws, inputs, strict=True):
            if goal is not None:
                servo._on_goal(goal)
            servo.dynamics.add(dyn)
            published_at.clear()
            t0 = clock()
            servo._on_joint_state(raw)  # what a joint state costs the servo, all of it
            t1 = clock()
            if published_at and r > 0:
                times.append(t1 - t0)
                to_torque.append(published_at[0] - t0)
        ticks_ok.append(servo.ticks)
        if r < repeat:
            servo.destroy_node()
    return servo, times, to_torque, ticks_ok


def _servo_parts(servo, inputs, raws, repeat: int):
    """The parts of the servo's tick, on the same inputs."""
    from puma_osc.control.rule import ServoRule
    from puma_osc.control.servo_config import rule_config
    osm = servo.osm
    states = [read_joint_state(js) for js, _, _ in inputs]
    _row("  JointStateCodec.parse (the sim's layout)",
         _timed(servo.codec.parse, [(raw,) for raw in raws], repeat))
    _row('  (rclpy deserialize + read_joint_state, the other layouts)',
         _timed(lambda raw: read_joint_state(deserialize_message(raw, JointState)),
                [(raw,) for raw in raws], repeat))
    _row('  osm.kinematics (x, xdot, J, cond)', _timed(osm.kinematics, states, repeat))
    kins = [osm.kinematics(q, qdot) for q, qdot in states]
    goal_x = [r['x_goal'] for r in _replay_records(inputs)]
    x_tildes = [osm.task_error(k.x, g) for k, g in zip(kins, goal_x, strict=True)]
    # the production rule, as the node calls it (ServoRule: kinematics, the law, eqs. 7-8,
    # the clip), and the law alone
    rule = ServoRule(osm, rule_config(servo.cfg))
    law_args = [(xt, k.xdot, 1.0) for xt, k in zip(x_tildes, kins, strict=True)]
    _row('  ServoRule.law (the law alone)', _timed(rule.law, law_args, repeat),
         TARGETS['law_p99_us'])
    rule_args = [(q, qdot, stamp_to_ns(js.header.stamp), dyn, g)
                 for (q, qdot), (js, dyn, _), g in zip(states, inputs, goal_x, strict=True)]
    rule.reset()
    _row('  ServoRule.update (kinematics, law, F (8), J^T F (7), clip)',
         _timed(rule.update, rule_args, repeat))
    rule.reset()
    outs = [rule.update(*a) for a in rule_args]
    _row('  StateWriter.serialize (/osc/state record, CDR)',
         _timed(servo.state_writer.serialize, [(o, 1) for o in outs], repeat))
    _row('  (encode_output: the record as a message, for rclpy to serialize)',
         _timed(encode_output, [(o, 1) for o in outs], repeat))
    _row('  JointStateCodec.effort_message (torque command, CDR)',
         _timed(servo.codec.effort_message, [(0, np.zeros(6))] * len(outs), repeat))
    _row('  (joint_state_msg: the command as a message)',
         _timed(lambda: joint_state_msg(_stamp(0), effort=np.zeros(6)), [()] * len(outs),
                repeat))
    torque = servo.codec.effort_message(0, np.zeros(6))
    _row('  publish /joint_torques (serialized)', _timed(servo.torque_pub.publish,
                                                         [(torque,)] * len(outs), repeat))
    state = servo.state_writer.serialize(outs[len(outs) // 4], 1)
    _row('  publish /osc/state (serialized)', _timed(servo.state_pub.publish,
                                                     [(state,)] * len(outs), repeat))


def _parameter_evaluation(inputs, repeat: int):
    """The parameter level's evaluation on the recorded joint states of its grid."""
    from puma_osc.nodes.parameter import ParameterNode
    param = ParameterNode()
    try:
        evals = [((stamp_to_ns(js.header.stamp), *read_joint_state(js)),) for js, _, _ in inputs
                 if int(js.header.stamp.nanosec) % PARAMETER_PERIOD_NS == 0]
        _row('parameter ParameterNode._evaluate (whole)', _timed(param._evaluate, evals,
                                                                 repeat))
        qs = [(sample[1],) for (sample,) in evals]
        _row('  osm.evaluate (Lambda, Pi, p)', _timed(param.osm.evaluate, qs, repeat))
    finally:
        param.destroy_node()


def _replay_records(inputs):
    """The /osc/state fields of the recorded ticks (decoded from a replay)."""
    cache = getattr(_replay_records, 'cache', None)
    if cache is not None and cache[0] is inputs:
        return cache[1]
    from puma_osc.nodes.servo import ServoNode
    servo = ServoNode()
    out = []
    try:
        published = []
        servo.state_pub.publish = published.append  # capture instead of sending
        for js, dyn, goal in inputs:
            if goal is not None:
                servo._on_goal(goal)
            n = len(published)
            servo._tick((stamp_to_ns(js.header.stamp), *read_joint_state(js)), dyn)
            if len(published) > n:
                r = decode_state(deserialize_message(published[-1], Float64MultiArray))
                r['stamp'] = r.pop('stamp_ns')
                out.append(r)
    finally:
        servo.destroy_node()
    _replay_records.cache = (inputs, out)
    return out


# -- (b) the realtime graph -------------------------------------------------------------------


def _executable(name: str) -> list:
    try:
        return executable(name)
    except ExecutableNotFound as err:
        raise SystemExit(str(err)) from None


def _config_dir() -> Path:
    for candidate in (Path(sys.prefix) / 'share' / 'puma_osc' / 'config',
                      Path(__file__).resolve().parents[2] / 'config'):
        if (candidate / 'servo.yaml').exists():
            return candidate
    raise SystemExit('config/servo.yaml not found')


RECORDED_TOPICS = ('/osc/state', '/osc/dynamics', '/joint_torques', '/osc/goal_status',
                   '/sim/stats')
"""What the package's recorder (``record``, puma_osc.nodes.record) takes for the figures."""


class Probe(ContextNode):
    """This process's node on the graph's domain: goals out, the newest /osc/state in.

    The series the figures come from are not taken here: the package's recorder records them
    (its log times are the DDS receive times, MessageInfo.received_timestamp, in real time),
    and ``Series`` reads them from its bag.
    """

    def __init__(self, domain_id: int):
        from rclpy.experimental import EventsExecutor
        super().__init__(domain_id, 'bench_graph', executor_class=EventsExecutor)
        self.last_state = None
        self.goals_sent = []  # stamps [ns] of the goals, system time
        self.goal_pub = self.node.create_publisher(PoseStamped, '/osc/goal', qos.GOAL)
        self.node.create_subscription(Float64MultiArray, '/osc/state', self._on_state,
                                      qos.STATE)

    def _on_state(self, msg):
        self.last_state = msg


class Series:
    """(stamp [ns], receive time [ns]) of /osc/state, /osc/dynamics and /joint_torques, the
    receive time of each goal's /osc/goal_status, and the sim's physics lags, read from the
    recorder's bag between ``start_ns`` and ``end_ns`` (receive times, system clock)."""

    def __init__(self, bag_dir: Path, goals_sent, start_ns: int, end_ns: int):
        msgs = bag.read_topics(bag_dir, list(RECORDED_TOPICS))

        def within(topic):
            return [m for m in msgs.get(topic, []) if start_ns <= m.log_time_ns <= end_ns]
        self.state, self.dynamics, self.torques = (
            [(m.stamp_ns, m.log_time_ns) for m in within(t)]
            for t in ('/osc/state', '/osc/dynamics', '/joint_torques'))
        self.goals_sent = list(goals_sent)
        self.goal_answers = {int(json.loads(m.msg.data)['stamp_ns']): m.log_time_ns
                             for m in msgs.get('/osc/goal_status', [])}
        stats = [(m.log_time_ns, decode_record(m.msg)) for m in msgs.get('/sim/stats', [])]
        self.sim_lags = [(t, float(r['max_lag_s'][0])) for t, r in stats
                         if start_ns <= t <= end_ns]
        self.sim_last = stats[-1][1] if stats else None  # the newest /sim/stats record


def _rate(pairs, nominal_hz: float, seconds: float) -> str:
    if len(pairs) < 2:
        return 'no messages'
    stamps = np.array([s for s, _ in pairs], dtype=np.int64)
    recv = np.array([r for _, r in pairs], dtype=np.int64)
    by_recv = (len(pairs) - 1) / ((recv[-1] - recv[0]) / NS)
    unique = np.unique(stamps)
    by_stamp = (len(unique) - 1) / ((unique[-1] - unique[0]) / NS)
    ok = min(by_recv, by_stamp) >= TARGETS['rate_fraction'] * nominal_hz
    return (f'{by_recv:7.2f} Hz by receive time, {by_stamp:7.2f} Hz by stamps '
            f'({len(pairs)} messages, {len(unique)} distinct stamps in {seconds:g} s; '
            f'target >= {TARGETS["rate_fraction"] * nominal_hz:g} Hz: '
            f'{"met" if ok else "MISSED"})')


EXECUTORS = {'single': 'rclpy.executors.SingleThreadedExecutor',
             'events': 'rclpy.experimental.EventsExecutor'}
NODE_CLASSES = {'servo': 'puma_osc.nodes.servo.ServoNode',
                'parameter': 'puma_osc.nodes.parameter.ParameterNode'}


def _node_command(node: str, executor: str) -> list:
    """The installed console script, or the node class run with a chosen executor."""
    if executor == 'installed':
        return _executable(node)
    (cmod, cname), (emod, ename) = (s.rsplit('.', 1) for s in (NODE_CLASSES[node],
                                                                 EXECUTORS[executor]))
    code = (f'import sys; from {cmod} import {cname}; from {emod} import {ename}; '
            f'from puma_osc.ros.node import run; '
            f'sys.exit(run({cname}, sys.argv, executor_class={ename}))')
    return [sys.executable, '-c', code]


GOAL_SHADOW_NS = 100_000_000  # [ns] after a goal, left out of the second set of figures
STALL_GAP_PERIODS = 3  # a receive interval this many periods long or more marks a stall
STALL_LAG_S = 0.02  # [s] a /sim/stats record with a larger physics lag marks a stall
STALL_MARGIN_NS = (50_000_000, 100_000_000)  # [ns] before and after a stall, left out with it


def stall_windows(torques, sim_lags, period_ns: int) -> list:
    """[(start, end)] receive-time windows [ns] around the stalls of a run: a /joint_torques
    receive interval of STALL_GAP_PERIODS periods or more, or a /sim/stats record whose largest
    physics lag exceeds STALL_LAG_S (``sim_lags``: (receive time [ns], lag [s]) pairs, the lag
    of the 100 ms before), each widened by STALL_MARGIN_NS and merged when they overlap."""
    recv = np.array([r for _, r in torques], dtype=np.int64)
    spans = [(int(recv[i]), int(recv[i + 1])) for i in
             np.flatnonzero(np.diff(recv) >= STALL_GAP_PERIODS * period_ns)]
    spans += [(int(t - 100_000_000), int(t)) for t, lag in sim_lags if lag > STALL_LAG_S]
    out = []
    for a, b in sorted(spans):
        a, b = a - STALL_MARGIN_NS[0], b + STALL_MARGIN_NS[1]
        if out and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


def _timing(torques, label: str, period_ns: int, shadow=None, windows=()):
    """Tick jitter and latency of /joint_torques (stamp, receive time) pairs; ``shadow``:
    goal times [ns] whose next GOAL_SHADOW_NS are left out, ``windows``: receive-time windows
    left out (intervals ending there too)."""
    stamps = np.array([s for s, _ in torques], dtype=np.int64)
    recv = np.array([r for _, r in torques], dtype=np.int64)
    keep = np.ones(recv.size, bool)
    for g in shadow or ():
        keep &= ~((recv >= g) & (recv < g + GOAL_SHADOW_NS))
    for a, b in windows:
        keep &= ~((recv >= a) & (recv <= b))
    interval_keep = keep[1:] & keep[:-1]
    jitter_ms = (np.abs(np.diff(recv) - period_ns) / 1e6)[interval_keep]
    stamp_jitter_ms = (np.abs(np.diff(stamps) - period_ns) / 1e6)[interval_keep]
    latency_ms = ((recv - stamps) / 1e6)[keep]
    print(f'  {label} ({int(keep.sum())} torques):')
    if jitter_ms.size == 0:
        print('    (no intervals left)')
        return
    p99j = np.percentile(jitter_ms, 99)
    print(f'    tick jitter |interval - {period_ns / 1e6:g} ms|, receive times: median '
          f'{np.median(jitter_ms):.3f} ms, p99 {p99j:.3f} ms, max {jitter_ms.max():.3f} ms '
          f'(target p99 <= 1 ms: {"met" if p99j <= 1.0 else "MISSED"})')
    print(f'    the same on the stamps (1 ms joint-state samples): median '
          f'{np.median(stamp_jitter_ms):.3f} ms, p99 {np.percentile(stamp_jitter_ms, 99):.3f} ms')
    p50, p99 = np.percentile(latency_ms, [50, 99])
    print(f'    latency joint state -> torque (receive time - stamp): p50 {p50:.3f} ms (target '
          f'<= 1 ms: {"met" if p50 <= 1.0 else "MISSED"}), p99 {p99:.3f} ms (target <= 2 ms: '
          f'{"met" if p99 <= 2.0 else "MISSED"}), max {latency_ms.max():.3f} ms')


def _free_domain(tries: int = 10):
    """(Probe, domain id) of a domain where no other node shows up in 1.5 s: the environment's
    ROS_DOMAIN_ID first, if set, else (and then) random ones in 150-200."""
    first = os.environ.get('ROS_DOMAIN_ID', '').strip() or None
    for i in range(tries):
        domain = domains.domain_id(first if i == 0 else None, 150, 200)
        probe = Probe(domain)
        probe.spin_for(1.5)
        others = [n for n, _ in probe.node.get_node_names_and_namespaces()
                  if n != 'bench_graph']
        if not others:
            return probe, domain
        probe.close()
    raise SystemExit("no free ROS domain id (the environment's, then 150-200)")


def bench_graph(seconds: float, executor: str = 'installed', rate_hz: float = 100.0):
    probe, domain = _free_domain()
    env = with_dds_profile(dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                                ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED='1'))
    env.pop('ROS_STATIC_PEERS', None)
    config = _config_dir()
    logdir = Path(tempfile.mkdtemp(prefix='bench_graph_'))
    cmds = {
        'sim': [*_executable('sim'), '--ros-args', '-p', 'held_joints:=[1,4,6]'],
        'parameter': _node_command('parameter', executor) + [
            '--ros-args', '--params-file', str(config / 'parameter.yaml')],
        'servo': _node_command('servo', executor) + [
            '--ros-args', '--params-file', str(config / 'servo.yaml'), '-p',
            f'rate_hz:={rate_hz:g}'],
    }
    period_ns = int(round(1e9 / rate_hz))
    how = 'as installed' if executor == 'installed' else f'with the {executor} executor'
    print(f'\n(b) REALTIME graph: sim, parameter, servo ({how}) in their own processes, domain '
          f'{domain}, logs in {logdir}')
    bag_dir = logdir / 'bag'
    recorder = Process('record', [*_executable('record'), '-o', str(bag_dir), '--topics',
                                  *RECORDED_TOPICS], env, logdir)
    procs = {}
    try:
        if not probe.spin_until(lambda: 'record: recording' in recorder.log(), 60.0):
            raise SystemExit(f'the recorder did not start within 60 s:\n{recorder.tail()}')
        for name, cmd in cmds.items():
            procs[name] = Process(name, cmd, env, logdir)
        if not probe.spin_until(lambda: probe.last_state is not None and all(
                matched_publishers(recorder.log()).get(t, 0) >= 1 for t in RECORDED_TOPICS
                if t != '/osc/goal_status'), 60.0):
            raise SystemExit('no /osc/state, or the recorder did not match the publishers, '
                             'within 60 s')
        probe.spin_for(2.0)  # warm-up
        x0 = decode_state(probe.last_state)['x'].copy()
        goal_list = [x0 - np.array([0.0, MOVE, 0.0]), x0]
        start_ns = time.time_ns()
        t0 = time.monotonic()
        k = 0
        while time.monotonic() - t0 < seconds:
            goal = _goal_msg(goal_list[k % 2])
            probe.goals_sent.append(goal.header.stamp.sec * NS + goal.header.stamp.nanosec)
            probe.goal_pub.publish(goal)
            k += 1
            probe.spin_for(min(2.5, seconds - (time.monotonic() - t0)))
        end_ns = time.time_ns()
    finally:
        probe.close()
        for proc in procs.values():  # all at once, then wait for each
            proc.interrupt()
        for proc in procs.values():
            proc.stop(timeout=15.0)
        recorder.stop(timeout=30.0)  # last: it writes what it received, closes the bag
    rec = Series(bag_dir, probe.goals_sent, start_ns, end_ns)
    logs = {name: (logdir / f'{name}.log').read_text() for name in procs}
    print(f'  {k} goals sent during {seconds:g} s (the paper move down, then up, ...)')
    print(f'  servo rate:      {_rate(rec.state, rate_hz, seconds)}')
    print(f'  parameter rate:  {_rate(rec.dynamics, 50.0, seconds)}')
    print(f'  torque rate:     {_rate(rec.torques, rate_hz, seconds)}')
    answers = [(rec.goal_answers[g] - g) / 1e6 for g in rec.goals_sent if g in rec.goal_answers]
    if answers:
        print(f'  goal -> /osc/goal_status round trip (the servo checks the straight path in '
              f'its executor): {", ".join(f"{a:.1f}" for a in answers)} ms')
    if len(rec.torques) > 2:
        windows = stall_windows(rec.torques, rec.sim_lags, period_ns)
        start = rec.torques[0][1]
        _timing(rec.torques, 'all ticks, stalls counted', period_ns)
        if windows:
            listed = ', '.join(f'{(a - start) / 1e9:.2f}-{(b - start) / 1e9:.2f} s'
                               for a, b in windows)
            _timing(rec.torques, f'without the stall windows ({listed} after the first '
                    'torque: a torque gap of 3 periods or a sim lag > 20 ms, widened by '
                    '50 ms before and 100 ms after)', period_ns, windows=windows)
        else:
            print('  no stall window found (no torque gap of 3 periods, no sim lag > 20 ms)')
        _timing(rec.torques, f'ticks more than {GOAL_SHADOW_NS / 1e6:g} ms after a goal, '
                'stall windows left out', period_ns, rec.goals_sent, windows)
    m = re.search(r'(\d+) ticks; compute per tick median (\d+) us, p99 (\d+) us', logs['servo'])
    if m:
        print(f'  as the servo logs it at exit (whole run): {m.group(1)} ticks, '
              f'compute per tick median {m.group(2)} us, p99 {m.group(3)} us')
    last = rec.sim_last
    if last is not None and 'wall_s' in last:
        print(f'  sim (its last /sim/stats record): real-time factor '
              f'{rtf(last["sim_time_s"][0], last["wall_s"][0]):.4f}, overruns '
              f'{int(last["overruns"][0])}')
    for name, text in logs.items():
        if 'Traceback' in text:
            print(f'  {name} log has a Traceback: see {logdir / (name + ".log")}')


def main(args=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--seconds', type=float, default=10.0, help='realtime recording [s]')
    ap.add_argument('--repeat', type=int, default=5, help='in-process replays of the inputs')
    ap.add_argument('--skip-graph', action='store_true', help='only the in-process part')
    ap.add_argument('--rate-hz', type=float, default=100.0, help='servo rate of the graph [Hz]')
    ap.add_argument('--skip-in-process', action='store_true', help='only the graph part')
    ap.add_argument('--executor', choices=['installed', *EXECUTORS], default='installed',
                    help='executor of the parameter and servo processes: as their console '
                         'scripts have it, or single (SingleThreadedExecutor) / events '
                         '(EventsExecutor) for a comparison')
    ns = ap.parse_args(args)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('ROS_DOMAIN_ID', str(domains.domain_id(None, 150, 200)))
    if not ns.skip_in_process:
        with_dds_profile(os.environ)
        rclpy.init(args=[])
        try:
            bench_in_process(ns.repeat)
        finally:
            rclpy.try_shutdown()
    if not ns.skip_graph:
        bench_graph(ns.seconds, ns.executor, ns.rate_hz)


if __name__ == '__main__':
    main()
