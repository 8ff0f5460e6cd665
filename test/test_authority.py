"""Command authority without ROS: the verdict on scripted publisher lists, and what is logged."""

import pytest

from puma_osc.core.authority import (
    UNKNOWN_NAME,
    UNNAMED_LOG_AFTER,
    Authority,
    check_node_name,
    fully_qualified,
    judge,
)

pytestmark = pytest.mark.pure


def test_the_entitled_node_alone_is_allowed():
    """One publisher, the entitled one, matched once: allowed, nobody an intruder."""
    v = judge('/servo', ['/servo'], matched=1)
    assert v.allowed and v.intruders == () and v.reason == ''


@pytest.mark.parametrize('publishers, matched, intruders', [
    (['/servo', '/rogue'], 2, ('/rogue',)),
    (['/rogue'], 1, ('/rogue',)),
    (['/servo', '/servo'], 2, ('/servo',)),  # a second node took the name
    (['/servo'], 2, (UNKNOWN_NAME,)),  # matched before the graph names it
    (['/servo', UNKNOWN_NAME], 2, (UNKNOWN_NAME,)),
    (['/robot/servo'], 1, ('/robot/servo',)),  # the same name in another namespace
])
def test_any_other_publisher_refuses_the_topic(publishers, matched, intruders):
    """Another name, a second node of the entitled name, or a publisher the graph does not
    name yet: refused, with the intruders named."""
    v = judge('/servo', publishers, matched)
    assert not v.allowed
    assert v.intruders == intruders
    assert v.reason


def test_no_publisher_is_refused_without_an_intruder():
    """Nothing on the topic: nothing to obey, and nothing to log as an intruder."""
    v = judge('/servo', [], matched=0)
    assert not v.allowed and v.intruders == () and 'waiting for /servo' in v.reason


def test_a_publisher_that_does_not_match_still_counts():
    """The graph's list decides: a listed publisher that the subscription never matched (e.g.
    an incompatible QoS) is still an intruder."""
    assert judge('/servo', ['/servo', '/rogue'], matched=1).intruders == ('/rogue',)


def test_an_intrusion_is_logged_once_and_its_end_once():
    """The intruder's name is logged once however often the graph is looked at, a second
    intruder once more, and the end of the intrusion once; a later intrusion is new."""
    a = Authority('/joint_torques', '/servo')
    assert a.observe(['/servo'], 1) == [('info', '/joint_torques: /servo is the one publisher: '
                                                 'accepting its messages')] and a.allowed
    first = a.observe(['/servo', '/rogue'], 2)
    assert len(first) == 1 and first[0][0] == 'warning' and '/rogue' in first[0][1]
    assert not a.allowed and a.intruded and a.intrusions == 1
    assert a.observe(['/servo', '/rogue'], 2) == []
    assert a.observe(['/rogue', '/servo'], 2) == []
    more = a.observe(['/servo', '/rogue', '/other'], 3)
    assert len(more) == 1 and more[0][1].startswith('/joint_torques: intruder /other (')
    end = a.observe(['/servo'], 1)
    assert end == [('info', '/joint_torques: the intruder left (/other, /rogue); /servo is its '
                            'only publisher again: accepting its messages')]
    assert a.allowed and not a.intruded
    assert a.observe(['/servo'], 1) == []
    again = a.observe(['/servo', '/rogue'], 2)
    assert len(again) == 1 and '/rogue' in again[0][1] and a.intrusions == 2


def test_an_unnamed_intruder_is_logged_by_its_name_when_the_graph_learns_it():
    """A second publisher the graph does not name yet refuses the topic at once; its line waits
    for the name (one line, with the name)."""
    a = Authority('/osc/dynamics', '/parameter')
    a.observe(['/parameter'], 1)
    assert a.observe(['/parameter'], 2) == [] and a.intruded and not a.allowed
    assert a.observe(['/parameter', UNKNOWN_NAME], 2) == []
    lines = a.observe(['/parameter', '/rogue'], 2)
    assert len(lines) == 1 and lines[0][1].startswith('/osc/dynamics: intruder /rogue (')
    assert a.observe(['/parameter', '/rogue'], 2) == []


def test_an_intruder_never_named_is_logged_as_unnamed_after_a_while():
    """If the graph does not name it within UNNAMED_LOG_AFTER observations, the line says 'an
    unnamed publisher'; its name, once known, is logged once more."""
    a = Authority('/joint_torques', '/servo')
    a.observe(['/servo'], 1)
    lines = [a.observe(['/servo'], 2) for _ in range(UNNAMED_LOG_AFTER)]
    assert lines[:-1] == [[]] * (UNNAMED_LOG_AFTER - 1)
    assert 'intruder an unnamed publisher' in lines[-1][0][1]
    assert '/rogue' in a.observe(['/servo', '/rogue'], 2)[0][1]


