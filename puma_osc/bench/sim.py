"""Benchmark of the simulator: ``python -m puma_osc.bench.sim [--seconds S]``.

1. physics steps per second of the plant alone (free arm, planar brakes, all brakes);
2. realtime mode with 1 kHz physics and publishing: the ``sim`` node in its own process, a
   100 Hz gravity-torque client here; the node's real-time factor over 1 s windows (its
   /sim/stats records at 1 Hz) and the inter-arrival times of /joint_states seen here;
3. lockstep mode against a trivial responder here that answers every joint state at once with
   the gravity torques of the nominal model: control ticks per second.

4. (``--only stamps``) whether the real-time stamps follow the physics under load: the paper
   experiment in real time (bringup, sliding) beside ``--busy`` busy loops (``yes``, started
   and ended here), then ``puma_osc.analysis.metrics.stamp_consistency`` of its bag (median
   |d(nu)/dt over the stamps - nu_dot| / |nu_dot| in the cruise) and the sim's publication
   delay and overruns from its /sim/stats.

Figures, not assertions: the machine is shared and noisy. Targets: RTF >= 0.99, lockstep
>= 500 ticks/s, stamp consistency <= 20 %. DDS stays on loopback with a random ROS_DOMAIN_ID in
150..200 (``--domain-id`` to choose).
"""

import argparse
import os
from pathlib import Path
import subprocess
import tempfile
import time
from types import SimpleNamespace

import numpy as np
import pinocchio as pin

from puma_osc.core import robot
from puma_osc.core.model import build_model
from puma_osc.experiment.process import Process
from puma_osc.ros.domains import domain_id as pick_domain_id
from puma_osc.ros.paths import executable
from sim_bridge.core.plant import Plant, PlantOptions
from sim_bridge.core.report import run_figures


def _pct(values, unit='', scale=1.0, fmt='.3f') -> str:
    v = np.asarray(values, dtype=float) * scale
    if v.size == 0:
        return 'no samples'
    p = np.percentile(v, [0, 5, 50, 95, 100])
    return (f'min {p[0]:{fmt}}  p5 {p[1]:{fmt}}  median {p[2]:{fmt}}  p95 {p[3]:{fmt}}  '
            f'max {p[4]:{fmt}} {unit} (n = {v.size})')


def bench_plant(steps: int = 3000, repeats: int = 5):
    """Physics steps per second of the plant alone, three brake configurations."""
    print('== plant alone (PyBullet + Pinocchio rotor inertia, dt = 1 ms)')
    cases = [('free arm', PlantOptions(), False),
             ('planar: joints 1, 4, 6 braked', PlantOptions(held_joints=robot.PLANAR_HELD), False),
             ('all joints braked', PlantOptions(), True),
             ('free arm + friction + 2 kg payload',
              PlantOptions(friction=True, payload_mass=2.0), False)]
    model = build_model()
    data = model.createData()
    for name, options, braked in cases:
        plant = Plant(options)
        if not braked:
            plant.release_brakes()
        plant.set_command(pin.computeGeneralizedGravity(model, data, robot.Q_PAPER_START))
        rates = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            plant.step(steps)
            rates.append(steps / (time.perf_counter() - t0))
            plant.reset()
            if not braked:
                plant.release_brakes()
        plant.close()
        print(f'  {name:38s} steps/s: {_pct(rates, "", 1.0, ".0f")}  '
              f'(median {np.median(rates) / 1000:.1f}x the 1 kHz real-time need)')


def _graph(domain_id: int, name: str):
    """This process's node on the benchmark's domain (an EventsExecutor), collecting the
    sim's /sim/stats messages as a bag's reader gives them (``stats``)."""

    from rclpy.experimental import EventsExecutor
    from std_msgs.msg import Float64MultiArray

    from puma_osc.ros import qos
    from puma_osc.ros.node import ContextNode
    graph = ContextNode(domain_id, name, executor_class=EventsExecutor)
    graph.stats = []
    graph.node.create_subscription(Float64MultiArray, '/sim/stats',
                                   lambda m: graph.stats.append(SimpleNamespace(msg=m)),
                                   qos.SIM_STATS)
    return graph


def _sim_stats(graph) -> 'dict | None':
    """The /sim/stats records the graph's node received, {field: (N,) array} (analyze's)."""
    from puma_osc.analysis.analyze import sim_stats_from_messages
    return sim_stats_from_messages(graph.stats)


def _stop(proc, graph) -> tuple:
    """Stop the sim, take the last /sim/stats (sent at shutdown), close the graph's node:
    (the sim's exit code, its /sim/stats records)."""
    code = proc.stop(timeout=15.0)
    graph.spin_for(2.0)  # the last /sim/stats waits in the reader
    stats = _sim_stats(graph)
    graph.close()
    return code, stats


