"""``goal``: send straight-line targets to the servo from the command line.

    goal --xyz X Y Z [--pitch A | --rpy R P Y] [--no-wait] [--timeout S] [--tolerance M]
    goal --sequence FILE.yaml

Positions [m] of the tool frame in base_link; --pitch A [rad] is the planar tool angle (a
rotation about the base y axis); --rpy R P Y [rad] a full orientation (R = Rz(Y) Ry(P) Rx(R));
with neither the tool keeps its current orientation. By default it waits for arrival: the
position error within --tolerance, the orientation error within ORIENTATION_TOLERANCE, and the
tool settled there (speed at most --settle-speed); it prints progress (or what the servo holds
for) and the settled error (``puma_osc.core.arrival``).

A sequence file lists waypoints sent one after the other (each waits for arrival):

    tolerance: 0.001        # [m] for every waypoint, optional (default --tolerance)
    timeout: 10.0           # [s] per waypoint, optional (default --timeout)
    waypoints:
      - {xyz: [0.671, -0.150, 0.579], pitch: 1.5708}
      - {xyz: [0.671, -0.150, 0.879], tolerance: 0.0005, timeout: 5.0}   # its own

A tolerance or timeout must be a finite number > 0 (0 is refused, not replaced by a default).
A waypoint that the servo rejects, or that does not arrive in time, ends the sequence: the
waypoints after it are not sent, and the arm holds the last goal it accepted.

Discovery: --match-timeout bounds the whole wait for the servo (a subscription of /osc/goal,
and its /osc/state when the goal keeps the current orientation) and for every subscription of
/osc/goal to match; past it the tool says no servo was found (exit 3).

Delivery: before its first publication the tool waits (within --match-timeout) until its
publisher has matched every subscription of /osc/goal that the graph shows (the servo, and a
recorder such as ``record`` if one runs) and the graph has shown no new one for
GRAPH_SETTLE_S (discovery of the other processes' endpoints comes in over a few
milliseconds), and before it exits it waits until they all acknowledged its goals, so a
recorder that runs holds them. A subscription that matches only after a goal was sent (a
recorder whose endpoints the graph showed late) gets the last goal again, with the same stamp:
the servo answers a stamp it has seen once more and does not apply it twice. For the same
reason the last goal is repeated REPEATS times, REPEAT_PERIOD_S apart: the writer's side of a
match can complete before the reader's, and a volatile reader drops what came before it knew
the writer (seen here about once in four runs on a loaded machine).

Exit codes: 0 arrived (or accepted, with --no-wait), 1 timed out, 2 usage error or bad input
(the command line or the sequence file), 3 no servo found, no answer from it, or the servo lost
during the move (silent for --silence-timeout, or holding for longer than --hold-timeout of its
own time; its reason is printed), 4 rejected by the servo (the reason is printed).
"""

import argparse
from dataclasses import dataclass
import json
import math
import os
import sys
import time

from geometry_msgs.msg import PoseStamped
import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, String
import yaml

from puma_osc.control.goal_desk import NO_STATE_YET
from puma_osc.control.servo_loop import NO_DYNAMICS_YET
from puma_osc.core import arrival, goals
from puma_osc.core.checks import check_scalar
from puma_osc.core.errors import InvalidInputError
from puma_osc.core.opspace import euler_yxz_to_matrix
from puma_osc.core.stamps import ns_to_sec_nanosec, stamp_to_ns
from puma_osc.ros import qos
from puma_osc.ros.node import counted_publisher, take_waiting
from puma_osc.ros.osc_msgs import StateReader
from puma_osc.ros.paths import with_dds_profile

