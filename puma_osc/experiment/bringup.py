"""``bringup``: run an experiment end to end (what ``ros2 launch`` would do), and record all of it.

    bringup --experiment paper [--mode realtime|lockstep] [--out DIR] [--check]
            [--controllers sliding pd] [--scenario FILE] [--domain-id N] [--open-discovery]
            [--prefix NODE=COMMAND ...] [--accept-recorded-gaps]

The output goes to a new folder ``runs/<experiment>-<mode>-<date>-<time>/`` that git ignores,
unless --out names one (the make targets name the committed ``results/...`` folders, and say
that they rewrite them). After the analysis it prints PASS or MISS per fidelity target of the
paper experiment and a warning when the machine disturbed a real-time run
(``puma_osc.analysis.fidelity``); the exit code is 0 either way unless --check is given.

For each controller of the experiment it starts ``record``, ``parameter``, ``servo`` and
``sim`` as separate processes (the executables of this package's layout, ``puma_osc.ros.paths``)
with the YAMLs of config/ (merged with the experiment's and the scenario's overrides, written
to OUT/params/), sends the experiment's goals one after the other with a progress bar, keeps
recording ``settle_s`` of sim time after arrival, stops every process with SIGINT, checks that
each exited 0 and that the bag holds every message the run published. Then it runs the
analysis on the bags (metrics.json, CSV, figures).

Complete bags. The order is what makes them complete:

1. ``record``, ``parameter``, ``servo`` and ``sim`` start at once (their imports take seconds
   each); nothing is published yet: the parameter level and the servo answer joint states
   only, and the sim's start gate (``start_subscribers`` = GATE_SUBSCRIBERS: the recorder,
   parameter, servo and bringup's probe) holds its first joint state (and /sim/stats);
2. bringup waits until the recorder says it matched every publisher of the run (``record:
   matched <topic>, publishers: n``: parameter, servo, the sim, and its own goal publisher)
   and until each node's publishers say they matched their subscriptions (``publisher
   matched <topic>, subscriptions: n``, WRITER_MATCHES: the writer's side of discovery can
   complete later than the reader's), then subscribes a probe to /joint_states, the last
   subscription the gate waits for: the sim's first tick is sent when every writer and every
   reader of the run know each other in both directions, so the bag holds it;
3. the goals, only once the recorder and the servo have matched the goal publisher;
4. stop: sim, then servo and parameter together (every publisher of the run), bringup's goal
   publisher once its goals are acknowledged, and the recorder last, which writes what its
   readers still hold and closes the bag.

Each node logs at shutdown how many messages it published per topic (``published: {...}``);
bringup adds its own /osc/goal count, reads the bag's per-topic counts from the bag itself, and
fails (exit 1, ``status: failed``) when a topic's recorded count differs from its published one.

DDS stays on this machine: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, and ROS_DOMAIN_ID from
--domain-id, else the environment's, else a random one in 1..100 (printed). --open-discovery
keeps the environment's discovery settings. ``--prefix NODE=COMMAND`` puts COMMAND before a
node's command line (NODE one of record, sim, parameter, servo), as ros2 launch's
``prefix``: e.g. ``ip netns exec daproc`` runs it on another (emulated) host
(``puma_osc.studies.two_hosts.run``). ``--accept-recorded-gaps``: a bag short of what was published
is accepted (status ok, ``messages_complete`` false, the ``gaps`` in the run record) when the
recorder's own gaps (``record``: sequence numbers it never got) account for every missing
message; for runs that cut a link on purpose. A node that dies is reported with its last log
lines and the rest are stopped; the exit code is then non-zero.

Experiment files (config/experiments/NAME.yaml) hold: description, coords, controllers, goals
(the waypoints of ``goal --sequence``, each with an optional tolerance [m] and timeout [s]),
tolerance_m, goal_timeout_s (a goal's time limit [s] on the servo's stamps: sim time in
lockstep), settle_s, analysis_window_s, optional per-node parameter
overrides under sim, parameter, servo, and per-controller servo overrides under
servo_by_controller. Scenario files (config/scenarios/NAME.yaml) hold per-node
overrides (and, optionally, per-controller servo overrides under servo_by_controller) that are
applied on top.

An action between goals: a goal may carry ``before: {NODE: {name: value, ...}, ...}`` (NODE
one of sim, parameter, servo), parameters that bringup sets on that node, all of a node's at
once (``set_parameters_atomically`` through an rclpy parameter client), after the previous
goal ended and before it sends this one; e.g. the pick-up experiment
(config/experiments/payload.yaml) attaches a payload at the bottom::

    - before: {sim: {payload_attached_com: [0, 0, 0], payload_attached_mass: 2.0}}
      xyz: [0.6709662599, -0.15005, 0.8790197058]
      pitch: 1.5707963267948966

A value is given the type the node declared (an integer where it declared a double); a node
that has no such parameter, refuses a value or does not answer within BEFORE_TIMEOUT_S fails
the run. A ``before`` that is not a mapping of known nodes to non-empty mappings is bad input
(exit 2, before anything starts). The run record's ``before_applied_ns`` has, per goal with a
``before``, the stamp of the servo's last record when the node had applied it (in lockstep the
servo holds the previous goal while bringup sets it, so that stamp varies between runs by a
few ticks).

Obstacles: an experiment's optional ``obstacles`` (the entries of
``puma_osc.core.obstacle_set.markers_from_config``) are published by bringup on /osc/obstacles
(one MarkerArray with every obstacle) once the servo, the sim and the recorder have matched its
publisher, and acknowledged before the first goal. An obstacle with a ``velocity`` moves from
the goal's first tick: bringup publishes the whole set every 1 / ``obstacle_rate_hz`` (default
50 Hz) of sim time, each message stamped with the time it is for and sent OBSTACLE_LEAD_S
ahead (the sim and the servo apply a marker at its stamp).

Run records (JSON). ``OUT/bags/<controller>.run.json``, one per run (``analyze`` reads it):

    {"controller": "sliding", "mode": "lockstep", "status": "ok" | "failed",
     "error": null | "what went wrong", "arrived": true, "final_error_m_at_stop": 4e-15,
     "vmax_mps": 0.381, "bag": "OUT/bags/sliding", "domain_id": 42,
     "executables": {"sim": [argv...], ...},
     "messages": {"/joint_states": {"published": 601, "recorded": 601}, ...},
     "messages_complete": true, "goal_round_trip_ms": [6.1]}

``goal_round_trip_ms``: per goal, from bringup's first publication to the servo's answer
(wall clock). ``recorded_until_ns``: the stamp up to which the bag holds the run for sure
(settle_s after the last goal's arrival tick or time limit; the recording goes on a little
past it): an analysis that stops there gives the same numbers on every lockstep run.

``messages`` has every topic a node or bringup published, with ``recorded`` read from the bag
(``published`` is null for a topic that only the bag has). ``OUT/runs.json``:

    {"experiment": "paper", "scenario": null, "mode": "lockstep", "status": "ok" | "failed",
     "error": null | "...", "domain_id": 42, "runs": [<run record>, ...],
     "analysis_exit_code": 0 | 1 | null}

Exit codes: 0 every run ok and arrived, 1 a run failed (a node died, a goal was rejected or did
not arrive, the bag misses messages, the analysis failed), 2 bad input (no such experiment),
143 sent SIGTERM (its nodes stopped first, in the order of a normal stop; no run record).
"""

