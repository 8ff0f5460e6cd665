"""Obstacles as data (puma_osc.core.obstacle_set): the marker semantics of /osc/obstacles, bad
markers refused whole, lifetimes and stamps, experiment entries and the mover."""

import math

import numpy as np
import pytest

from puma_osc.core.errors import InvalidInputError
from puma_osc.core.obstacle_set import (
    ADD,
    CUBE,
    CYLINDER,
    DELETE,
    DELETEALL,
    MAX_OBSTACLES,
    SPHERE,
    MarkerData,
    ObstacleMover,
    ObstacleSet,
    clear_of_obstacles,
    marker_for,
    markers_from_config,
)

pytestmark = pytest.mark.pure

MS = 1_000_000


def sphere(i, x=0.5, r=0.05, ns='', **kw):
    return MarkerData(ns, i, SPHERE, ADD, position=(x, 0.0, 0.7), scale=(2 * r,) * 3, **kw)


def test_add_modify_delete_and_deleteall():
    """ADD puts a solid under (ns, id), a second ADD of the key replaces it (MODIFY), DELETE
    removes one key, DELETEALL with a namespace only that namespace, without one all."""
    s = ObstacleSet()
    s.receive([sphere(1), sphere(2, ns='a'), sphere(3, ns='a'),
               MarkerData('', 4, CUBE, ADD, position=(0, 0, 1), scale=(0.1, 0.2, 0.3))], 0)
    assert len(s) == 4
    s.receive([sphere(1, x=0.6)], 0)
    assert len(s) == 4 and s.obstacles[('', 1)].center[0] == 0.6
    s.receive([MarkerData('', 4, CUBE, DELETE)], 0)
    assert ('', 4) not in s.obstacles
    s.receive([MarkerData('a', 0, SPHERE, DELETEALL)], 0)
    assert list(s.obstacles) == [('', 1)]
    s.receive([MarkerData('', 0, SPHERE, DELETEALL)], 0)
    assert len(s) == 0


def test_sizes_from_scale():
    """A sphere's radius is half its scale, a cylinder's radius and half height half its x
    and z, a cube's half extents half its x, y, z; the quaternion becomes R."""
    s = ObstacleSet()
    c = 2 ** -0.5
    s.receive([sphere(1, r=0.04),
               MarkerData('', 2, CYLINDER, ADD, position=(0, 0, 0), orientation=(c, 0, 0, c),
                          scale=(0.1, 0.1, 0.4)),
               MarkerData('', 3, CUBE, ADD, scale=(0.1, 0.2, 0.3))], 0)
    o = s.obstacles
    assert o[('', 1)].size == (0.04,)
    assert o[('', 2)].size == (0.05, 0.2)
    np.testing.assert_allclose(o[('', 2)].R @ [0, 0, 1], [0, -1, 0], atol=1e-12)
    assert o[('', 3)].size == (0.05, 0.1, 0.15)
    assert marker_for(o[('', 3)]).scale == pytest.approx((0.1, 0.2, 0.3))


@pytest.mark.parametrize('bad, words', [
    (dict(position=(math.nan, 0, 0)), 'pose is not finite'),
    (dict(orientation=(0, 0, 0, math.inf)), 'pose is not finite'),
    (dict(scale=(0.1, 0.1, 0.0)), 'scale > 0'),
    (dict(scale=(0.1, 0.1, -0.1)), 'scale > 0'),
    (dict(scale=(0.1, 0.1, math.nan)), 'scale > 0'),
    (dict(scale=(0.1, 0.1, 0.2)), 'x = y = z'),
    (dict(frame_id='world'), 'frame_id must be base_link'),
    (dict(type=0), 'is not SPHERE'),
    (dict(orientation=(0, 0, 0, 0.9)), 'norm 1'),
    (dict(action=1), 'action 1'),
    (dict(lifetime_ns=-1), 'lifetime'),
])
def test_a_bad_marker_refuses_the_whole_message(bad, words):
    """One bad marker refuses the whole message, names the marker and says what is wrong;
    the set in force stays as it was."""
    s = ObstacleSet()
    s.receive([sphere(1)], 0)
    fields = dict(ns='', id=7, type=SPHERE, action=ADD, position=(0.4, 0, 0.8),
                  scale=(0.1, 0.1, 0.1))
    fields.update(bad)
    version = s.version
    with pytest.raises(InvalidInputError, match=words) as e:
        s.receive([sphere(2), MarkerData(**fields)], 0)
    assert 'marker 7' in str(e.value)
    assert list(s.obstacles) == [('', 1)] and s.version == version


def test_too_many_obstacles_are_refused():
    """A message that would make more than MAX_OBSTACLES obstacles is refused whole."""
    s = ObstacleSet()
    s.receive([sphere(i) for i in range(MAX_OBSTACLES)], 0)
    with pytest.raises(InvalidInputError, match='at most'):
        s.receive([sphere(MAX_OBSTACLES)], 0)
    assert len(s) == MAX_OBSTACLES