EXIT_ARRIVED, EXIT_TIMEOUT, EXIT_BAD_INPUT, EXIT_NO_SERVO, EXIT_REJECTED = 0, 1, 2, 3, 4
ORIENTATION_TOLERANCE = 0.01  # [rad] for arrival
DEFAULT_TOLERANCE_M = 1e-3  # [m]
DEFAULT_TIMEOUT_S = 10.0  # [s]
MATCH_TIMEOUT_S = 5.0  # [s] longest wait for the graph's /osc/goal subscriptions to match
GRAPH_SETTLE_S = 0.5  # [s] the graph must show no new /osc/goal subscription for this long
LATE_SUBSCRIBER_PERIOD_S = 0.05  # [s] how often a goal client looks for late subscriptions
REPEATS = 3  # the last goal is published this many more times after it was first sent
REPEAT_PERIOD_S = 0.3  # [s] between those repetitions
ACK_TIMEOUT_S = 5.0  # [s] longest wait at exit for them to acknowledge the goals
ANSWER_TIMEOUT_S = 5.0  # [s] longest wait for the servo's answer to a goal
PROGRESS_PERIOD_S = 0.25  # [s] between progress lines
STATE_KEPT = 2000  # /osc/state records the reader keeps between looks (2 s at 1 kHz)
NOT_YET = {NO_STATE_YET: 'the servo has no joint state yet',
           NO_DYNAMICS_YET: 'the servo has no dynamics yet'}
"""Answers of a servo that is up before the sim or the parameter node: sent again."""


@dataclass
class Waypoint:
    """A goal: position [m], and either a pitch [rad], an rpy triple [rad] or neither; its own
    arrival tolerance [m] and timeout [s], or None for the sequence's."""

    xyz: tuple
    pitch: object = None
    rpy: object = None
    tolerance: object = None
    timeout: object = None


def rpy_to_quaternion(r: float, p: float, y: float) -> tuple:
    """(x, y, z, w) of R = Rz(y) Ry(p) Rx(r) (the ROS convention)."""
    cr, sr, cp, sp, cy, sy = (math.cos(r / 2), math.sin(r / 2), math.cos(p / 2),
                              math.sin(p / 2), math.cos(y / 2), math.sin(y / 2))
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


def _finite(name, values, n, unit):
    what = f'a finite number [{unit}]' if n == 1 else f'{n} finite numbers [{unit}]'
    try:
        v = [float(x) for x in values]
    except (TypeError, ValueError):
        raise InvalidInputError(f'{name}: expected {what}, got {_shown(values, n)}') from None
    if len(v) != n or not all(math.isfinite(x) for x in v):
        raise InvalidInputError(f'{name}: expected {what}, got {_shown(values, n)}')
    return tuple(v)


def _shown(values, n):
    return repr(values[0]) if n == 1 and isinstance(values, list) and len(values) == 1 \
        else repr(values)


def positive(name: str, value, unit: str):
    """``value`` as a finite float > 0, or None when it is None; raises InvalidInputError."""
    if value is None:
        return None
    if isinstance(value, bool):
        raise InvalidInputError(f'{name}: expected a number > 0 [{unit}], got {value!r}')
    return check_scalar(name, value, unit, 0.0, error=InvalidInputError)


def parse_waypoint(entry: dict) -> Waypoint:
    """A waypoint from a dict with 'xyz', optionally 'pitch' or 'rpy', 'tolerance' [m] and
    'timeout' [s]."""
    if not isinstance(entry, dict) or 'xyz' not in entry:
        raise InvalidInputError(f'waypoint: expected a mapping with xyz, got {entry!r}')
    unknown = set(entry) - {'xyz', 'pitch', 'rpy', 'tolerance', 'timeout'}
    if unknown:
        raise InvalidInputError(f'waypoint: unknown keys {sorted(unknown)} (expected xyz, '
                                'pitch or rpy, tolerance, timeout)')
    if 'pitch' in entry and 'rpy' in entry:
        raise InvalidInputError('waypoint: give pitch or rpy, not both')
    return Waypoint(xyz=_finite('xyz', entry['xyz'], 3, 'm'),
                    pitch=None if 'pitch' not in entry else _finite('pitch', [entry['pitch']],
                                                                    1, 'rad')[0],
                    rpy=None if 'rpy' not in entry else _finite('rpy', entry['rpy'], 3, 'rad'),
                    tolerance=positive('waypoint tolerance', entry.get('tolerance'), 'm'),
                    timeout=positive('waypoint timeout', entry.get('timeout'), 's'))


