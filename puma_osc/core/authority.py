"""Who may drive a topic: the one entitled publisher, judged from the ROS graph (no ROS here).

A command topic (``/joint_torques`` at the sim, ``/osc/dynamics`` at the servo) obeys one node,
named by its fully qualified name (``/servo``, ``/parameter``). A received message does not say
which publisher sent it (rmw's message info carries no publisher id in rclpy 7.1), so the
decision is about the topic as a whole, from two observations:

* the publishers the graph reports on the topic, by fully qualified node name (a name the graph
  does not know yet is ``UNKNOWN_NAME``);
* the number of publishers the subscription has matched (DDS's own count, which moves before
  a message of a new publisher can be received).

``judge`` allows the topic only when the graph shows exactly one publisher, that one has the
entitled name, and the subscription has matched at most that one. Anything else refuses every
message on the topic:

* a publisher with another name is an intruder;
* a second publisher with the entitled name is an intruder too: ROS 2 lets two nodes take the
  same name, so a name alone cannot tell the real one;
* beside another publisher, one the graph does not name yet (a matched publisher it does not
  list, or one it lists without a name: discovery of names lags) is an unnamed intruder;
* a single publisher without a name yet (the entitled node starting): refused, no intruder;
* no publisher at all: nothing to obey (no intruder).

A writer that comes back keeps its name here even where the graph lost it. When a participant
misses its lease (a link cut, a process stopped, for longer than config/fastdds.xml's 1.5 s),
the others drop it, and the node names of the ROS graph with it. When it is heard again DDS
matches the same writers again (same GIDs) and their samples flow, but the graph names them
no more: the names come in one transient-local sample (``ros_discovery_info``) that each reader
got once already, and Fast DDS keeps a reader's record of the last sample of a writer dropped
for a lost lease, so that sample is not delivered again; the names return only when that
participant's nodes change. ``Authority`` therefore remembers the GIDs of the writers it last
allowed (``writers``): a publisher the graph does not name whose GID is one of them is the
entitled node's writer. A restarted node is a new participant (Fast DDS puts random bits in
every participant's GUID prefix): its writers have new GIDs and a name, and are judged as any.

``Authority`` keeps the verdict between observations and says what to log: each intruder's name
once per intrusion (an unnamed one waits for its name, for ``UNNAMED_LOG_AFTER`` observations at
most), once when the topic is clean again, once when the entitled node is gone from the graph
with no intruder (it stopped, or its participant was dropped), and when the entitled node
becomes the one publisher (at the start, when it came back, or when its writer came back
unnamed: the line says so).
"""

from dataclasses import dataclass, field

UNKNOWN_NAME = '?'
"""The name ``fully_qualified`` gives a publisher whose node the graph does not name yet."""

_RMW_UNKNOWN = ('_NODE_NAME_UNKNOWN_', '_NODE_NAMESPACE_UNKNOWN_', '')


def fully_qualified(namespace: str, name: str) -> str:
    """``/ns/name`` of a node from the graph's namespace and name (``/name`` in the root
    namespace); ``UNKNOWN_NAME`` when the graph does not know them yet."""
    if name in _RMW_UNKNOWN or namespace in _RMW_UNKNOWN[1:2]:
        return UNKNOWN_NAME
    namespace = namespace or '/'
    return (namespace.rstrip('/') + '/' + name) if namespace != '/' else '/' + name


def check_node_name(parameter: str, value) -> str:
    """``value`` if it is a fully qualified node name (``/name`` or ``/ns/name``: '/'-separated
    parts of letters, digits and '_', none starting with a digit); else ValueError saying so."""
    parts = value.split('/') if isinstance(value, str) else []
    ok = (len(parts) >= 2 and parts[0] == '' and all(
        p and (p[0].isalpha() or p[0] == '_') and all(c.isalnum() or c == '_' for c in p)
        for p in parts[1:]))
    if not ok:
        raise ValueError(f'{parameter}: expected a fully qualified node name such as '
                         f"'/servo' or '/robot/servo', got {value!r}")
    return value


@dataclass(frozen=True)
class Verdict:
    """What ``judge`` decided.

    Attributes:
        allowed: True when messages on the topic may be used.
        publishers: the graph's publishers (fully qualified names, sorted).
        intruders: the publishers that make the topic refused (names; ``UNKNOWN_NAME`` for an
            unnamed one; the entitled name itself when it is taken twice), sorted.
        reason: why it is refused ('' when allowed).
    """

    allowed: bool
    publishers: tuple
    intruders: tuple
    reason: str


