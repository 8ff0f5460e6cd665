"""``bringup``: run an experiment end to end (what ``ros2 launch`` would do).

    bringup --experiment paper [--mode realtime|lockstep] [--out results/paper]
            [--controllers sliding pd] [--scenario FILE] [--domain-id N] [--open-discovery]

For each controller of the experiment it starts ``sim``, ``parameter``, ``servo`` and ``record``
as separate processes with the YAMLs of config/ (merged with the experiment's and the scenario's
overrides, written to OUT/params/), waits for the graph, sends the experiment's goals one after
the other with a progress bar, keeps recording ``settle_s`` of sim time after arrival, then
stops every process with SIGINT (the recorder first, so the bag closes with everything) and
checks that all exit 0. Then it runs the analysis on the bags (metrics.json, CSV, figures).

DDS stays on this machine: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a ROS_DOMAIN_ID of its
own (random in 1..100) unless --domain-id or --open-discovery say otherwise. A node that dies is
reported with its last log lines and the rest are stopped; the exit code is then non-zero.

Experiment files (config/experiments/NAME.yaml) hold: description, coords, controllers, goals
(the waypoints of ``goal --sequence``), goal_timeout_s, settle_s, and optional per-node
parameter overrides under sim, parameter, servo. Scenario files (config/scenarios/NAME.yaml)
hold per-node overrides (and, optionally, per-controller servo overrides under
servo_by_controller) that are applied on top.
"""

import argparse
import json
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import time

import yaml

from puma_osc.paths import config_path

NODES = ('sim', 'parameter', 'servo')
EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


class BringupError(Exception):
    """Something failed; the message says what (with the last log lines of a dead node)."""


def _load_yaml(path: Path) -> dict:
    with open(path) as f:
        doc = yaml.safe_load(f) or {}
    if not isinstance(doc, dict):
        raise BringupError(f'{path}: expected a mapping at the top level')
    return doc


def resolve(kind: str, name: str) -> Path:
    """An experiment or scenario by name (config/<kind>s/NAME.yaml) or by path."""
    p = Path(name)
    if p.suffix in ('.yaml', '.yml') and p.exists():
        return p
    candidate = config_path(f'{kind}s', f'{name}.yaml')
    if not candidate.exists():
        known = sorted(x.stem for x in config_path(f'{kind}s').glob('*.yaml'))
        raise BringupError(f'no {kind} {name!r}: expected a file or one of {known}')
    return candidate


def node_params(node: str, overrides: list) -> dict:
    """config/<node>.yaml's parameters with the overrides applied in order."""
    base = _load_yaml(config_path(f'{node}.yaml'))
    params = dict(base.get(node, {}).get('ros__parameters', {}))
    for o in overrides:
        for key, value in (o or {}).items():
            params[key] = value
    return params


def exe(name: str) -> str:
    """A console script of this package: next to the interpreter, else on PATH."""
    local = Path(sys.executable).parent / name
    return str(local) if local.exists() else name


class Process:
    """One node in its own process, its output in a log file."""

    def __init__(self, name: str, argv: list, env: dict, log_dir: Path):
        self.name = name
        self.log_path = log_dir / f'{name}.log'
        self._log = open(self.log_path, 'w')
        self.popen = subprocess.Popen(argv, env=env, stdout=self._log, stderr=subprocess.STDOUT,
                                      start_new_session=True)

    def alive(self) -> bool:
        return self.popen.poll() is None

    def tail(self, n: int = 15) -> str:
        if not self._log.closed:
            self._log.flush()
        lines = self.log_path.read_text(errors='replace').splitlines()
        return '\n'.join(f'    {line}' for line in lines[-n:])

    def stop(self, timeout: float = 20.0) -> int:
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGINT)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.popen.pid, signal.SIGKILL)
                self.popen.wait()
        if not self._log.closed:
            self._log.close()
        return self.popen.returncode


