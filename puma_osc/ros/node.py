"""Plumbing shared by the nodes: typed parameters with descriptions, counted publishers, the
main() pattern."""

import functools
import gc
import json
import os
from pathlib import Path
import signal
import sys
import threading
import time

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from puma_osc.core.errors import ConfigError, PumaOscError
from puma_osc.core.params import (
    Param,
    changes_line,
    closest_name,
    help_text,
    table_names,
    values_line,
)
from puma_osc.ros.paths import with_dds_profile

RCLPY_PARAMETERS = ('use_sim_time', 'start_type_description_service')
"""Parameters every rclpy node declares itself (also qos_overrides.*)."""


def _descriptor(p: Param) -> ParameterDescriptor:
    desc = ParameterDescriptor(description=p.description, read_only=not p.live,
                               dynamic_typing=p.kind == 'float')
    if p.kind in ('float', 'float_list') and (p.lo is not None or p.hi is not None):
        desc.floating_point_range = [FloatingPointRange(
            from_value=float(-1e300 if p.lo is None else p.lo),
            to_value=float(1e300 if p.hi is None else p.hi), step=0.0)]
    elif p.kind in ('int', 'int_list') and (p.lo is not None or p.hi is not None):
        desc.integer_range = [IntegerRange(from_value=int(-2**62 if p.lo is None else p.lo),
                                           to_value=int(2**62 if p.hi is None else p.hi),
                                           step=0)]
    notes = []
    if p.choices:
        notes.append(f'one of {list(p.choices)}')
    if p.size is not None:
        notes.append(f'{p.size} values')
    notes.append('changes take effect at the next tick' if p.live else
                 'read-only: set it at start')
    desc.additional_constraints = '; '.join(notes)
    return desc


_LIST_TYPES = {'int_list': Parameter.Type.INTEGER_ARRAY,
               'float_list': Parameter.Type.DOUBLE_ARRAY}


def _declared_default(p: Param):
    """What rclpy declares: the default, or for a list without one (``None``: rclpy cannot
    declare an empty list) its type, so that unset stays None and [1, 4, 6] is accepted."""
    if p.default is not None:
        return p.default
    if p.kind not in _LIST_TYPES:
        raise ConfigError(f'{p.name}: only a list parameter may be declared without a default')
    return _LIST_TYPES[p.kind]


