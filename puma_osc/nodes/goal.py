"""``goal``: send straight-line targets to the servo from the command line.

    goal --xyz X Y Z [--pitch A | --rpy R P Y] [--no-wait] [--timeout S] [--tolerance M]
    goal --sequence FILE.yaml

Positions [m] of the tool frame in base_link; --pitch A [rad] is the planar tool angle (a
rotation about the base y axis); --rpy R P Y [rad] a full orientation (R = Rz(Y) Ry(P) Rx(R));
with neither the tool keeps its current orientation. By default it waits for arrival (position
error <= --tolerance), printing progress and the final error.

A sequence file lists waypoints sent one after the other (each waits for arrival):

    tolerance: 0.001        # [m], optional
    timeout: 10.0           # [s] per waypoint, optional
    waypoints:
      - {xyz: [0.671, -0.150, 0.579], pitch: 1.5708}
      - {xyz: [0.671, -0.150, 0.879]}

Exit codes: 0 arrived (or sent, with --no-wait), 1 timed out, 2 rejected or bad input,
3 no servo found.
"""

import argparse
from dataclasses import dataclass
import json
import math
import sys
import time

from geometry_msgs.msg import PoseStamped
import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray, String
import yaml

from puma_osc.core import goals
from puma_osc.core.errors import InvalidInputError
from puma_osc.core.opspace import euler_yxz_to_matrix
from puma_osc.core.stamps import ns_to_sec_nanosec, stamp_to_ns
from puma_osc.nodes.common import counted_publisher
from puma_osc.ros import qos
from puma_osc.ros.osc_msgs import decode_state

EXIT_ARRIVED, EXIT_TIMEOUT, EXIT_REJECTED, EXIT_NO_SERVO = 0, 1, 2, 3
ORIENTATION_TOLERANCE = 0.01  # [rad] for arrival


@dataclass
class Waypoint:
    """A goal: position [m], and either a pitch [rad], an rpy triple [rad] or neither."""

    xyz: tuple
    pitch: object = None
    rpy: object = None


def rpy_to_quaternion(r: float, p: float, y: float) -> tuple:
    """(x, y, z, w) of R = Rz(y) Ry(p) Rx(r) (the ROS convention)."""
    cr, sr, cp, sp, cy, sy = (math.cos(r / 2), math.sin(r / 2), math.cos(p / 2),
                              math.sin(p / 2), math.cos(y / 2), math.sin(y / 2))
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


def _finite(name, values, n):
    try:
        v = [float(x) for x in values]
    except (TypeError, ValueError):
        raise InvalidInputError(f'{name}: expected {n} numbers, got {values!r}') from None
    if len(v) != n or not all(math.isfinite(x) for x in v):
        raise InvalidInputError(f'{name}: expected {n} finite numbers, got {values!r}')
    return tuple(v)


def parse_waypoint(entry: dict) -> Waypoint:
    """A waypoint from a dict with 'xyz' and optionally 'pitch' or 'rpy'."""
    if not isinstance(entry, dict) or 'xyz' not in entry:
        raise InvalidInputError(f'waypoint: expected a mapping with xyz, got {entry!r}')
    unknown = set(entry) - {'xyz', 'pitch', 'rpy'}
    if unknown:
        raise InvalidInputError(f'waypoint: unknown keys {sorted(unknown)}')
    if 'pitch' in entry and 'rpy' in entry:
        raise InvalidInputError('waypoint: give pitch or rpy, not both')
    return Waypoint(xyz=_finite('xyz', entry['xyz'], 3),
                    pitch=None if 'pitch' not in entry else _finite('pitch', [entry['pitch']],
                                                                    1)[0],
                    rpy=None if 'rpy' not in entry else _finite('rpy', entry['rpy'], 3))


def load_sequence(path: str) -> dict:
    """{'waypoints': [Waypoint], 'tolerance': float|None, 'timeout': float|None}."""
    with open(path) as f:
        doc = yaml.safe_load(f)
    if not isinstance(doc, dict) or not isinstance(doc.get('waypoints'), list) \
            or not doc['waypoints']:
        raise InvalidInputError(f'{path}: expected a mapping with a non-empty list waypoints')
    return {'waypoints': [parse_waypoint(w) for w in doc['waypoints']],
            'tolerance': doc.get('tolerance'), 'timeout': doc.get('timeout')}


class GoalClient(Node):
    """Publishes goals, reads /osc/goal_status and /osc/state (also used by bringup)."""

    def __init__(self, name: str = 'goal', **kwargs):
        super().__init__(name, **kwargs)
        self.pub = counted_publisher(self, PoseStamped, '/osc/goal', qos.GOAL)
        self.statuses = {}
        self.state = None
        self.states_seen = 0
        self.create_subscription(String, '/osc/goal_status', self._on_status, qos.GOAL_STATUS)
        self.create_subscription(Float64MultiArray, '/osc/state', self._on_state, qos.STATE)

    def _on_status(self, msg: String):
        try:
            s = json.loads(msg.data)
            self.statuses[int(s['stamp_ns'])] = s
        except (ValueError, KeyError, TypeError):
            pass

    def _on_state(self, msg: Float64MultiArray):
        try:
            self.state = decode_state(msg)
            self.states_seen += 1
        except InvalidInputError:
            pass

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
            self.pub.publish(msg)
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

    def errors(self):
        """(position error [m], orientation error [rad], speed [m/s]) from the last state."""
        s = self.state
        m = s['x'].size
        pos = slice(0, 2) if m == 3 else slice(0, 3)
        rot = slice(2, 3) if m == 3 else slice(3, 6)
        return (float(np.linalg.norm(s['x_tilde'][pos])), float(np.linalg.norm(
            s['x_tilde'][rot])), float(np.linalg.norm(s['xdot'][pos])))