def load_sequence(path: str) -> dict:
    """{'waypoints': [Waypoint], 'tolerance': float|None, 'timeout': float|None}."""
    with open(path) as f:
        doc = yaml.safe_load(f)
    if not isinstance(doc, dict) or not isinstance(doc.get('waypoints'), list) \
            or not doc['waypoints']:
        raise InvalidInputError(f'{path}: expected a mapping with a non-empty list waypoints')
    unknown = set(doc) - {'waypoints', 'tolerance', 'timeout'}
    if unknown:
        raise InvalidInputError(f'{path}: unknown keys {sorted(unknown)} (expected waypoints, '
                                'tolerance, timeout)')
    return {'waypoints': [parse_waypoint(w) for w in doc['waypoints']],
            'tolerance': positive(f'{path}: tolerance', doc.get('tolerance'), 'm'),
            'timeout': positive(f'{path}: timeout', doc.get('timeout'), 's')}


class GoalClient(Node):
    """Publishes goals, reads /osc/goal_status and /osc/state (also used by bringup)."""

    def __init__(self, name: str = 'goal', **kwargs):
        super().__init__(name, **kwargs)
        self.pub = counted_publisher(self, PoseStamped, '/osc/goal', qos.GOAL_WRITER)
        self.statuses = {}
        self._state = None
        self._pending = []  # the records taken but not yet handed out by new_states
        self._reader = StateReader()
        self.create_subscription(String, '/osc/goal_status', self._on_status, qos.GOAL_STATUS)
        # /osc/state comes at the servo's rate (up to 1 kHz, and faster than real time in
        # lockstep). A callback per record cost this process a quarter of a core at 1 kHz, so
        # the reader (STATE_KEPT samples) is on a node of its own that no executor spins, and
        # the records are taken when they are looked at: ``state`` (the newest) and
        # ``new_states`` (every one since the last call, for an arrival check that must not
        # miss a tick).
        self._state_node = Node(f'{name}_state', context=kwargs.get('context'),
                                start_parameter_services=False, enable_rosout=False)
        self._state_sub = self._state_node.create_subscription(
            Float64MultiArray, '/osc/state', lambda _raw: None,
            QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STATE_KEPT,
                       reliability=ReliabilityPolicy.RELIABLE), raw=True)
        self.last_goal = None  # the last goal published, and the matched count then
        self._matched_at_send = 0
        self._repeats_left = 0
        self._next_repeat = 0.0
        self.resent_to_late_subscribers = 0
        self.create_timer(LATE_SUBSCRIBER_PERIOD_S, self._resend_to_late_subscribers)

    def publish_goal(self, msg: PoseStamped):
        """Publish a goal and remember it for subscriptions that match later."""
        self.pub.publish(msg)
        if self.last_goal is not msg:
            self._repeats_left = REPEATS
        self.last_goal = msg
        self._next_repeat = time.monotonic() + REPEAT_PERIOD_S
        self._matched_at_send = self.pub.get_subscription_count()

    def _resend_to_late_subscribers(self):
        """A subscription matched after the last goal was sent: send that goal again (same
        stamp: the servo does not apply it twice), so that a late recorder holds it."""
        if self.last_goal is None:
            return
        matched = self.pub.get_subscription_count()
        if matched > self._matched_at_send:
            self.pub.publish(self.last_goal)
            self.resent_to_late_subscribers += 1
        elif self._repeats_left > 0 and time.monotonic() >= self._next_repeat:
            # A subscription the writer has matched may not have matched the writer yet (the
            # two sides of DDS discovery complete separately): a volatile reader then takes the
            # first sample for history and drops it. A few repetitions of the same stamp (the
            # servo applies a stamp once) reach it once both sides know each other.
            self.pub.publish(self.last_goal)
            self._repeats_left -= 1
            self._next_repeat = time.monotonic() + REPEAT_PERIOD_S
        self._matched_at_send = matched

    def _on_status(self, msg: String):
        try:
            s = json.loads(msg.data)
            self.statuses[int(s['stamp_ns'])] = s
        except (ValueError, KeyError, TypeError):
            pass

    def _pull(self):
        """Take and decode every record the reader holds (the newest becomes ``state``)."""
        for raw, _ in take_waiting(self._state_sub):
            try:
                self._state = self._reader.read(raw)
            except (InvalidInputError, ValueError, TypeError):
                continue
            self._pending.append(self._state)
        if len(self._pending) > STATE_KEPT:
            del self._pending[:-STATE_KEPT]

    def destroy_node(self):
        self._state_node.destroy_node()
        return super().destroy_node()

    @property
    def state(self):
        """The newest /osc/state record ({name: array}, 'stamp_ns'), or None."""
        self._pull()
        return self._state

    def tracking(self) -> bool:
        """The newest /osc/state says the servo tracks (or holds the pose: status 0)."""
        s = self.state
        return s is not None and int(s['status'][0]) == 0

    def new_states(self) -> list:
        """Every /osc/state record received since the last call, oldest first."""
        self._pull()
        out, self._pending = self._pending, []
        return out

    def goal_subscriptions(self) -> tuple:
        """(subscriptions of /osc/goal the graph shows, those this publisher matched)."""
        return (len(self.get_subscriptions_info_by_topic('/osc/goal')),
                self.pub.get_subscription_count())

    def all_matched(self) -> bool:
        """The publisher has matched every subscription of /osc/goal the graph shows (and at
        least one)."""
        known, matched = self.goal_subscriptions()
        return matched >= max(known, 1)

    def wait_all_matched(self, executor, timeout: float, settle: float = GRAPH_SETTLE_S) -> bool:
        """Spin until ``all_matched`` holds and the graph has shown no new /osc/goal
        subscription for ``settle`` [s]; False after ``timeout`` [s]."""
        deadline = time.monotonic() + timeout
        last_known, since = None, time.monotonic()
        while time.monotonic() < deadline:
            known, _ = self.goal_subscriptions()
            if known != last_known:
                last_known, since = known, time.monotonic()
            if self.all_matched() and time.monotonic() - since >= settle:
                return True
            executor.spin_once(timeout_sec=0.02)
        return False

    def wait_for_acks(self, timeout: float = ACK_TIMEOUT_S) -> bool:
        """Wait until every matched subscription acknowledged what was published."""
        from rclpy.duration import Duration
        return self.pub.publisher.wait_for_all_acked(Duration(seconds=timeout))

    def spin_until(self, executor, predicate, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            executor.spin_once(timeout_sec=0.02)
        return bool(predicate())

    def send(self, executor, msg: PoseStamped, timeout: float = 10.0,
             resend_period: float = 0.5):
        """Publish a goal until the servo's answer for its stamp arrives; the answer or None.

        Re-sending is safe: the servo identifies a goal by its stamp and applies it once.
        """
        stamp_ns = stamp_to_ns(msg.header.stamp)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.publish_goal(msg)
            if self.spin_until(executor, lambda: stamp_ns in self.statuses,
                               min(resend_period, max(0.0, deadline - time.monotonic()))):
                return self.statuses[stamp_ns]
        return self.statuses.get(stamp_ns)

    def make_goal(self, wp: Waypoint) -> PoseStamped:
        """PoseStamped of a waypoint; the current orientation when it gives none."""
        msg = PoseStamped()
        msg.header.frame_id = 'base_link'
        stamp_ns = time.time_ns()
        msg.header.stamp.sec, msg.header.stamp.nanosec = ns_to_sec_nanosec(stamp_ns)
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = wp.xyz
        if wp.pitch is not None:
            quat = goals.pitch_quaternion(wp.pitch)
        elif wp.rpy is not None:
            quat = rpy_to_quaternion(*wp.rpy)
        else:
            if self.state is None:
                raise InvalidInputError('goal: give --pitch or --rpy (no /osc/state yet to '
                                        'keep the current orientation)')
            x = self.state['x']
            if x.size == 3:
                quat = goals.pitch_quaternion(float(x[2]))
            else:
                quat = goals.matrix_to_quaternion(euler_yxz_to_matrix(x[3:]))
        o = msg.pose.orientation
        o.x, o.y, o.z, o.w = (float(v) for v in quat)
        return msg

    def errors(self, s=None):
        """(position error [m], orientation error [rad], speed [m/s]) of a record (default:
        the newest state)."""
        return arrival.record_errors(self.state if s is None else s)[:3]


@dataclass(frozen=True)
class WaitLimits:
    """How long ``send_and_wait`` waits [s], and what counts as settled [m/s]."""

    timeout_s: float = DEFAULT_TIMEOUT_S
    tolerance_m: float = DEFAULT_TOLERANCE_M
    settle_speed_mps: float = arrival.SETTLE_SPEED_MPS
    hold_limit_s: float = arrival.HOLD_LIMIT_S
    silence_limit_s: float = arrival.SILENCE_LIMIT_S


def _reason(text: str) -> str:
    """The servo's reason without the 'goal: ' its messages start with."""
    return text.removeprefix('goal: ')


def send_and_wait(client: GoalClient, executor, wp: Waypoint, wait: bool,
                  limits: WaitLimits = WaitLimits(), out=print) -> int:
    """Send one goal; wait for acceptance and, if ``wait``, arrival. Returns an exit code."""
    status = client.send(executor, client.make_goal(wp), timeout=ANSWER_TIMEOUT_S)
    if status is not None and not status['accepted'] and status['reason'] in NOT_YET:
        # the servo is up but its joint states or dynamics are not (the sim or the parameter
        # node starts later): wait until it tracks, then send the goal again, with a new stamp
        out(f'goal: {NOT_YET[status["reason"]]}; waiting for it')
        if client.spin_until(executor, client.tracking, limits.timeout_s):
            status = client.send(executor, client.make_goal(wp), timeout=ANSWER_TIMEOUT_S)
    if status is None:
        out(f'goal: no answer from the servo on /osc/goal_status within {ANSWER_TIMEOUT_S:g} s')
        return EXIT_NO_SERVO
    if not status['accepted']:
        out(f'goal rejected: {_reason(status["reason"])}')
        return EXIT_REJECTED
    seq = status['goal_seq']
    out(f'goal {seq} accepted: x = {np.round(status["goal"], 4).tolist()}')
    if not wait:
        return EXIT_ARRIVED
    watch = arrival.MoveWatch(seq, limits.tolerance_m, time.monotonic(),
                              orientation_tolerance_rad=ORIENTATION_TOLERANCE,
                              settle_speed_mps=limits.settle_speed_mps,
                              hold_limit_s=limits.hold_limit_s,
                              silence_limit_s=limits.silence_limit_s)
    deadline = time.monotonic() + limits.timeout_s
    last_print = 0.0
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)
        event = None
        for s in client.new_states():  # every tick since the last look
            event = watch.record(s, time.monotonic()) or event
            if event is not None and event.kind in ('arrived', 'lost'):
                break
        event = event or watch.silent(time.monotonic())
        if event is None:
            continue
        if event.kind == 'arrived':
            out(f'arrived: position error {event.position_error_m * 1e3:.3g} mm, orientation '
                f'error {math.degrees(event.orientation_error_rad):.3g} deg (settled: speed '
                f'{event.speed_mps * 1e3:.2g} mm/s)')
            return EXIT_ARRIVED
        if event.kind == 'lost':
            out(f'goal: servo lost during the move: {event.reason}')
            return EXIT_NO_SERVO
        if time.monotonic() - last_print > PROGRESS_PERIOD_S:
            last_print = time.monotonic()
            out(f'  holding: {event.reason}' if event.kind == 'holding' else
                f'  distance {event.position_error_m:.4f} m, speed {event.speed_mps:.3f} m/s')
    last = watch.last
    if last is not None and last.kind == 'progress':
        out(f'timed out after {limits.timeout_s:g} s: position error '
            f'{last.position_error_m * 1e3:.3g} mm, orientation error '
            f'{math.degrees(last.orientation_error_rad):.3g} deg, speed '
            f'{last.speed_mps:.3f} m/s')
    elif last is not None:
        out(f'timed out after {limits.timeout_s:g} s: holding ({last.reason})')
    else:
        out(f'timed out after {limits.timeout_s:g} s: no /osc/state of goal {seq}')
    return EXIT_TIMEOUT