class Progress:
    """A one-line progress bar on a terminal; a line per 10 % otherwise."""

    def __init__(self, label: str, stream=sys.stdout):
        self.label, self.stream = label, stream
        self.tty = stream.isatty()
        self.last = -1

    def update(self, fraction: float, text: str = ''):
        fraction = max(0.0, min(1.0, fraction))
        if self.tty:
            bar = '#' * int(30 * fraction) + '-' * (30 - int(30 * fraction))
            self.stream.write(f'\r  {self.label} [{bar}] {100 * fraction:5.1f} % {text}   ')
            self.stream.flush()
        elif int(fraction * 10) > self.last:
            self.last = int(fraction * 10)
            self.stream.write(f'  {self.label} {100 * fraction:5.1f} % {text}\n')
            self.stream.flush()

    def done(self, text: str):
        if self.tty:
            self.stream.write('\n')
        self.stream.write(f'  {self.label}: {text}\n')
        self.stream.flush()


def _ros_env(ns) -> dict:
    env = dict(os.environ)
    env['PYTHONUNBUFFERED'] = '1'
    if not ns.open_discovery:
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        env.pop('ROS_STATIC_PEERS', None)
    if ns.domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(ns.domain_id)
    elif not ns.open_discovery or 'ROS_DOMAIN_ID' not in env:
        env['ROS_DOMAIN_ID'] = str(random.SystemRandom().randrange(1, 101))
    return env


def run_one(exp: dict, scenario: dict, controller: str, mode: str, out: Path, env: dict,
            say=print) -> dict:
    """One run of one controller; returns the run description written to run.json."""
    run_dir = out / 'bags' / controller
    if run_dir.exists():
        import shutil
        shutil.rmtree(run_dir)
    params_dir = out / 'params' / controller
    logs = out / 'logs' / controller
    params_dir.mkdir(parents=True, exist_ok=True)
    logs.mkdir(parents=True, exist_ok=True)
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    common = {'clock_mode': mode}
    # lockstep: the servo answers no tick before the first goal, so the motion starts at
    # t = 0 whatever wall time the goal arrives at: the same metrics and CSV on every run.
    start = {'lockstep_start_on_goal': mode == 'lockstep'}
    servo_extra = (scenario.get('servo_by_controller') or {}).get(controller, {})
    layers = {
        'sim': [exp.get('sim'), scenario.get('sim'), {'clock_mode': mode}],
        'parameter': [{'coords': exp.get('coords', 'planar')}, exp.get('parameter'),
                      scenario.get('parameter'), common],
        'servo': [{'coords': exp.get('coords', 'planar')}, exp.get('servo'),
                  scenario.get('servo'), servo_extra, common, start, {'controller': controller}],
    }
    param_rate = node_params('parameter', layers['parameter']).get('rate_hz', 50.0)
    layers['servo'].append({'parameter_rate_hz': float(param_rate)})
    procs = {}
    try:
        argv = {}
        for node in NODES:
            params = node_params(node, layers[node])
            path = params_dir / f'{node}.yaml'
            with open(path, 'w') as f:
                yaml.safe_dump({node: {'ros__parameters': params}}, f, sort_keys=False)
            argv[node] = [exe(node), '--ros-args', '--params-file', str(path)]
        rec = [exe('record'), '-o', str(run_dir)]
        if mode == 'lockstep':
            rec.append('--use-sim-time')
        # the recorder first, so that it sees the whole run
        procs['record'] = Process('record', rec, env, logs)
        _wait_for_line(procs['record'], 'record: recording', 20.0)
        for node in ('parameter', 'servo', 'sim'):
            procs[node] = Process(node, argv[node], env, logs)
        say(f'  {controller}: sim, parameter, servo, record started ({mode})')
        # the recorder must have matched the publishers before anything moves
        for topic in ('/joint_states', '/osc/state', '/osc/dynamics', '/joint_torques'):
            _wait_for_line(procs['record'], f'record: matched {topic}', 60.0, procs)
        result = _drive(exp, procs, env, controller, say)
        return {'controller': controller, 'mode': mode, **result,
                'vmax_mps': float(node_params('servo', layers['servo']).get('v_max', 0.381)),
                'bag': str(run_dir)}
    finally:
        codes = {}
        for name in ('record', 'servo', 'parameter', 'sim'):
            if name in procs:
                codes[name] = procs[name].stop()
        bad = {n: c for n, c in codes.items() if c != 0}
        if bad:
            details = '\n'.join(f'  {n} exited {c}; its last lines:\n{procs[n].tail()}'
                                for n, c in bad.items())
            raise BringupError(f'{controller}: not every process exited 0:\n{details}')
        say(f'  {controller}: all processes exited 0, bag closed: {run_dir}')