def declare_table(node, table, on_change=None) -> dict:
    """Declare every Param of ``table`` on ``node``; return ``{name: checked value}``.

    * read-only unless ``live``; a value out of its bounds or choices raises ConfigError (the
      node then exits 2 with the message);
    * an override that names no parameter of the table (a typo, an old name) is an error too,
      with the closest known name, instead of being ignored silently;
    * ``on_change(values)``, if given, is called with the complete checked values after a
      live change was accepted; before that it is called as ``on_change(values,
      check_only=True)`` and may raise ConfigError to refuse the change (with its reason).
    """
    values = {}
    for p in table:
        try:
            param = node.declare_parameter(p.name, _declared_default(p), _descriptor(p))
        except Exception as err:  # noqa: BLE001 - rclpy's type errors, reported plainly
            raise ConfigError(f'{p.name}: {err}') from err
        values[p.name] = None if p.default is None and param.value is None else \
            p.check(param.value)
    names = table_names(table)
    # rclpy keeps the overrides it was given (--ros-args -p, params files) in this dict; one
    # that no declared parameter consumed would otherwise be ignored without a word.
    given = getattr(node, '_parameter_overrides', {})
    unknown = sorted(n for n in given if n not in names and n not in RCLPY_PARAMETERS
                     and not n.startswith('qos_overrides.'))
    if unknown:
        hints = [f'{n!r}' + (f' (did you mean {closest_name(n, names)!r}?)'
                             if closest_name(n, names) else '') for n in unknown]
        raise ConfigError(f'{node.get_name()}: unknown parameter(s) {", ".join(hints)}')
    by_name = {p.name: p for p in table}
    current = dict(values)

    def check_request(params) -> SetParametersResult:
        candidate = dict(current)
        try:
            for prm in params:
                spec = by_name.get(prm.name)
                if spec is None:
                    continue  # rclpy's own parameters
                if not spec.live:
                    raise ConfigError(f'{prm.name} is read-only (set it at start)')
                candidate[prm.name] = spec.check(prm.value)
            if on_change is not None:
                on_change(candidate, check_only=True)
        except (ConfigError, ValueError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def apply(params):
        before = dict(current)
        for prm in params:
            if prm.name in by_name:
                current[prm.name] = by_name[prm.name].check(prm.value)
        changed = changes_line(before, current)
        if changed:
            node.get_logger().info(f'parameters changed: {changed}')
        if on_change is not None:
            on_change(dict(current))

    node.add_on_set_parameters_callback(check_request)
    node.add_post_set_parameters_callback(apply)
    node.get_logger().info(f'parameters: {values_line(values)}')
    return values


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


MATCHED_PREFIX = 'publisher matched '
"""Start of the line a node logs when the number of subscriptions one of its counted
publishers has matched changes: ``publisher matched /topic, subscriptions: n``."""
MATCH_POLL_S = 0.05
"""[s] how often a node looks at its publishers' matched subscriptions."""


def last_counts(text: str, prefix: str, label: str) -> dict:
    """``{topic: n}`` from the last line per topic of the form ``<prefix><topic>, <label>: n``
    in a log text (the ``publisher matched`` lines, the recorder's ``record: matched``)."""
    out = {}
    sep = f', {label}: '
    for line in text.splitlines():
        at = line.find(prefix)
        if at < 0:
            continue
        topic, _, rest = line[at + len(prefix):].partition(sep)
        try:
            out[topic] = int(rest.split()[0])
        except (ValueError, IndexError):
            continue
    return out


def matched_lines(text: str) -> dict:
    """``{topic: subscriptions}`` from the last ``publisher matched`` line per topic of a
    node's log text."""
    return last_counts(text, MATCHED_PREFIX, 'subscriptions')


def take_waiting(sub, limit: int = None):
    """Yield (data, info) of what a raw subscription's reader holds, oldest first (at most
    ``limit``), taken straight from it as the executor's own ``_take_subscription`` does: for
    readers that no executor spins, or to drain a reader after its callback."""
    n = 0
    while limit is None or n < limit:
        with sub.handle:
            taken = sub.handle.take_message(sub.msg_type, True)
        if taken is None:
            return
        n += 1
        yield taken


def report_matches(node):
    """Log when a counted publisher's matched subscriptions change (the writer's side of
    discovery: a sample reaches a subscription only once the writer has matched it, which can
    be later than the subscription matched the writer)."""
    counted = node.__dict__.get('_puma_osc_counted', {})
    if not counted:
        return
    last = {}

    def poll():
        for topic, pub in counted.items():
            n = pub.publisher.get_subscription_count()
            if n != last.get(topic):
                last[topic] = n
                node.get_logger().info(f'{MATCHED_PREFIX}{topic}, subscriptions: {n}')
    poll()
    node.create_timer(MATCH_POLL_S, poll)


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


def guarded(method):
    """Wrap a node callback so that an unexpected exception is logged (throttled per
    callback) instead of killing the node: a malformed message must never stop it. The node
    needs a ``throttle`` (Throttle) attribute."""

    @functools.wraps(method)
    def wrapper(self, *args):
        try:
            return method(self, *args)
        except Exception as err:  # noqa: BLE001 - deliberately broad: log, keep running
            key = f'callback:{method.__name__}'
            if self.throttle(key):
                self.get_logger().error(
                    f'{method.__name__} failed ({self.throttle.counts[key]} so far): '
                    f'{type(err).__name__}: {err}')
            return None

    return wrapper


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


def wants_help(args=None) -> bool:
    """True when the command line asks for help (``-h`` or ``--help`` before any ROS
    arguments)."""
    argv = list(sys.argv[1:] if args is None else args[1:])
    if '--ros-args' in argv:
        argv = argv[:argv.index('--ros-args')]
    return '-h' in argv or '--help' in argv


def run(node_class, args=None, executor_class=None, table=None, summary: str = '',
        symbols=None) -> int:
    """The standard main(): init, spin, clean shutdown on SIGINT/SIGTERM; exit code 0.

    With ``-h`` or ``--help`` (and a ``table``) it prints the node's parameters
    (``puma_osc.core.params.help_text``) and returns 0 without starting ROS.

    The node may define ``on_start()`` (called once it is in the executor) and
    ``on_shutdown()`` (called before it is destroyed, with the context still valid).

    Our own signal handlers only raise a flag, so the loop ends between callbacks and the node
    says its summary while the context is still valid (rclpy's default handler would
    invalidate the context under a running callback). Bad parameters exit 2 with a message.
    """
    if table is not None and wants_help(args):
        name = Path(sys.argv[0] if args is None else args[0]).name
        print(help_text(name, summary, table, symbols), end='')
        return 0
    with_dds_profile(os.environ)  # config/fastdds.xml unless a Fast DDS profile is named
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    node = None
    code = 0
    try:
        node = node_class()
        report_matches(node)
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


class ContextNode:
    """A node of this process on domain ``domain_id``, in an rclpy Context of its own and with
    an executor of its own, so that it shares nothing with other nodes of the process (a
    test's peer, bringup's goal client, a benchmark's probe); ``close`` tears the three down.

    ``node_class(name, context=...)`` makes the node (default: a plain rclpy node);
    ``executor_class(context=...)`` the executor (default: SingleThreadedExecutor).
    """

    def __init__(self, domain_id: int, name: str, node_class=None, executor_class=None):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=int(domain_id))
        try:
            if node_class is None:
                self.node = rclpy.create_node(name, context=self.context)
            else:
                self.node = node_class(name, context=self.context)
            self.executor = (executor_class or SingleThreadedExecutor)(context=self.context)
            self.executor.add_node(self.node)
        except BaseException:
            rclpy.try_shutdown(context=self.context)
            raise

    def spin_once(self, timeout: float = 0.01):
        """Run at most one callback, waiting up to ``timeout`` [s] for one."""
        self.executor.spin_once(timeout_sec=timeout)

    def spin_until(self, predicate, timeout: float, check_period: float = 0.02) -> bool:
        """Spin until ``predicate()`` holds (True) or ``timeout`` [s] passes (False); the
        predicate is checked at most every ``check_period`` [s], so that a costly one cannot
        make this node fall behind a fast graph."""
        deadline = time.monotonic() + timeout
        next_check = 0.0
        while True:
            now = time.monotonic()
            if now >= next_check:
                if predicate():
                    return True
                next_check = now + check_period
            if now >= deadline:
                return bool(predicate())
            self.executor.spin_once(timeout_sec=0.005)

    def spin_for(self, seconds: float):
        """Spin for ``seconds`` [s]."""
        self.spin_until(lambda: False, seconds)

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