def test_a_single_unnamed_publisher_is_refused_but_is_no_intruder():
    """The entitled node starting (its name not in the graph yet): refused, nothing logged."""
    a = Authority('/joint_torques', '/servo')
    assert a.observe([UNKNOWN_NAME], 1) == [] and not a.allowed and not a.intruded
    assert a.observe([], 1) == [] and not a.allowed and not a.intruded
    assert len(a.observe(['/servo'], 1)) == 1 and a.allowed


def test_the_commander_leaving_ends_the_intrusion_but_not_the_refusal():
    """If the entitled node leaves with the intruder still there, the topic stays refused; when
    only an intruder leaves but the entitled node is gone too, nothing is allowed either."""
    a = Authority('/joint_torques', '/servo')
    a.observe(['/servo'], 1)
    a.observe(['/servo', '/rogue'], 2)
    assert not a.observe(['/rogue'], 1)  # same intruder: nothing new to say
    assert not a.allowed
    lines = a.observe([], 0)
    assert lines[0][0] == 'info' and 'waiting for /servo' in lines[0][1]
    assert not a.allowed and not a.intruded


def test_fully_qualified_names():
    """Root namespace, a nested namespace, and the graph's placeholders for unknown nodes."""
    assert fully_qualified('/', 'servo') == '/servo'
    assert fully_qualified('/robot', 'servo') == '/robot/servo'
    assert fully_qualified('/robot/', 'servo') == '/robot/servo'
    assert fully_qualified('_NODE_NAMESPACE_UNKNOWN_', '_NODE_NAME_UNKNOWN_') == UNKNOWN_NAME


@pytest.mark.parametrize('bad', ['servo', '', '/', '/9servo', '/ser vo', '//servo', None, 3])
def test_a_node_name_parameter_must_be_fully_qualified(bad):
    """'servo' (relative), empty, a digit first, a space, an empty part, not a string: refused
    with what is expected."""
    with pytest.raises(ValueError, match='expected a fully qualified node name'):
        check_node_name('commander', bad)
    assert check_node_name('commander', '/robot/servo_2') == '/robot/servo_2'


def test_the_entitled_writer_back_unnamed_is_known_by_its_gid():
    """After a lost lease the graph lists the entitled node's writer again without its name:
    the GID it was allowed with makes it the entitled node (allowed, the line says it came
    back); an unnamed publisher of another GID is still refused."""
    a = Authority('/osc/dynamics', '/parameter')
    a.observe(['/parameter'], 1, gids=['g1'])
    assert a.allowed and a.writers == {'g1'}
    gone = a.observe([], 0, gids=[])  # its participant dropped
    assert gone == [('info', '/osc/dynamics: /parameter is gone from the graph (no publisher: '
                             'waiting for /parameter)')] and not a.allowed
    assert a.observe([], 0, gids=[]) == []  # said once
    lines = a.observe([UNKNOWN_NAME], 1, gids=['g1'])
    assert a.allowed and lines == [('info', '/osc/dynamics: /parameter is the one publisher '
                                            'again (its writer came back; the graph no longer '
                                            'names it): accepting its messages')]
    assert a.observe([UNKNOWN_NAME], 1, gids=['g1']) == [] and a.allowed
    b = Authority('/osc/dynamics', '/parameter')
    b.observe(['/parameter'], 1, gids=['g1'])
    b.observe([], 0, gids=[])
    assert b.observe([UNKNOWN_NAME], 1, gids=['g2']) == [] and not b.allowed


def test_a_writer_known_by_its_gid_beside_another_is_still_refused():
    """The recognised writer beside a named intruder, or beside a second unnamed one: refused,
    as the named entitled node would be."""
    a = Authority('/joint_torques', '/servo')
    a.observe(['/servo'], 1, gids=['s1'])
    lines = a.observe([UNKNOWN_NAME, '/rogue'], 2, gids=['s1', 'r1'])
    assert not a.allowed and a.verdict.intruders == ('/rogue',) and '/rogue' in lines[0][1]
    assert not a.observe([UNKNOWN_NAME, UNKNOWN_NAME], 2, gids=['s1', 'x'])
    assert not a.allowed and a.verdict.intruders == (UNKNOWN_NAME,)


def test_a_restarted_node_replaces_the_gid_it_is_known_by():
    """A restart is a new participant: allowed by its name, its GID is remembered and the old
    one no longer is (a writer of the old GID coming back unnamed is refused)."""
    a = Authority('/joint_torques', '/servo')
    a.observe(['/servo'], 1, gids=['old'])
    a.observe(['/servo', '/servo'], 2, gids=['old', 'new'])  # the dead one's lease runs
    assert not a.allowed and a.writers == {'old'}
    a.observe(['/servo'], 1, gids=['new'])
    assert a.allowed and a.writers == {'new'}
    a.observe([UNKNOWN_NAME], 1, gids=['old'])
    assert not a.allowed


def test_observations_without_gids_remember_nothing():
    """Names alone (a caller without GIDs) judge as before and remember no writer."""
    a = Authority('/joint_torques', '/servo')
    a.observe(['/servo'], 1)
    assert a.allowed and a.writers == frozenset()
    a.observe([UNKNOWN_NAME], 1)
    assert not a.allowed
