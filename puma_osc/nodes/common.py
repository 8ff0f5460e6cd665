"""Plumbing shared by the nodes: typed parameters with descriptions, counted publishers, the
main() pattern."""

import gc
import json
import signal
import sys
import threading
import time

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from puma_osc.core.errors import PumaOscError


def declare(node, name: str, default, description: str, lo=None, hi=None, choices=None):
    """Declare a parameter with a description (unit and paper symbol) and validated bounds.

    Returns the value; raises ConfigError-like ValueError when the value is out of bounds.
    """
    desc = ParameterDescriptor(description=description)
    if isinstance(default, bool):
        pass
    elif isinstance(default, float) and (lo is not None or hi is not None):
        desc.floating_point_range = [FloatingPointRange(
            from_value=float(-1e300 if lo is None else lo),
            to_value=float(1e300 if hi is None else hi), step=0.0)]
    elif isinstance(default, int) and (lo is not None or hi is not None):
        desc.integer_range = [IntegerRange(from_value=int(-2**62 if lo is None else lo),
                                           to_value=int(2**62 if hi is None else hi), step=0)]
    if choices:
        desc.additional_constraints = f'one of {list(choices)}'
    value = node.declare_parameter(name, default, desc).value
    if choices and value not in choices:
        raise ValueError(f'parameter {name}: expected one of {list(choices)}, got {value!r}')
    return value


PUBLISHED_PREFIX = 'published: '
"""Start of the line each node logs at shutdown with its publication counts (JSON)."""


class CountedPublisher:
    """An rclpy publisher that counts what it publishes (the run record compares the counts
    with what the bag holds). ``publish`` costs one Python call more than rclpy's."""

    def __init__(self, publisher, topic: str):
        self.publisher = publisher
        self.topic = topic
        self.count = 0

    def publish(self, msg):
        self.publisher.publish(msg)
        self.count += 1

    def get_subscription_count(self) -> int:
        return self.publisher.get_subscription_count()


def counted_publisher(node, msg_type, topic: str, qos_profile) -> CountedPublisher:
    """``node.create_publisher`` whose publications are counted under ``topic``; the node's
    counters are listed by ``published_counts(node)``."""
    pub = CountedPublisher(node.create_publisher(msg_type, topic, qos_profile), topic)
    registry = node.__dict__.setdefault('_puma_osc_counted', {})
    if topic in registry:
        raise ValueError(f'{topic}: a node counts one publisher per topic')
    registry[topic] = pub
    return pub


def published_counts(node) -> dict:
    """``{topic: messages published}`` of the node's counted publishers."""
    return {t: p.count for t, p in sorted(node.__dict__.get('_puma_osc_counted', {}).items())}


ACK_TIMEOUT_S = 2.0
"""[s] wall, longest wait at shutdown for the matched subscriptions to acknowledge what a node
published (a message still in flight when its writer is destroyed is lost to them)."""


def wait_for_acks(node, timeout: float = ACK_TIMEOUT_S) -> list:
    """Wait until every matched subscription acknowledged what the node's counted publishers
    sent; returns the topics still unacknowledged after ``timeout`` [s] (each waits at most
    that long)."""
    from rclpy.duration import Duration
    late = []
    for topic, pub in sorted(node.__dict__.get('_puma_osc_counted', {}).items()):
        try:
            if not pub.publisher.wait_for_all_acked(Duration(seconds=timeout)):
                late.append(topic)
        except Exception:  # noqa: BLE001 - a shutting-down context: nothing left to wait for
            late.append(topic)
    return late


def published_line(counts: dict) -> str:
    """The shutdown log line with the counts: ``published: {"/topic": n, ...}``."""
    return PUBLISHED_PREFIX + json.dumps(counts, sort_keys=True)


def parse_published_lines(text: str) -> dict:
    """The counts of the last ``published:`` line in a node's log text ({} if none)."""
    counts = {}
    for line in text.splitlines():
        at = line.find(PUBLISHED_PREFIX)
        if at >= 0:
            try:
                counts = json.loads(line[at + len(PUBLISHED_PREFIX):])
            except json.JSONDecodeError:
                continue
    return counts


class Throttle:
    """Log at most once per ``period`` [s] (wall clock) per key, counting what was skipped."""

    def __init__(self, period: float = 2.0):
        self.period = period
        self._last = {}
        self.counts = {}

    def __call__(self, key: str) -> bool:
        self.counts[key] = self.counts.get(key, 0) + 1
        now = time.monotonic()
        if now - self._last.get(key, -1e9) >= self.period:
            self._last[key] = now
            return True
        return False


def freeze_garbage_collector():
    """Collect once, then move every object that exists to the collector's permanent
    generation (gc.freeze), so that no later full collection walks them.

    A full collection of a node with numpy, Pinocchio, PyBullet and rclpy loaded walks ~40,000
    objects: about 10 ms on a quiet machine, which would stall a 100 Hz loop once in a while.
    After the freeze a collection only sees what the loop allocates (well under 1 ms).
    Cyclic garbage created later is still collected; the frozen start-up objects are kept.
    """
    gc.collect()
    gc.freeze()


def run(node_class, args=None, executor_class=None) -> int:
    """The standard main(): init, spin, clean shutdown on SIGINT/SIGTERM; exit code 0.

    The node may define ``on_start()`` (called once it is in the executor) and
    ``on_shutdown()`` (called before it is destroyed, with the context still valid).

    Our own signal handlers only raise a flag, so the loop ends between callbacks and the node
    says its summary while the context is still valid (rclpy's default handler would
    invalidate the context under a running callback). Bad parameters exit 2 with a message.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    node = None
    code = 0
    try:
        node = node_class()
        executor = (executor_class or SingleThreadedExecutor)()
        executor.add_node(node)
        start = getattr(node, 'on_start', None)
        if start is not None:
            start()
        freeze_garbage_collector()
        while rclpy.ok() and not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, PumaOscError) as e:  # invalid parameters: say so and exit non-zero
        print(f'{node_class.__name__}: error: {e}', file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            shutdown = getattr(node, 'on_shutdown', None)
            if shutdown is not None:
                shutdown()
            if '_puma_osc_counted' in node.__dict__:
                late = wait_for_acks(node)
                if late:
                    node.get_logger().warning(f'not acknowledged by every subscriber within '
                                              f'{ACK_TIMEOUT_S:g} s: {late}')
                node.get_logger().info(published_line(published_counts(node)))
            node.destroy_node()
        rclpy.try_shutdown()
    return code