def _window_rates(stats, per_second: float) -> list:
    """Sim time per wall time between consecutive /sim/stats records (1 s apart at
    stats_rate_hz 1), times ``per_second``; the last record (sent at shutdown) closes no
    window."""
    if stats is None or len(stats['wall_s']) < 3:
        return []
    sim, wall = np.diff(stats['sim_time_s'][:-1]), np.diff(stats['wall_s'][:-1])
    return [float(a / b * per_second) for a, b in zip(sim, wall, strict=True) if b > 0]


def _summary(stats) -> str:
    """The run's figures from the sim's last /sim/stats record (sent at shutdown)."""
    f = run_figures(stats)
    if f is None:
        return 'missing (no /sim/stats record)'
    return (f'RTF {f["rtf"]:.4f} (sim {f["sim_time_s"]:.3f} s / wall {f["wall_s"]:.3f} s), '
            f'overruns {f["overruns"]} (dropped {f["dropped_s"]:.3f} s), late steps '
            f'{f["late_steps"]}, max lag {f["max_lag_ms"]:.1f} ms, joint states '
            f'{f["joint_states"]}, commands accepted {f["commands_accepted"]}, rejected '
            f'{f["commands_rejected"]}, lockstep timeouts {f["lockstep_timeouts"]}, watchdog '
            f'trips {f["watchdog_trips"]}')


def _start_sim(args, env, log_path: Path) -> Process:
    return Process(log_path.stem, [*executable('sim'), '--ros-args'] + args, env,
                   log_path.parent)


def bench_realtime(env, domain_id: int, seconds: float, tmp: Path):
    """RTF of the node in realtime mode (1 kHz physics and publishing), 100 Hz client."""
    from sensor_msgs.msg import JointState

    from puma_osc.ros import qos
    from puma_osc.ros.joints import joint_state_msg, read_joint_state

    print(f'== realtime mode, 1 kHz physics and /joint_states, ~{seconds:g} s')
    log_path = tmp / 'sim_realtime.log'
    proc = _start_sim(['-p', 'clock_mode:=realtime', '-p', 'stats_rate_hz:=1.0',
                       '-p', 'commander:=/bench_realtime_client'], env, log_path)
    graph = _graph(domain_id, 'bench_realtime_client')
    model = build_model()
    data = model.createData()
    arrivals, latest = [], [None]

    def on_state(msg):
        arrivals.append(time.perf_counter())
        latest[0] = msg

    pub = graph.node.create_publisher(JointState, '/joint_torques', qos.JOINT_TORQUES)
    graph.node.create_subscription(JointState, '/joint_states', on_state, qos.JOINT_STATES)

    def command():
        msg = latest[0]
        if msg is not None:
            q, _ = read_joint_state(msg)
            tau = pin.computeGeneralizedGravity(model, data, q)
            pub.publish(joint_state_msg(msg.header.stamp, effort=tau))

    graph.node.create_timer(0.01, command)
    graph.spin_until(lambda: len(arrivals) > 0, 20.0)
    start = len(arrivals)
    graph.spin_for(seconds)
    code, stats = _stop(proc, graph)
    rtf = _window_rates(stats, 1.0)
    steady = rtf[1:] if len(rtf) > 2 else rtf
    gaps = np.diff(arrivals[start:])
    print(f'  node RTF per 1 s window (first dropped): {_pct(steady, "", 1.0, ".4f")}')
    if steady:
        print(f'  worst window RTF {min(steady):.4f} vs target 0.99: '
              f'{"met" if min(steady) >= 0.99 else "NOT met"}')
    print(f'  node (/sim/stats): {_summary(stats)} (exit code {code})')
    if gaps.size:
        print(f'  /joint_states received here: {gaps.size + 1} in {gaps.sum():.2f} s = '
              f'{gaps.size / gaps.sum():.1f} Hz; inter-arrival {_pct(gaps, "ms", 1e3, ".3f")}')