import argparse
import json
import os
from pathlib import Path
import shutil
import signal
import sys
import threading
import time

import yaml

from puma_osc.core.parameter_level import REALTIME_READER_NODE
from puma_osc.experiment.process import Process
from puma_osc.ros import domains
from puma_osc.ros.node import ContextNode, last_counts, matched_lines, parse_published_lines
from puma_osc.ros.paths import (
    DDS_PROFILE_VARIABLES,
    ExecutableNotFound,
    config_path,
    executable,
    with_dds_profile,
)

NODES = ('sim', 'parameter', 'servo')
EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
EXIT_TERMINATED = 128 + signal.SIGTERM
"""bringup was sent SIGTERM: it stopped its nodes (as on Ctrl-C) and exits with this."""


_RUNNING = []
"""The node processes ({name: Process}) of the run under way (``run_one``), for SIGTERM."""


def _on_sigterm(signum, frame):
    """Stop the nodes of the run under way as ``_stop_all`` does, then exit. Nothing is raised:
    the signal may land inside rclpy's native code, where an exception aborts the process."""
    for procs in list(_RUNNING):
        _stop_all(procs, None)
    print('bringup: terminated (SIGTERM); its nodes were stopped', file=sys.stderr, flush=True)
    sys.stdout.flush()
    os._exit(EXIT_TERMINATED)
MATCH_TIMEOUT_S = 60.0  # [s] wall, longest wait for the recorder to match a publisher
START_TIMEOUT_S = 60.0  # [s] wall, longest wait for the graph to come up
ACK_TIMEOUT_S = 5.0  # [s] wall, longest wait for the goals to be acknowledged at the stop
WALL_PER_SIM = 20.0  # [s wall / s of stamps] bound of a goal or the settling on a stalled graph
# topic -> who publishes it in a run (the recorder must have matched each before the motion)
PUBLISHERS = {
    '/osc/dynamics': 'parameter',
    '/osc/estimate': 'parameter',
    '/joint_torques': 'servo',
    '/osc/state': 'servo',
    '/osc/goal_status': 'servo',
    '/osc/goal': 'bringup',
    '/joint_states': 'sim',
    '/robot_description': 'sim',
    '/clock': 'sim',  # lockstep only
    '/sim/stats': 'sim',
    '/osc/obstacles': 'bringup',
    '/sim/clearance': 'sim',  # while there is an obstacle
}
MATCHED_PREFIX = 'record: matched '
GATE_SUBSCRIBERS = 4
"""/joint_states subscriptions the sim's start gate waits for: the recorder, the parameter
level, the servo and bringup's probe (bringup runs in a domain of its own)."""
OBSTACLE_RATE_HZ = 50.0  # [Hz] default rate at which a moving obstacle's pose is published
OBSTACLE_LEAD_S = 0.1  # [s] of sim time a moving obstacle's pose is sent ahead of its stamp
BEFORE_TIMEOUT_S = 10.0  # [s] wall, longest wait for a node to apply a goal's ``before``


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


class _Quiet:
    """A stream for the progress of a caller that passed its own ``say``."""

    def isatty(self) -> bool:
        return False

    def write(self, _text: str):
        pass

    def flush(self):
        pass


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


def ros_env(domain_id=None, open_discovery: bool = False, environ=None) -> dict:
    """The nodes' environment: loopback discovery (unless ``open_discovery``), a domain id:
    ``domain_id`` if given, else the environment's ROS_DOMAIN_ID, else a random one in 1..100,
    and config/fastdds.xml's writer heartbeat (unless a Fast DDS profile is named already)."""
    env = with_dds_profile(dict(os.environ if environ is None else environ))
    env['PYTHONUNBUFFERED'] = '1'
    if not open_discovery:
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        env.pop('ROS_STATIC_PEERS', None)
    if domain_id is None and env.get('ROS_DOMAIN_ID', '').strip():
        domain_id = env['ROS_DOMAIN_ID']
    env['ROS_DOMAIN_ID'] = str(domains.domain_id(domain_id))
    return env


def analysis_window_args(exp: dict) -> list:
    """``analyze``'s arguments for the experiment's analysis_window_s (none without one)."""
    window = exp.get('analysis_window_s')
    return ['--window', str(float(window))] if window else []