def _parser():
    p = argparse.ArgumentParser(
        prog='goal', description=__doc__.split('\n')[0],
        epilog='Exit codes: 0 arrived (or accepted, with --no-wait), 1 timed out, 2 usage error '
               'or bad input, 3 no servo found or the servo lost during the move (silent, or '
               'holding too long: the reason is printed), 4 rejected by the servo (the reason is '
               'printed). A rejected or timed-out '
               'waypoint ends a --sequence (the rest is not sent; the arm holds the last goal it '
               'accepted). Sequence files: python -m pydoc puma_osc.nodes.goal')
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument('--xyz', nargs=3, metavar=('X', 'Y', 'Z'), help='position [m] in base_link')
    g.add_argument('--sequence', metavar='FILE.yaml', help='waypoints sent one after the other')
    o = p.add_mutually_exclusive_group()
    o.add_argument('--pitch', metavar='A', help='planar tool angle about base y [rad]')
    o.add_argument('--rpy', nargs=3, metavar=('R', 'P', 'Y'), help='orientation [rad]')
    p.add_argument('--no-wait', action='store_true', help='do not wait for arrival')
    p.add_argument('--timeout', type=float, default=DEFAULT_TIMEOUT_S,
                   help=f'[s] per goal, > 0 (default {DEFAULT_TIMEOUT_S:g})')
    p.add_argument('--tolerance', type=float, default=DEFAULT_TOLERANCE_M,
                   help=f'arrival: position error [m], > 0 (default {DEFAULT_TOLERANCE_M:g})')
    p.add_argument('--settle-speed', type=float, default=arrival.SETTLE_SPEED_MPS,
                   help='arrival: the tool speed [m/s] below which it counts as settled, > 0 '
                        f'(default {arrival.SETTLE_SPEED_MPS:g})')
    p.add_argument('--match-timeout', type=float, default=MATCH_TIMEOUT_S,
                   help='[s] longest wait for the servo to be found and for every subscription '
                        f'of /osc/goal to match before the first goal (default '
                        f'{MATCH_TIMEOUT_S:g}); past it: exit 3')
    p.add_argument('--hold-timeout', type=float, default=arrival.HOLD_LIMIT_S,
                   help='[s] of the time of the servo it may hold during a move before the tool '
                        f'gives up with exit 3 (default {arrival.HOLD_LIMIT_S:g})')
    p.add_argument('--silence-timeout', type=float, default=arrival.SILENCE_LIMIT_S,
                   help='[s] without /osc/state during a move before the servo counts as lost '
                        f'(exit 3; default {arrival.SILENCE_LIMIT_S:g})')
    return p