def _wait_for_line(proc: Process, text: str, timeout: float, others=None):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if text in proc.log_path.read_text(errors='replace'):
            return
        if not proc.alive():
            break
        if others:
            _check_alive(others)
        time.sleep(0.05)
    raise BringupError(f'{proc.name} did not say {text!r} within {timeout:g} s; its last '
                       f'lines:\n{proc.tail()}')


def _check_alive(procs: dict):
    for name, p in procs.items():
        if not p.alive():
            raise BringupError(f'{name} died (exit code {p.popen.returncode}); its last '
                               f'lines:\n{p.tail()}')


def _drive(exp: dict, procs: dict, env: dict, controller: str, say) -> dict:
    """Send the goals through an in-process GoalClient; return the outcome."""
    import numpy as np
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from puma_osc.nodes.goal import GoalClient, parse_waypoint

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(env['ROS_DOMAIN_ID']))
    client = GoalClient('bringup', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(client)
    try:
        deadline = time.monotonic() + 60.0
        servo_log = procs['servo'].log_path

        def ready():
            if client.pub.get_subscription_count() == 0:
                return False
            if 'lockstep: waiting for the first goal' in servo_log.read_text(errors='replace'):
                return True
            return client.state is not None and int(client.state['status'][0]) == 0

        while not ready():
            _check_alive(procs)
            if time.monotonic() > deadline:
                raise BringupError('the servo did not start tracking within 60 s')
            executor.spin_once(timeout_sec=0.05)
        say(f'  {controller}: graph ready, servo holding the start pose')
        timeout = float(exp.get('goal_timeout_s', 10.0))
        tolerance = float(exp.get('tolerance_m', 1e-3))
        arrived = []
        for i, entry in enumerate(exp['goals']):
            wp = parse_waypoint(entry)
            status = client.send(executor, client.make_goal(wp), timeout=15.0)
            _check_alive(procs)
            if status is None:
                raise BringupError('no answer from the servo on /osc/goal_status in 15 s')
            if not status['accepted']:
                raise BringupError(f'goal {i + 1} rejected: {status["reason"]}')
            seq = status['goal_seq']
            bar = Progress(f'{controller} goal {i + 1}/{len(exp["goals"])}')
            start = None
            t_end = time.monotonic() + timeout
            ok = False
            while time.monotonic() < t_end:
                _check_alive(procs)
                executor.spin_once(timeout_sec=0.02)
                s = client.state
                if s is None or int(s['goal_seq'][0]) != seq:
                    continue
                err, _, speed = client.errors()
                start = err if start is None else start
                bar.update(1.0 - err / max(start, 1e-9), f'{err * 1e3:8.2f} mm to go, '
                           f'{speed:.3f} m/s')
                if err <= tolerance:
                    ok = True
                    break
            err = client.errors()[0] if client.state is not None else float('nan')
            bar.done(f'{"arrived" if ok else "did NOT arrive"} (position error '
                     f'{err * 1e3:.3f} mm)')
            arrived.append(ok)
        # record the settling: settle_s of sim time (state stamps) after the last goal
        settle = float(exp.get('settle_s', 1.0))
        t0 = int(client.state['stamp_ns'])
        t_end = time.monotonic() + settle * 20 + 10
        while int(client.state['stamp_ns']) - t0 < settle * 1e9:
            _check_alive(procs)
            if time.monotonic() > t_end:
                break
            executor.spin_once(timeout_sec=0.02)
        final = float(np.linalg.norm(client.state['x_tilde'][:2 if client.state['x'].size == 3
                                                              else 3]))
        return {'arrived': all(arrived), 'final_error_m_at_stop': final}
    finally:
        client.destroy_node()
        rclpy.try_shutdown(context=ctx)


def main(args=None) -> int:
    ap = argparse.ArgumentParser(prog='bringup', description=__doc__.split('\n')[0])
    ap.add_argument('--experiment', default='paper', help='name in config/experiments or a file')
    ap.add_argument('--scenario', help='name in config/scenarios or a file (optional)')
    ap.add_argument('--mode', choices=('realtime', 'lockstep'), default='realtime')
    ap.add_argument('--controllers', nargs='+', help="override the experiment's controllers")
    ap.add_argument('--out', default='results/paper', help='output directory')
    ap.add_argument('--domain-id', type=int, help='ROS_DOMAIN_ID (default: random in 1..100)')
    ap.add_argument('--open-discovery', action='store_true',
                    help="keep the environment's discovery settings (for several machines)")
    ap.add_argument('--no-analyze', action='store_true', help='skip the analysis')
    ns = ap.parse_args(args)
    try:
        exp_path = resolve('experiment', ns.experiment)
        exp = _load_yaml(exp_path)
        scenario = _load_yaml(resolve('scenario', ns.scenario)) if ns.scenario else {}
        controllers = ns.controllers or exp.get('controllers') or ['sliding']
        if not exp.get('goals'):
            raise BringupError(f'{exp_path}: expected a non-empty list goals')
    except (BringupError, OSError, yaml.YAMLError) as e:
        print(f'bringup: error: {e}', file=sys.stderr)
        return EXIT_BAD_INPUT
    out = Path(ns.out)
    out.mkdir(parents=True, exist_ok=True)
    env = _ros_env(ns)
    print(f'bringup: {exp_path.stem}{" / " + ns.scenario if ns.scenario else ""}, {ns.mode}, '
          f'controllers {controllers}, ROS_DOMAIN_ID={env["ROS_DOMAIN_ID"]}'
          f'{"" if ns.open_discovery else ", discovery on localhost"}, output {out}')
    runs = []
    try:
        for controller in controllers:
            t = time.monotonic()
            runs.append(run_one(exp, scenario, controller, ns.mode, out, env))
            with open(Path(runs[-1]['bag']).parent / f'{controller}.run.json', 'w') as f:
                json.dump(runs[-1], f, indent=1)
            print(f'  {controller}: done in {time.monotonic() - t:.1f} s')
    except BringupError as e:
        print(f'bringup: FAILED: {e}', file=sys.stderr)
        return EXIT_FAILED
    with open(out / 'runs.json', 'w') as f:
        json.dump({'experiment': exp_path.stem, 'scenario': ns.scenario, 'mode': ns.mode,
                   'runs': runs}, f, indent=1)
    if ns.no_analyze:
        return EXIT_OK if all(r['arrived'] for r in runs) else EXIT_FAILED
    print('bringup: analysing the bags')
    from puma_osc.tools import analyze
    window = ['--window', str(float(exp['analysis_window_s']))] \
        if exp.get('analysis_window_s') else []
    code = analyze.main([*(r['bag'] for r in runs), '--out', str(out),
                         '--csv', str(out / 'signals.csv'), *window])
    return code if code else (EXIT_OK if all(r['arrived'] for r in runs) else EXIT_FAILED)


if __name__ == '__main__':
    sys.exit(main())