def matched_publishers(record_log: str) -> dict:
    """``{topic: publishers}`` from the recorder's last ``record: matched`` line per topic."""
    return last_counts(record_log, MATCHED_PREFIX, 'publishers')


def compare_counts(published: dict, recorded: dict) -> tuple:
    """``({topic: {'published': p, 'recorded': r}}, [shortfall lines])`` over every topic that
    was published or recorded; a shortfall is a topic whose two counts differ (``published``
    None: only the bag has the topic, which is not a shortfall)."""
    table, short = {}, []
    for topic in sorted(set(published) | set(recorded)):
        p, r = published.get(topic), int(recorded.get(topic, 0))
        table[topic] = {'published': p, 'recorded': r}
        if p is not None and p != r:
            short.append(f'{topic}: published {p}, recorded {r}')
    return table, short


def _wait(predicate, timeout: float, what: str, procs: dict, spin=None):
    """Poll ``predicate`` (spinning ``spin`` between polls) until true; raise on time-out or when
    a process died."""
    deadline = time.monotonic() + timeout
    while not predicate():
        _check_alive(procs)
        if time.monotonic() > deadline:
            raise BringupError(f'{what} within {timeout:g} s')
        if spin is not None:
            spin(0.02)
        else:
            time.sleep(0.05)


def _check_alive(procs: dict):
    for name, p in procs.items():
        if not p.alive():
            raise BringupError(f'{name} died (exit code {p.popen.returncode}); its last '
                               f'lines:\n{p.tail()}')


def _wait_for_line(proc: Process, text: str, timeout: float, others=None):
    try:
        _wait(lambda: text in proc.log() or not proc.alive(), timeout,
              f'{proc.name} did not say {text!r}', others or {})
    except BringupError as err:
        raise BringupError(f'{err}; its last lines:\n{proc.tail()}') from None
    if not proc.alive():
        raise BringupError(f'{proc.name} died (exit code {proc.popen.returncode}) before '
                           f'saying {text!r}; its last lines:\n{proc.tail()}')


def _wait_recorder_matched(procs: dict, topics, spin=None):
    def done():
        have = matched_publishers(procs['record'].log())
        return all(have.get(t, 0) >= 1 for t in topics)
    try:
        _wait(done, MATCH_TIMEOUT_S, f'the recorder did not match the publishers of '
              f'{list(topics)}', procs, spin)
    except BringupError as err:
        raise BringupError(f'{err}; its last lines:\n{procs["record"].tail()}') from None


WRITER_MATCHES = {
    ('servo', '/joint_torques'): 2,  # the sim, the recorder
    ('servo', '/osc/state'): 2,  # the recorder, bringup
    ('servo', '/osc/goal_status'): 2,  # the recorder, bringup
    ('parameter', '/osc/dynamics'): 2,  # the servo, the recorder
    ('parameter', '/osc/estimate'): 1,  # the recorder
    ('sim', '/sim/stats'): 1,  # the recorder
    ('sim', '/robot_description'): 1,  # the recorder
    ('sim', '/sim/clearance'): 1,  # the recorder
}
"""(node, topic) -> the subscriptions its publisher must have matched before the sim's first
joint state. The recorder matching a writer is one side of discovery; the writer sends to a
subscription only once it has matched it too, which can come later (seen: the servo's first
torques and states missing from a real-time bag when all four nodes started together)."""
LOCKSTEP_WRITER_MATCHES = {('sim', '/clock'): 2}  # the recorder's reader and its time source


def _wait_writers_matched(procs: dict, mode: str, spin=None):
    want = {**WRITER_MATCHES, **(LOCKSTEP_WRITER_MATCHES if mode == 'lockstep' else {})}

    def missing():
        have = {n: matched_lines(procs[n].log()) for n in {n for n, _ in want}}
        return {f'{n} {t}': f'{have[n].get(t, 0)} of {k}' for (n, t), k in want.items()
                if have[n].get(t, 0) < k}
    try:
        _wait(lambda: not missing(), MATCH_TIMEOUT_S,
              "the nodes' publishers did not match their subscriptions", procs, spin)
    except BringupError as err:
        raise BringupError(f'{err}: matched {missing()}') from None


class _Client:
    """bringup's own node: the goal client, and the probe that opens the sim's start gate."""

    def __init__(self, env: dict):
        from rclpy.experimental import EventsExecutor

        from puma_osc.nodes.goal import GoalClient
        for var in DDS_PROFILE_VARIABLES:  # this process's participant: the nodes' profile
            if env.get(var):
                os.environ.setdefault(var, env[var])
        # EventsExecutor: a third of SingleThreadedExecutor's CPU per message (~100 against
        # ~300 us here), and this node takes every /osc/state of the run
        self._own = ContextNode(int(env['ROS_DOMAIN_ID']), 'bringup', GoalClient,
                                EventsExecutor)
        self.context, self.node, self.executor = (self._own.context, self._own.node,
                                                  self._own.executor)
        self.probe = None
        self.probe_messages = 0
        from visualization_msgs.msg import MarkerArray

        from puma_osc.ros import qos
        from puma_osc.ros.node import counted_publisher
        self.obstacle_pub = counted_publisher(self.node, MarkerArray, '/osc/obstacles',
                                              qos.OBSTACLES)
        self.obstacle_count = None

    def publish_obstacles(self, markers):
        """Publish MarkerData ``markers`` as one MarkerArray on /osc/obstacles."""
        from puma_osc.ros.markers import marker_array
        self.obstacle_pub.publish(marker_array(markers))

    def obstacles_matched(self) -> bool:
        """The obstacle publisher has matched the sim's, the servo's and the recorder's
        subscriptions (and any other the graph shows)."""
        known = len(self.node.get_subscriptions_info_by_topic('/osc/obstacles'))
        return known >= 3 and self.obstacle_pub.get_subscription_count() >= known

    def spin(self, seconds: float):
        self.executor.spin_once(timeout_sec=seconds)

    def subscriber_nodes(self, topic: str) -> list:
        """Names of the nodes this process's graph shows subscribing ``topic``."""
        return sorted(i.node_name for i in self.node.get_subscriptions_info_by_topic(topic))

    def open_probe(self):
        from sensor_msgs.msg import JointState

        from puma_osc.ros import qos

        def count(_msg):
            self.probe_messages += 1
        self.probe = self.node.create_subscription(JointState, '/joint_states', count,
                                                   qos.JOINT_STATES)

    def close_probe(self):
        if self.probe is not None:
            self.node.destroy_subscription(self.probe)
            self.probe = None

    def goals_matched(self) -> bool:
        """The goal publisher has matched every subscription of /osc/goal the graph shows."""
        known = len(self.node.get_subscriptions_info_by_topic('/osc/goal'))
        return known >= 2 and self.node.pub.get_subscription_count() >= known

    def close(self) -> int:
        """Wait for the goals to be acknowledged, destroy the node; the /osc/goal count."""
        from rclpy.duration import Duration
        self.close_probe()
        self.node.pub.publisher.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S))
        self.obstacle_pub.publisher.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S))
        self.obstacle_count = self.obstacle_pub.count
        count = self.node.pub.count
        self._own.close()
        return count