def judge(entitled: str, publishers, matched: int) -> Verdict:
    """The verdict on a topic entitled to ``entitled`` whose graph shows ``publishers``
    (fully qualified names, any order; ``UNKNOWN_NAME`` for one it does not name yet) and
    whose subscription matched ``matched`` publishers [-]."""
    pubs = tuple(sorted(publishers))
    named = [p for p in pubs if p != UNKNOWN_NAME]
    unnamed = len(pubs) - len(named) + max(0, int(matched) - len(pubs))
    others = [p for p in named if p != entitled]
    own = len(named) - len(others)
    total = len(named) + unnamed
    if total == 0:
        return Verdict(False, pubs, (), f'no publisher: waiting for {entitled}')
    if total == 1 and unnamed == 1:
        return Verdict(False, pubs, (), 'one publisher, not named by the graph yet')
    intruders = tuple(sorted(others + [entitled] * max(0, own - 1) + [UNKNOWN_NAME] * unnamed))
    if not intruders:
        return Verdict(True, pubs, (), '')
    parts = []
    if others:
        parts.append(f'publisher(s) other than {entitled}: {", ".join(others)}')
    if own > 1:
        parts.append(f'{own} publishers named {entitled} (a name can be taken twice)')
    if unnamed:
        parts.append(f'{unnamed} publisher(s) the graph does not name yet')
    return Verdict(False, pubs, intruders, '; '.join(parts))


UNNAMED_LOG_AFTER = 10
"""Observations of an intrusion after which an intruder the graph still does not name is
logged as unnamed (until then the line waits for its name)."""


@dataclass
class Authority:
    """The verdict on one topic over time, and the lines to log (see the module docstring).

    Attributes:
        topic: the topic's name (for the log lines).
        entitled: the fully qualified name of the node it obeys.
        verdict: the last verdict (refused until the first observation).
        intrusions: intrusions seen since the start (an intrusion ends when the topic is
            clean again).
        writers: the GIDs of the entitled node's writers on the topic when it was last
            allowed (empty until then, or when the observations carry no GIDs).
    """

    topic: str
    entitled: str
    verdict: Verdict = field(default_factory=lambda: Verdict(False, (), (), 'not observed'))
    intrusions: int = 0
    writers: frozenset = frozenset()
    _logged: set = field(default_factory=set)
    _observed: int = 0

    @property
    def allowed(self) -> bool:
        return self.verdict.allowed

    @property
    def intruded(self) -> bool:
        """True while an intruder is on the topic."""
        return bool(self.verdict.intruders)

    def recognise(self, publishers, gids) -> tuple:
        """``publishers`` with the entitled name given to each unnamed one whose GID (``gids``,
        in the same order) is one of ``writers``; and how many were so named [-]."""
        names, back = [], 0
        for name, gid in zip(publishers, gids, strict=True):
            if name == UNKNOWN_NAME and gid in self.writers:
                name, back = self.entitled, back + 1
            names.append(name)
        return names, back

    def observe(self, publishers, matched: int, gids=None) -> list:
        """Take a new observation; return the ``(level, text)`` lines to log (maybe none).

        ``gids``: the publishers' endpoint GIDs (hashable, in the order of ``publishers``), or
        None when the observation has none (no writer is then recognised nor remembered)."""
        before = self.verdict
        back = 0
        if gids is not None:
            publishers, back = self.recognise(list(publishers), list(gids))
        now = judge(self.entitled, publishers, matched)
        self.verdict = now
        if now.allowed and gids is not None:
            self.writers = frozenset(gids)
        lines = []
        if now.intruders and not before.intruders:
            self.intrusions += 1
            self._logged = set()
            self._observed = 0
        if now.intruders:
            self._observed += 1
            new = [n for n in dict.fromkeys(now.intruders)
                   if n not in self._logged and n != UNKNOWN_NAME]
            if not self._logged and not new and self._observed >= UNNAMED_LOG_AFTER:
                new = [UNKNOWN_NAME]
            if new:
                self._logged.update(new)
                names = ', '.join('an unnamed publisher' if n == UNKNOWN_NAME else n
                                  for n in new)
                lines.append(('warning', f'{self.topic}: intruder {names} ({now.reason}); '
                                         f'refusing every message on {self.topic} until only '
                                         f'{self.entitled} publishes'))
        if now.allowed and not before.allowed and not before.intruders:
            again = (' again (its writer came back; the graph no longer names it)'
                     if back else '')
            lines.append(('info', f'{self.topic}: {self.entitled} is the one publisher{again}: '
                                  'accepting its messages'))
        if before.allowed and not now.allowed and not now.intruders:
            lines.append(('info', f'{self.topic}: {self.entitled} is gone from the graph '
                                  f'({now.reason})'))
        if before.intruders and not now.intruders:
            gone = ', '.join(sorted(self._logged)) or 'unnamed'
            state = (f'{self.entitled} is its only publisher again: accepting its messages'
                     if now.allowed else now.reason)
            lines.append(('info', f'{self.topic}: the intruder left ({gone}); {state}'))
            self._logged = set()
        return lines
