"""Command authority on a subscription: use a topic's messages only while the entitled node is
its one publisher (``puma_osc.core.authority`` decides; this module observes the graph).

    guard = TopicGuard(node, '/joint_torques', '/servo', on_change=...)
    sub = node.create_subscription(..., event_callbacks=guard.event_callbacks)
    guard.attach(sub)
    ...
    if not guard.allowed():   # in the message callback, first
        return

Observations: the subscription's matched events (DDS matches a new publisher before any of its
messages can be received, and the events executor runs that event before those messages), a
timer every ``CHECK_PERIOD_S`` (names that the graph learns late, publishers that never match),
and at each message the subscription's live matched count (one C call, ~1 us): a count other
than one refuses the message whatever the last observation said. The graph query costs ~5 us.
Each observation carries the publishers' endpoint GIDs, by which ``Authority`` knows the
entitled node's writer again when it comes back after a lost lease unnamed by the graph.
"""

from rclpy.event_handler import SubscriptionEventCallbacks

from puma_osc.core.authority import Authority, fully_qualified

CHECK_PERIOD_S = 0.1
"""[s] wall, how often the graph is looked at besides the matched events."""


class TopicGuard:
    """The authority over one subscribed topic of ``node`` (see the module docstring).

    ``on_change(authority)`` is called after every observation that changed the verdict
    (e.g. the sim puts its brakes on when the topic is refused).
    """

    def __init__(self, node, topic: str, entitled: str, on_change=None):
        self.node = node
        self.authority = Authority(topic, entitled)
        self.on_change = on_change
        self.refused = 0  # messages refused [-]
        self._sub = None
        self._matched = 0
        self._timer = node.create_timer(CHECK_PERIOD_S, self.check)

    @property
    def event_callbacks(self) -> SubscriptionEventCallbacks:
        """Give these to ``create_subscription`` of the guarded topic."""
        return SubscriptionEventCallbacks(matched=self._on_matched)

    def attach(self, subscription):
        """The guarded subscription (made with ``event_callbacks``); observes at once."""
        self._sub = subscription
        self.check()

    def _on_matched(self, info):
        self._matched = int(info.current_count)
        self.check()

    def check(self):
        """Observe the graph now; log and call ``on_change`` when the verdict changed."""
        if self._sub is None:
            return
        try:
            infos = self.node.get_publishers_info_by_topic(self.authority.topic)
            publishers = [fully_qualified(i.node_namespace, i.node_name) for i in infos]
            gids = [bytes(i.endpoint_gid).hex() for i in infos]
            matched = max(self._matched, self._sub.get_publisher_count())
        except Exception as err:  # noqa: BLE001 - a graph query must not kill the node
            self.node.get_logger().error(f'{self.authority.topic}: graph query failed: '
                                         f'{type(err).__name__}: {err}',
                                         throttle_duration_sec=5.0)
            return
        before = self.authority.verdict
        for level, text in self.authority.observe(publishers, matched, gids):
            if level == 'info':
                self.node.get_logger().info(text)
            else:
                self.node.get_logger().warning(text)
        if self.on_change is not None and self.authority.verdict.allowed != before.allowed:
            self.on_change(self.authority)

    def allowed(self) -> bool:
        """True if a message received now may be used; counts a refused one."""
        if self.authority.allowed and self._sub.get_publisher_count() <= 1:
            return True
        if self.authority.allowed:  # matched a second publisher the graph has not shown yet
            self.check()
        self.refused += 1
        return False