def parameter_layers(exp: dict, scenario: dict, controller: str, mode: str) -> dict:
    """{node: [parameter overrides, later ones win]} of one run: the experiment's, the
    scenario's (its servo_by_controller for this controller), the mode's."""
    common = {'clock_mode': mode}
    # lockstep: the servo answers no tick before the first goal, so the motion starts at
    # t = 0 whatever wall time the goal arrives at: the same metrics and CSV on every run.
    start = {'lockstep_start_on_goal': mode == 'lockstep'}
    servo_extra = (scenario.get('servo_by_controller') or {}).get(controller, {})
    exp_extra = (exp.get('servo_by_controller') or {}).get(controller, {})
    layers = {
        'sim': [exp.get('sim'), scenario.get('sim'), {'clock_mode': mode}],
        'parameter': [{'coords': exp.get('coords', 'planar')}, exp.get('parameter'),
                      scenario.get('parameter'), common],
        'servo': [{'coords': exp.get('coords', 'planar')}, exp.get('servo'), exp_extra,
                  scenario.get('servo'), servo_extra, common, start, {'controller': controller}],
    }
    param_rate = node_params('parameter', layers['parameter']).get('rate_hz', 50.0)
    layers['servo'].append({'parameter_rate_hz': float(param_rate)})
    if mode == 'lockstep':
        # the lockstep control period follows the servo's rate (one tick per servo period);
        # the parameter level keeps its own
        servo_rate = float(node_params('servo', layers['servo']).get('rate_hz', 100.0))
        layers['sim'].append({'control_period_s': 1.0 / servo_rate})
    return layers


def _open_the_gate(procs: dict, client, mode: str):
    """Wait until the recorder matched every publisher of the run, the graph shows every
    /joint_states reader and every writer matched its readers; then the probe subscribes, the
    last subscription the sim's start gate waits for, and the first joint state comes."""
    _wait_for_line(procs['record'], 'record: recording', START_TIMEOUT_S)
    sim_topics = ['/joint_states', '/robot_description', '/sim/stats', '/sim/clearance'] + (
        ['/clock'] if mode == 'lockstep' else [])
    _wait_recorder_matched(procs, [t for t, who in PUBLISHERS.items()
                                   if who in ('parameter', 'servo', 'bringup')]
                           + sim_topics, client.spin)
    readers = {'parameter' if mode == 'lockstep' else REALTIME_READER_NODE, 'servo',
               'record'}
    _wait(lambda: readers <= set(client.subscriber_nodes('/joint_states')),
          START_TIMEOUT_S, "bringup's graph did not show the /joint_states subscriptions "
          f'of {", ".join(sorted(readers))}', procs, client.spin)
    _wait_writers_matched(procs, mode, client.spin)
    client.open_probe()
    _wait(lambda: client.probe_messages > 0, START_TIMEOUT_S,
          f"the sim's start gate did not open (start_subscribers {GATE_SUBSCRIBERS})", procs,
          client.spin)
    client.close_probe()


def _stop_all(procs: dict, client) -> tuple:
    """Stop every publisher of the run first: the sim (the loop stops), then the servo and the
    parameter level together; bringup's client; the recorder last. Returns ({node: exit
    code}, the goals the client published)."""
    codes, goal_count = {}, None
    if 'sim' in procs:
        codes['sim'] = procs['sim'].stop()
    for name in ('servo', 'parameter'):
        if name in procs:
            procs[name].interrupt()
    for name in ('servo', 'parameter'):
        if name in procs:
            codes[name] = procs[name].stop()
    if client is not None:
        goal_count = client.close()
    if 'record' in procs:
        codes['record'] = procs['record'].stop()
    return codes, goal_count