def main(args=None) -> int:
    ns = _parser().parse_args(args)
    try:
        tolerance = positive('--tolerance', ns.tolerance, 'm')
        timeout = positive('--timeout', ns.timeout, 's')
        for flag, value, unit in (('--match-timeout', ns.match_timeout, 's'),
                                  ('--settle-speed', ns.settle_speed, 'm/s'),
                                  ('--hold-timeout', ns.hold_timeout, 's'),
                                  ('--silence-timeout', ns.silence_timeout, 's')):
            positive(flag, value, unit)
        if ns.sequence:
            seq = load_sequence(ns.sequence)
            waypoints = seq['waypoints']
            tolerance = seq['tolerance'] if seq['tolerance'] is not None else tolerance
            timeout = seq['timeout'] if seq['timeout'] is not None else timeout
        else:
            entry = {'xyz': ns.xyz}
            if ns.pitch is not None:
                entry['pitch'] = ns.pitch
            if ns.rpy is not None:
                entry['rpy'] = ns.rpy
            waypoints = [parse_waypoint(entry)]
    except (InvalidInputError, OSError, yaml.YAMLError) as e:
        print(f'goal: error: {e}', file=sys.stderr)
        return EXIT_BAD_INPUT
    with_dds_profile(os.environ)  # config/fastdds.xml unless a Fast DDS profile is named
    rclpy.init()
    client = None
    code = EXIT_NO_SERVO
    try:
        client = GoalClient()
        executor = SingleThreadedExecutor()
        executor.add_node(client)
        # The servo's /osc/state is needed first only to keep the current orientation: a
        # lockstep servo publishes nothing until a goal has started its loop.
        needs_state = waypoints[0].pitch is None and waypoints[0].rpy is None
        found_by = time.monotonic() + ns.match_timeout
        if not client.spin_until(executor, lambda: client.pub.get_subscription_count() > 0
                                 and (client.state is not None or not needs_state),
                                 ns.match_timeout):
            if client.pub.get_subscription_count() > 0:
                print('goal: no /osc/state from the servo to keep the current orientation: '
                      'give --pitch or --rpy (a lockstep servo publishes its state only once '
                      'a goal has started the loop)', file=sys.stderr)
                return EXIT_BAD_INPUT
            print(f'goal: no servo found within --match-timeout {ns.match_timeout:g} s (nobody '
                  'subscribes /osc/goal or publishes /osc/state)', file=sys.stderr)
            return EXIT_NO_SERVO
        if not client.wait_all_matched(executor, max(0.0, found_by - time.monotonic())):
            known, matched = client.goal_subscriptions()
            print(f'goal: warning: {known} subscriptions of /osc/goal on the graph, {matched} '
                  f'matched after {ns.match_timeout:g} s (incompatible QoS?); sending anyway',
                  file=sys.stderr)
        for i, wp in enumerate(waypoints):
            if len(waypoints) > 1:
                print(f'waypoint {i + 1}/{len(waypoints)}: xyz = {list(wp.xyz)}')
            limits = WaitLimits(wp.timeout or timeout, wp.tolerance or tolerance,
                                ns.settle_speed, ns.hold_timeout, ns.silence_timeout)
            code = send_and_wait(client, executor, wp, not ns.no_wait, limits)
            if code != EXIT_ARRIVED:
                if i + 1 < len(waypoints):
                    print(f'goal: sequence stopped at waypoint {i + 1}: waypoints {i + 2}..'
                          f'{len(waypoints)} not sent')
                break
        client.spin_until(executor, lambda: False, GRAPH_SETTLE_S)  # late subscriptions
        if not client.wait_for_acks():
            print(f'goal: warning: not every subscription of /osc/goal acknowledged the goals '
                  f'within {ACK_TIMEOUT_S:g} s', file=sys.stderr)
        return code
    except (KeyboardInterrupt, ExternalShutdownException):
        return EXIT_TIMEOUT
    finally:
        if client is not None:
            client.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