def test_lifetime_counts_from_the_stamp_or_the_receipt():
    """An obstacle with a lifetime is removed once stamp + lifetime has passed; stamp 0 means
    the receipt time."""
    s = ObstacleSet()
    s.receive([sphere(1, lifetime_ns=100 * MS), sphere(2, lifetime_ns=50 * MS,
                                                        stamp_ns=20 * MS)], 30 * MS)
    assert s.due(69 * MS) is False
    assert s.due(70 * MS)
    assert s.advance(70 * MS) and list(s.obstacles) == [('', 1)]
    assert not s.advance(129 * MS)
    assert s.advance(130 * MS) and len(s) == 0


def test_a_later_stamp_waits_for_its_time():
    """A marker stamped later than now is held until the node's clock reaches its stamp,
    in stamp order; one stamped now or earlier applies at once."""
    s = ObstacleSet()
    assert s.receive([sphere(1, x=0.7, stamp_ns=40 * MS)], 0) == 0
    assert s.receive([sphere(1, x=0.6, stamp_ns=20 * MS)], 0) == 0
    assert len(s) == 0 and s.pending == 2
    s.advance(20 * MS)
    assert s.obstacles[('', 1)].center[0] == 0.6
    s.advance(45 * MS)
    assert s.obstacles[('', 1)].center[0] == 0.7 and s.pending == 0


def test_goal_near_an_obstacle_is_refused():
    """A point inside an obstacle or within the margin is refused, with the distance; one
    beyond it is not."""
    s = ObstacleSet()
    s.receive([sphere(1, x=0.5, r=0.05)], 0)
    with pytest.raises(InvalidInputError, match='inside obstacle 1'):
        clear_of_obstacles(s.ordered(), [0.52, 0.0, 0.7], 0.05)
    with pytest.raises(InvalidInputError, match='30.0 mm from obstacle 1'):
        clear_of_obstacles(s.ordered(), [0.58, 0.0, 0.7], 0.05)
    clear_of_obstacles(s.ordered(), [0.61, 0.0, 0.7], 0.05)


def test_experiment_entries():
    """Experiment entries become ADD markers (sphere, cylinder with rpy, box), a velocity is
    kept, and a bad entry is named."""
    out = markers_from_config([
        {'id': 1, 'type': 'sphere', 'position': [0.7, -0.15, 0.73], 'radius': 0.05},
        {'id': 2, 'type': 'cylinder', 'position': [0, 0, 1], 'radius': 0.02, 'height': 0.3,
         'rpy': [math.pi / 2, 0, 0], 'velocity': [0, 0.1, 0]},
        {'id': 3, 'type': 'box', 'position': [0, 0, 1], 'size': [0.1, 0.2, 0.3]}])
    assert [m.type for m, _ in out] == [SPHERE, CYLINDER, CUBE]
    assert out[0][0].scale == (0.1, 0.1, 0.1) and out[0][1] is None
    assert out[1][1] == (0.0, 0.1, 0.0)
    s = ObstacleSet()
    s.receive([m for m, _ in out], 0)
    np.testing.assert_allclose(s.obstacles[('experiment', 2)].R @ [0, 0, 1], [0, -1, 0],
                               atol=1e-12)
    with pytest.raises(InvalidInputError, match=r'obstacles\[0\]: radius'):
        markers_from_config([{'id': 1, 'type': 'sphere', 'position': [0, 0, 0]}])
    with pytest.raises(InvalidInputError, match='unknown key'):
        markers_from_config([{'id': 1, 'type': 'sphere', 'position': [0, 0, 0],
                              'radius': 0.1, 'colour': 'red'}])


def test_mover_sends_whole_sets_ahead_of_their_stamps():
    """The mover's message k holds every obstacle, the moving one at p + v k T, stamped
    t0 + k T; due(now) sends those with stamps up to now + lead, each once."""
    entries = markers_from_config([
        {'id': 1, 'type': 'sphere', 'position': [0.7, -0.25, 0.73], 'radius': 0.05,
         'velocity': [0.0, 0.1, 0.0]},
        {'id': 2, 'type': 'sphere', 'position': [0.3, 0.0, 0.5], 'radius': 0.05}])
    mover = ObstacleMover(entries, 20 * MS, 100 * MS)
    assert mover.due(0) == []  # not started
    mover.start(1000 * MS)
    first = mover.due(1000 * MS)
    assert [m[0].stamp_ns for m in first] == [(1000 + 20 * k) * MS for k in range(6)]
    assert first[5][0].position[1] == pytest.approx(-0.25 + 0.1 * 0.1)
    assert first[5][1].position == (0.3, 0.0, 0.5)
    assert mover.due(1010 * MS) == []
    assert [m[0].stamp_ns for m in mover.due(1020 * MS)] == [1120 * MS]