def run_one(exp: dict, scenario: dict, controller: str, mode: str, out: Path, env: dict,
            say=print, prefixes=None, on_progress=None, accept_recorded_gaps=False) -> dict:
    """One run of one controller; returns its run record (module docstring), also written to
    OUT/bags/<controller>.run.json. Never raises BringupError: a failure is in the record.

    ``prefixes``: {node: [argv prefix]} (``--prefix``); ``on_progress(fraction, state)`` is
    called while a goal is under way (fraction of its distance done, the servo's last
    /osc/state record); ``accept_recorded_gaps`` as ``--accept-recorded-gaps``."""
    prefixes = prefixes or {}
    run_dir = out / 'bags' / controller
    if run_dir.exists():
        shutil.rmtree(run_dir)
    params_dir = out / 'params' / controller
    logs = out / 'logs' / controller
    params_dir.mkdir(parents=True, exist_ok=True)
    logs.mkdir(parents=True, exist_ok=True)
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    layers = parameter_layers(exp, scenario, controller, mode)
    record = {'controller': controller, 'mode': mode, 'status': 'failed', 'error': None,
              'arrived': False, 'final_error_m_at_stop': None, 'recorded_until_ns': None,
              'vmax_mps': float(node_params('servo', layers['servo']).get('v_max', 0.381)),
              'bag': str(run_dir), 'domain_id': int(env['ROS_DOMAIN_ID']), 'executables': {},
              'messages': {}, 'messages_complete': False}
    procs, errors, client, codes, goal_count = {}, [], None, {}, None
    _RUNNING.append(procs)

    def start_node(node: str, extra=None):
        params = node_params(node, layers[node] + [extra or {}])
        path = params_dir / f'{node}.yaml'
        with open(path, 'w') as f:
            yaml.safe_dump({node: {'ros__parameters': params}}, f, sort_keys=False)
        argv = [*prefixes.get(node, []), *executable(node), '--ros-args', '--params-file',
                str(path)]
        record['executables'][node] = argv
        procs[node] = Process(node, argv, env, logs)

    try:
        rec = [*prefixes.get('record', []), *executable('record'), '-o', str(run_dir)]
        if mode == 'lockstep':
            rec.append('--use-sim-time')
        record['executables']['record'] = rec
        # All four start at once (their imports take seconds; in parallel they cost the
        # slowest one's): nothing is published before the sim's first joint state, and the
        # sim's start gate holds that until the recorder, parameter, servo and bringup's
        # probe (GATE_SUBSCRIBERS) subscribe /joint_states; the probe comes last, once the
        # recorder has matched every publisher of the run.
        procs['record'] = Process('record', rec, env, logs)
        start_node('parameter')
        start_node('servo')
        start_node('sim', {'start_subscribers': GATE_SUBSCRIBERS})
        client = _Client(env)
        _open_the_gate(procs, client, mode)
        say(f'  {controller}: sim, parameter, servo, record started ({mode})')
        record.update(_drive(exp, procs, client, controller, say, mode, on_progress))
    except (BringupError, ExecutableNotFound, OSError) as err:
        errors.append(str(err))
    finally:
        codes, goal_count = _stop_all(procs, client)
        _RUNNING.remove(procs)
    bad = {n: c for n, c in codes.items() if c != 0}
    if bad:
        errors.append('not every process exited 0:\n' + '\n'.join(
            f'  {n} exited {c}; its last lines:\n{procs[n].tail()}' for n, c in bad.items()))
    if (run_dir / 'metadata.yaml').exists() and not bad and 'sim' in procs:
        _count_messages(record, procs, goal_count, errors, accept_recorded_gaps,
                        client.obstacle_count if client is not None else None)
    elif not errors:
        errors.append(f'no closed bag in {run_dir}')
    record['status'] = 'failed' if errors else 'ok'
    record['error'] = '\n'.join(errors) if errors else None
    with open(run_dir.parent / f'{controller}.run.json', 'w') as f:
        json.dump(record, f, indent=1)
    if not errors:
        counts = ', '.join(f'{t} {c["recorded"]}' for t, c in record['messages'].items())
        say(f'  {controller}: all processes exited 0, bag closed: {run_dir}')
        say(f'  {controller}: the bag holds every message published: {counts}')
    return record


def _count_messages(record: dict, procs: dict, goal_count, errors: list,
                    accept_recorded_gaps: bool = False, obstacle_count=None):
    """Published (the nodes' ``published:`` lines, bringup's goals and obstacles) against
    recorded (the bag's index), into ``record``; a difference is an error (unless
    ``accept_recorded_gaps`` and the recorder's gaps account for it exactly)."""
    from puma_osc.ros import bag as rbag
    published = {}
    for name in NODES:
        counts = parse_published_lines(procs[name].log())
        if not counts:
            errors.append(f"{name}'s log has no 'published:' line: its counts are unknown")
        published.update(counts)
    if goal_count is not None:
        published['/osc/goal'] = goal_count
    if obstacle_count is not None:
        published['/osc/obstacles'] = obstacle_count
    try:
        recorded = rbag.topic_counts(record['bag'])
    except rbag.BagError as err:
        errors.append(str(err))
        return
    record['messages'], short = compare_counts(published, recorded)
    record['messages_complete'] = not short
    if short and accept_recorded_gaps:
        from puma_osc.core.gaps import explained_by_gaps
        try:
            gaps = json.loads(rbag.custom_data(record['bag']).get('gaps', '[]'))
        except (rbag.BagError, ValueError) as err:
            errors.append(f"the recorder's gaps cannot be read: {err}")
            return
        record['gaps'] = gaps
        explained, why = explained_by_gaps(published, recorded, gaps)
        if explained:
            return
        short = why
    if short:
        errors.append('the bag does not hold every message published: ' + '; '.join(short))