def bench_lockstep(env, domain_id: int, seconds: float, tmp: Path, label: str = 'free arm',
                   params=()):
    """Lockstep control ticks per second against a gravity-torque responder."""
    from sensor_msgs.msg import JointState

    from puma_osc.ros import qos
    from puma_osc.ros.joints import joint_state_msg, read_joint_state

    print(f'== lockstep mode, {label} (control period 10 ms = 10 physics steps), ~{seconds:g} s')
    log_path = tmp / f'sim_lockstep_{len(params)}.log'
    args = ['-p', 'clock_mode:=lockstep', '-p', 'stats_rate_hz:=1.0',
            '-p', 'commander:=/bench_lockstep_responder']
    for p in params:
        args += ['-p', p]
    proc = _start_sim(args, env, log_path)
    graph = _graph(domain_id, 'bench_lockstep_responder')
    model = build_model()
    data = model.createData()
    arrivals = []
    pub = graph.node.create_publisher(JointState, '/joint_torques', qos.JOINT_TORQUES)

    def on_state(msg):
        arrivals.append(time.perf_counter())
        q, _ = read_joint_state(msg)
        tau = pin.computeGeneralizedGravity(model, data, q)
        pub.publish(joint_state_msg(msg.header.stamp, effort=tau))

    graph.node.create_subscription(JointState, '/joint_states', on_state, qos.JOINT_STATES)
    graph.spin_until(lambda: len(arrivals) > 100, 20.0)
    start = len(arrivals)
    graph.spin_for(seconds)
    code, stats = _stop(proc, graph)
    rates = _window_rates(stats, 1.0 / 0.01)  # control period 10 ms
    steady = rates[1:] if len(rates) > 2 else rates
    t = np.asarray(arrivals[start:])
    windows = [np.sum((t >= a) & (t < a + 1.0)) for a in np.arange(t[0], t[-1] - 1.0, 1.0)] \
        if t.size > 1 else []
    print(f'  ticks/s seen by the responder, 1 s windows: {_pct(windows, "", 1.0, ".0f")}')
    print(f'  ticks/s reported by the node (1 s windows): {_pct(steady, "", 1.0, ".0f")}')
    if t.size > 1:
        rate = (t.size - 1) / (t[-1] - t[0])
        gaps = np.diff(t)
        print(f'  overall {rate:.0f} ticks/s = {rate / 100:.1f}x real time for a 100 Hz servo; '
              f'vs target 500: {rate / 500:.2f}; round trip {_pct(gaps, "ms", 1e3, ".3f")}')
    print(f'  node (/sim/stats): {_summary(stats)} (exit code {code})')


TARGET_STAMP_CONSISTENCY = 0.20
"""[-] the largest median relative error of d(nu)/dt over the stamps against nu_dot."""


def bench_stamps(domain_id: int, busy: int, tmp: Path):
    """The paper move in real time beside ``busy`` busy loops: stamp consistency."""
    from puma_osc.analysis import metrics
    from puma_osc.analysis.analyze import LoadedBag
    from puma_osc.experiment import bringup
    print(f'\nstamps under load: the paper experiment in real time (sliding) beside {busy} busy '
          'loop(s)')
    loops = [subprocess.Popen(['yes'], stdout=subprocess.DEVNULL) for _ in range(busy)]
    try:
        exp = bringup._load_yaml(bringup.resolve('experiment', 'paper'))
        record = bringup.run_one(exp, {}, 'sliding', 'realtime', tmp / 'stamps',
                                 bringup.ros_env(domain_id), say=lambda *_: None)
    finally:
        for proc in loops:
            proc.kill()
            proc.wait()
    if record['status'] != 'ok':
        print(f'  the run failed: {record["error"]}')
        return
    bag = LoadedBag(Path(record['bag']))
    value = metrics.stamp_consistency(bag.series)
    f = run_figures(bag.sim_stats) or {}
    verdict = 'no cruise' if value is None else (
        'met' if value <= TARGET_STAMP_CONSISTENCY else 'MISSED')
    print(f'  stamp consistency (median |d(nu)/dt over stamps - nu_dot| / |nu_dot|, cruise): '
          f'{"-" if value is None else f"{100 * value:.1f} %"} (target <= '
          f'{100 * TARGET_STAMP_CONSISTENCY:g} %: {verdict})')
    print(f'  sim: RTF {f.get("rtf", float("nan")):.3f}, overruns {f.get("overruns")} (dropped '
          f'{f.get("dropped_s", float("nan")):.2f} s), publication delay: median of the '
          f'records\' p50 {f.get("publish_delay_p50_ms_median", float("nan")):.2f} ms, max '
          f'{f.get("publish_delay_max_ms", float("nan")):.1f} ms')


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=5.0, help='per node run [s]')
    parser.add_argument('--only', choices=('plant', 'realtime', 'lockstep', 'stamps'),
                        default=None)
    parser.add_argument('--busy', type=int, default=2, help='busy loops beside the stamps run')
    parser.add_argument('--domain-id', type=int, help='ROS_DOMAIN_ID (default: random)')
    args = parser.parse_args(argv)
    domain_id = pick_domain_id(args.domain_id, 150, 200)
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=str(domain_id), PYTHONUNBUFFERED='1')
    env.pop('ROS_STATIC_PEERS', None)
    os.environ.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    print(f'sim_bridge benchmark ({os.cpu_count()} CPUs, ROS_DOMAIN_ID {domain_id}, loopback)')
    with tempfile.TemporaryDirectory(prefix='sim_bench_') as tmp:
        if args.only in (None, 'plant'):
            bench_plant()
        if args.only in (None, 'realtime'):
            bench_realtime(env, domain_id, args.seconds, Path(tmp))
        if args.only in (None, 'lockstep'):
            bench_lockstep(env, domain_id, args.seconds, Path(tmp))
            bench_lockstep(env, domain_id, args.seconds, Path(tmp),
                           'paper experiment: joints 1, 4, 6 braked', ['held_joints:=[1,4,6]'])
        if args.only in (None, 'stamps'):
            bench_stamps(domain_id, args.busy, Path(tmp))


if __name__ == '__main__':
    main()