def send_and_wait(client: GoalClient, executor, wp: Waypoint, wait: bool, timeout: float,
                  tolerance: float, out=print) -> int:
    """Send one goal; wait for acceptance and, if ``wait``, arrival. Returns an exit code."""
    status = client.send(executor, client.make_goal(wp), timeout=5.0)
    if status is None:
        out('goal: no answer from the servo on /osc/goal_status within 5 s')
        return EXIT_NO_SERVO
    if not status['accepted']:
        out(f'goal rejected: {status["reason"]}')
        return EXIT_REJECTED
    seq = status['goal_seq']
    out(f'goal {seq} accepted: x = {np.round(status["goal"], 4).tolist()}')
    if not wait:
        return EXIT_ARRIVED
    deadline = time.monotonic() + timeout
    last_print = 0.0
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)
        s = client.state
        if s is None or int(s['goal_seq'][0]) != seq:
            continue
        pos_err, rot_err, speed = client.errors()
        if pos_err <= tolerance and rot_err <= ORIENTATION_TOLERANCE:
            out(f'arrived: position error {pos_err * 1e3:.3f} mm, orientation error '
                f'{math.degrees(rot_err):.3f} deg')
            return EXIT_ARRIVED
        if time.monotonic() - last_print > 0.25:
            last_print = time.monotonic()
            out(f'  distance {pos_err:.4f} m, speed {speed:.3f} m/s')
    if client.state is not None:
        pos_err, rot_err, _ = client.errors()
        out(f'timed out after {timeout:g} s: position error {pos_err * 1e3:.3f} mm, '
            f'orientation error {math.degrees(rot_err):.3f} deg')
    return EXIT_TIMEOUT


def _parser():
    p = argparse.ArgumentParser(prog='goal', description=__doc__.split('\n')[0])
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument('--xyz', nargs=3, metavar=('X', 'Y', 'Z'), help='position [m] in base_link')
    g.add_argument('--sequence', metavar='FILE.yaml', help='waypoints sent one after the other')
    o = p.add_mutually_exclusive_group()
    o.add_argument('--pitch', metavar='A', help='planar tool angle about base y [rad]')
    o.add_argument('--rpy', nargs=3, metavar=('R', 'P', 'Y'), help='orientation [rad]')
    p.add_argument('--no-wait', action='store_true', help='do not wait for arrival')
    p.add_argument('--timeout', type=float, default=10.0, help='[s] per goal (default 10)')
    p.add_argument('--tolerance', type=float, default=1e-3,
                   help='arrival: position error [m] (default 0.001)')
    return p


def main(args=None) -> int:
    ns = _parser().parse_args(args)
    try:
        if ns.sequence:
            seq = load_sequence(ns.sequence)
            waypoints = seq['waypoints']
            tolerance = float(seq['tolerance'] or ns.tolerance)
            timeout = float(seq['timeout'] or ns.timeout)
        else:
            entry = {'xyz': ns.xyz}
            if ns.pitch is not None:
                entry['pitch'] = ns.pitch
            if ns.rpy is not None:
                entry['rpy'] = ns.rpy
            waypoints, tolerance, timeout = [parse_waypoint(entry)], ns.tolerance, ns.timeout
        if not (tolerance > 0 and timeout > 0):
            raise InvalidInputError('--tolerance and --timeout must be > 0')
    except (InvalidInputError, OSError, yaml.YAMLError) as e:
        print(f'goal: error: {e}', file=sys.stderr)
        return EXIT_REJECTED
    rclpy.init()
    client = None
    code = EXIT_NO_SERVO
    try:
        client = GoalClient()
        executor = SingleThreadedExecutor()
        executor.add_node(client)
        if not client.spin_until(executor, lambda: client.pub.get_subscription_count() > 0
                                 and client.state is not None, 10.0):
            print('goal: no servo found (nobody subscribes /osc/goal or publishes /osc/state)',
                  file=sys.stderr)
            return EXIT_NO_SERVO
        for i, wp in enumerate(waypoints):
            if len(waypoints) > 1:
                print(f'waypoint {i + 1}/{len(waypoints)}: xyz = {list(wp.xyz)}')
            code = send_and_wait(client, executor, wp, not ns.no_wait, timeout, tolerance)
            if code != EXIT_ARRIVED:
                break
        return code
    except (KeyboardInterrupt, ExternalShutdownException):
        return EXIT_TIMEOUT
    finally:
        if client is not None:
            client.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