def _send_obstacles(exp: dict, procs: dict, client: _Client, mode: str, say):
    """Publish the experiment's obstacles before the goals (module docstring); returns the
    ObstacleMover of the moving ones (None: no obstacle)."""
    from rclpy.duration import Duration

    from puma_osc.core.errors import InvalidInputError
    from puma_osc.core.obstacle_set import ObstacleMover, markers_from_config
    try:
        entries = markers_from_config(exp.get('obstacles'))
        rate = float(exp.get('obstacle_rate_hz', OBSTACLE_RATE_HZ))
        if not rate > 0:
            raise InvalidInputError(f'obstacle_rate_hz: expected a rate > 0 [Hz], got {rate}')
    except (InvalidInputError, TypeError, ValueError) as err:
        raise BringupError(f'experiment: {err}') from None
    if not entries:
        return None
    _wait(client.obstacles_matched, START_TIMEOUT_S, 'the obstacle publisher did not match '
          'the sim, the servo and the recorder', procs, client.spin)
    mover = ObstacleMover(entries, int(round(1e9 / rate)), int(round(OBSTACLE_LEAD_S * 1e9)))
    mover.start(0)
    # lockstep: the motion starts at t = 0, so the first poses go out now, stamped ahead
    first = mover.due(0) if mode == 'lockstep' and mover.moving else [mover.message(0)]
    for markers in first:
        client.publish_obstacles(markers)
    if not client.obstacle_pub.publisher.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S)):
        raise BringupError('the obstacles were not acknowledged by the sim, the servo and the '
                           f'recorder within {ACK_TIMEOUT_S:g} s')
    say(f'  obstacles: {len(entries)} sent ({sum(v is not None for _, v in entries)} moving)')
    if mode != 'lockstep':
        mover.t0_ns = None  # realtime: the motion starts at the goal's first tick
    return mover


def _follow_goal(client: _Client, procs: dict, seq: int, limit: float, tolerance: float, bar,
                 move_obstacles, on_progress) -> tuple:
    """Follow goal ``seq`` on the servo's records until it arrives (the first tick within
    ``tolerance`` [m] and ORIENTATION_TOLERANCE) or its time limit ``limit`` [s] passes on the
    servo's stamps (sim time in lockstep, where a run goes several times faster than real
    time; the wall clock only bounds a stalled graph). Returns (arrived, the stamp it ended
    at: its arrival tick or its time limit; None if no record of it came)."""
    from puma_osc.nodes.goal import ORIENTATION_TOLERANCE
    node, executor = client.node, client.executor
    limit_ns, goal_t0, first = int(round(limit * 1e9)), None, None
    wall_end = time.monotonic() + limit * WALL_PER_SIM + 10.0
    while time.monotonic() < wall_end:
        _check_alive(procs)
        executor.spin_once(timeout_sec=0.02)
        move_obstacles()
        # every record since the last look: arrival is the first tick within tolerance,
        # whatever the rate of this loop (lockstep runs several ticks per look)
        last = ended = None
        for s in node.new_states():
            if int(s['goal_seq'][0]) != seq:
                continue
            goal_t0 = int(s['stamp_ns']) if goal_t0 is None else goal_t0
            if int(s['stamp_ns']) - goal_t0 > limit_ns:
                ended = False, goal_t0 + limit_ns
                break
            err, rot, speed = node.errors(s)
            first = err if first is None else first
            last = s, err, speed
            if err <= tolerance and rot <= ORIENTATION_TOLERANCE:
                ended = True, int(s['stamp_ns'])
                break
        if last is not None:
            s, err, speed = last
            bar.update(1.0 - err / max(first, 1e-9), f'{err * 1e3:8.2f} mm to go, '
                       f'{speed:.3f} m/s')
            if on_progress is not None:
                on_progress(1.0 - err / max(first, 1e-9), s)
        if ended is not None:
            return ended
    return False, None


def _settle(client: _Client, procs: dict, ended_ns, settle: float, move_obstacles) -> int:
    """Record the settling: ``settle`` [s] of sim time (state stamps) after the last goal
    ended (its arrival tick or its time limit: stamps, so that in lockstep the span every run
    records for sure, until the returned recorded_until_ns, is the same on every run)."""
    node, executor = client.node, client.executor
    t0 = ended_ns if ended_ns is not None else int(node.state['stamp_ns'])
    until_ns = t0 + int(round(settle * 1e9))
    t_end = time.monotonic() + settle * WALL_PER_SIM + 10
    while int(node.state['stamp_ns']) < until_ns:
        _check_alive(procs)
        if time.monotonic() > t_end:
            break
        executor.spin_once(timeout_sec=0.02)
        move_obstacles()
    return until_ns


def goal_actions(goals) -> list:
    """``[(waypoint entry, {node: {name: value}}), ...]``: each goal of an experiment with its
    optional ``before`` (module docstring) split off and checked; raises BringupError saying
    which goal is wrong and what is expected."""
    if not isinstance(goals, list) or not goals:
        raise BringupError(f'goals: expected a non-empty list, got {goals!r}')
    out = []
    for i, entry in enumerate(goals):
        if not isinstance(entry, dict):
            raise BringupError(f'goal {i + 1}: expected a mapping, got {entry!r}')
        entry = dict(entry)
        before = entry.pop('before', None) or {}
        if not isinstance(before, dict):
            raise BringupError(f'goal {i + 1}: before: expected a mapping {{node: {{name: '
                               f'value}}}}, got {before!r}')
        for node, params in before.items():
            if node not in NODES:
                raise BringupError(f'goal {i + 1}: before: unknown node {node!r} (expected '
                                   f'one of {list(NODES)})')
            if not isinstance(params, dict) or not params or \
                    not all(isinstance(k, str) and v is not None for k, v in params.items()):
                raise BringupError(f'goal {i + 1}: before: {node}: expected a non-empty '
                                   f'mapping of parameter names to values, got {params!r}')
        out.append((entry, before))
    return out


def typed_parameter(name: str, type_id: int, value):
    """An rclpy Parameter of ``value`` with the type the node declared (``type_id``, a
    rcl_interfaces ParameterType): an integer becomes a double where it declared a double."""
    from rclpy.parameter import Parameter
    kind = Parameter.Type(type_id)
    if kind == Parameter.Type.NOT_SET:
        raise BringupError(f'no parameter {name!r}')
    if kind == Parameter.Type.DOUBLE and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    elif kind == Parameter.Type.DOUBLE_ARRAY and isinstance(value, (list, tuple)):
        value = [float(v) if isinstance(v, int) and not isinstance(v, bool) else v
                 for v in value]
    try:
        return Parameter(name, kind, value)
    except (TypeError, ValueError) as err:
        raise BringupError(f'{name}: {value!r} is not a {kind.name.lower()}: {err}') from None


def _until_done(client: _Client, procs: dict, future, what: str):
    _wait(future.done, BEFORE_TIMEOUT_S, what, procs, client.spin)
    if future.exception() is not None:
        raise BringupError(f'{what}: {future.exception()}')
    return future.result()


def _apply_before(client: _Client, procs: dict, i: int, before: dict) -> 'int | None':
    """Set a goal's ``before`` parameters, each node's at once (module docstring); returns the
    stamp of the servo's last record then (None: no ``before``)."""
    from rcl_interfaces.srv import GetParameterTypes, SetParametersAtomically
    for node, params in before.items():
        what = f'goal {i + 1}: before: /{node}'
        types_cli = client.node.create_client(GetParameterTypes, f'/{node}/get_parameter_types')
        set_cli = client.node.create_client(SetParametersAtomically,
                                            f'/{node}/set_parameters_atomically')
        try:
            _wait(lambda a=types_cli, b=set_cli: a.service_is_ready() and b.service_is_ready(),
                  BEFORE_TIMEOUT_S, f"{what}'s parameter services did not come", procs,
                  client.spin)
            names = list(params)
            types = _until_done(client, procs, types_cli.call_async(
                GetParameterTypes.Request(names=names)),
                f'{what} did not tell its parameter types').types
            try:
                values = [typed_parameter(n, t, params[n]).to_parameter_msg()
                          for n, t in zip(names, types, strict=True)]
            except BringupError as err:
                raise BringupError(f'{what}: {err}') from None
            result = _until_done(client, procs, set_cli.call_async(
                SetParametersAtomically.Request(parameters=values)),
                f'{what} did not answer set_parameters_atomically').result
            if not result.successful:
                raise BringupError(f'{what} refused {params}: {result.reason}')
        finally:
            client.node.destroy_client(types_cli)
            client.node.destroy_client(set_cli)
    return None if client.node.state is None else int(client.node.state['stamp_ns'])


def _drive(exp: dict, procs: dict, client: _Client, controller: str, say,
           mode: str = 'realtime', on_progress=None) -> dict:
    """Send the obstacles and the goals through bringup's client; return the outcome."""
    import numpy as np

    from puma_osc.core.errors import InvalidInputError
    from puma_osc.nodes.goal import parse_waypoint

    node, executor = client.node, client.executor
    servo = procs['servo']

    def ready():
        if not client.goals_matched():
            return False
        if 'lockstep: waiting for the first goal' in servo.log():
            return True
        return node.state is not None and int(node.state['status'][0]) == 0

    _wait(ready, START_TIMEOUT_S, 'the servo did not start tracking (or the recorder and the '
          'servo did not match the goal publisher)', procs, client.spin)
    say(f'  {controller}: graph ready, servo holding the start pose')
    mover = _send_obstacles(exp, procs, client, mode, say)

    def move_obstacles():
        s = node.state
        if mover is None or not mover.moving or s is None:
            return
        if mover.t0_ns is None:
            if int(s['goal_seq'][0]) < 1:
                return
            mover.start(int(s['stamp_ns']))  # realtime: the goal's first tick seen
        for markers in mover.due(int(s['stamp_ns'])):
            client.publish_obstacles(markers)
    timeout = float(exp.get('goal_timeout_s', 10.0))
    tolerance = float(exp.get('tolerance_m', 1e-3))
    arrived, round_trips, applied = [], [], []
    for i, (entry, before) in enumerate(goal_actions(exp['goals'])):
        if before:
            applied.append(_apply_before(client, procs, i, before))
        try:
            wp = parse_waypoint(entry)
        except InvalidInputError as err:
            raise BringupError(f'goal {i + 1}: {err}') from None
        sent = time.monotonic()
        status = node.send(executor, node.make_goal(wp), timeout=15.0)
        round_trips.append(round((time.monotonic() - sent) * 1e3, 3))
        _check_alive(procs)
        if status is None:
            raise BringupError('no answer from the servo on /osc/goal_status in 15 s')
        if not status['accepted']:
            raise BringupError(f'goal {i + 1} rejected: {status["reason"]}')
        seq = status['goal_seq']
        bar = Progress(f'{controller} goal {i + 1}/{len(exp["goals"])}',
                       sys.stdout if say is print else _Quiet())
        ok, ended_ns = _follow_goal(client, procs, seq, wp.timeout or timeout,
                                    wp.tolerance or tolerance, bar, move_obstacles,
                                    on_progress)
        err = node.errors()[0] if node.state is not None else float('nan')
        bar.done(f'{"arrived" if ok else "did NOT arrive"} (position error '
                 f'{err * 1e3:.3f} mm)')
        arrived.append(ok)
    until_ns = _settle(client, procs, ended_ns, float(exp.get('settle_s', 1.0)), move_obstacles)
    m = node.state['x'].size
    final = float(np.linalg.norm(node.state['x_tilde'][:2 if m == 3 else 3]))
    return {'arrived': all(arrived), 'final_error_m_at_stop': final,
            'goal_round_trip_ms': round_trips, 'recorded_until_ns': until_ns,
            **({'before_applied_ns': applied} if applied else {})}


def parse_prefixes(items) -> dict:
    """``['sim=ip netns exec h', ...]`` -> ``{'sim': ['ip', 'netns', 'exec', 'h']}``; raises
    BringupError for an unknown node or an empty command."""
    import shlex
    out = {}
    for item in items or ():
        node, sep, command = item.partition('=')
        if not sep or node not in (*NODES, 'record') or not command.strip():
            raise BringupError(f'--prefix: expected NODE=COMMAND with NODE one of '
                               f'{[*NODES, "record"]}, got {item!r}')
        out[node] = shlex.split(command)
    return out


def default_out(experiment: str, mode: str, now=None) -> Path:
    """``runs/<experiment>-<mode>-<YYYYmmdd-HHMMSS>/`` (git ignores runs/), a new folder."""
    stamp = time.strftime('%Y%m%d-%H%M%S', time.localtime(now))
    out = Path('runs') / f'{experiment}-{mode}-{stamp}'
    k = 1
    while out.exists():
        k += 1
        out = Path('runs') / f'{experiment}-{mode}-{stamp}-{k}'
    return out


def main(args=None, on_progress=None) -> int:
    """The command line (module docstring); ``on_progress`` as in ``run_one``."""
    ap = argparse.ArgumentParser(
        prog='bringup', description=__doc__.split('\n')[0],
        epilog='Run records and exit codes: python -m pydoc puma_osc.experiment.bringup')
    ap.add_argument('--experiment', default='paper', help='name in config/experiments or a file')
    ap.add_argument('--scenario', help='name in config/scenarios or a file (optional)')
    ap.add_argument('--mode', choices=('realtime', 'lockstep'), default='realtime')
    ap.add_argument('--controllers', nargs='+', help="override the experiment's controllers")
    ap.add_argument('--out', help='output directory (default: a new runs/<experiment>-<mode>-'
                                  '<date>-<time>/, which git ignores)')
    ap.add_argument('--check', action='store_true',
                    help='exit 3 when a sliding run misses a fidelity target')
    ap.add_argument('--domain-id', type=int,
                    help="ROS_DOMAIN_ID (default: the environment's, else random in 1..100)")
    ap.add_argument('--open-discovery', action='store_true',
                    help="keep the environment's discovery settings (for several machines)")
    ap.add_argument('--no-analyze', action='store_true', help='skip the analysis')
    ap.add_argument('--prefix', action='append', metavar='NODE=COMMAND',
                    help="put COMMAND before a node's command line (as ros2 launch's prefix), "
                         "e.g. sim='ip netns exec daproc'; NODE: record, sim, parameter, servo")
    ap.add_argument('--accept-recorded-gaps', action='store_true',
                    help="accept a bag short of what was published when the recorder's gaps "
                         'account for every missing message (runs that cut a link)')
    ns = ap.parse_args(args)
    if threading.current_thread() is threading.main_thread():
        # the nodes run in sessions of their own (no terminal signal reaches them): a SIGTERM
        # (kill, a study stopped, a CI timeout) must stop them too, not leave them on the domain
        signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        exp_path = resolve('experiment', ns.experiment)
        exp = _load_yaml(exp_path)
        scenario = _load_yaml(resolve('scenario', ns.scenario)) if ns.scenario else {}
        controllers = ns.controllers or exp.get('controllers') or ['sliding']
        if not exp.get('goals'):
            raise BringupError(f'{exp_path}: expected a non-empty list goals')
        goal_actions(exp['goals'])
        prefixes = parse_prefixes(ns.prefix)
    except (BringupError, OSError, yaml.YAMLError) as e:
        print(f'bringup: error: {e}', file=sys.stderr)
        return EXIT_BAD_INPUT
    out = Path(ns.out) if ns.out else default_out(exp_path.stem, ns.mode)
    out.mkdir(parents=True, exist_ok=True)
    env = ros_env(ns.domain_id, ns.open_discovery)
    print(f'bringup: {exp_path.stem}{" / " + ns.scenario if ns.scenario else ""}, {ns.mode}, '
          f'controllers {controllers}, ROS_DOMAIN_ID={env["ROS_DOMAIN_ID"]}'
          f'{"" if ns.open_discovery else ", discovery on localhost"}, output {out}')
    summary = {'experiment': exp_path.stem, 'scenario': ns.scenario, 'mode': ns.mode,
               'status': 'ok', 'error': None, 'domain_id': int(env['ROS_DOMAIN_ID']),
               'runs': [], 'analysis_exit_code': None}

    def write_summary():
        with open(out / 'runs.json', 'w') as f:
            json.dump(summary, f, indent=1)

    for controller in controllers:
        t = time.monotonic()
        run = run_one(exp, scenario, controller, ns.mode, out, env, prefixes=prefixes,
                      on_progress=on_progress, accept_recorded_gaps=ns.accept_recorded_gaps)
        summary['runs'].append(run)
        if run['status'] != 'ok':
            summary['status'], summary['error'] = 'failed', f'{controller}: {run["error"]}'
            write_summary()
            print(f'bringup: FAILED: {controller}: {run["error"]}', file=sys.stderr)
            return EXIT_FAILED
        print(f'  {controller}: done in {time.monotonic() - t:.1f} s')
    write_summary()
    arrived = all(r['arrived'] for r in summary['runs'])
    if ns.no_analyze:
        return EXIT_OK if arrived else EXIT_FAILED
    print('bringup: analysing the bags')
    from puma_osc.analysis import analyze
    code = analyze.main([*(r['bag'] for r in summary['runs']), '--out', str(out),
                         '--csv', str(out / 'signals.csv'), *analysis_window_args(exp),
                         *(['--check'] if ns.check else [])])
    summary['analysis_exit_code'] = code
    if code == analyze.EXIT_MISSED:
        write_summary()
        return code  # --check: a fidelity target was missed (analyze said which)
    if code:
        summary['status'], summary['error'] = 'failed', f'analyze exited {code}'
    write_summary()
    return code if code else (EXIT_OK if arrived else EXIT_FAILED)


if __name__ == '__main__':
    sys.exit(main())
