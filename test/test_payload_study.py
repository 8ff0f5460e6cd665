"""The pick-up experiment's pure parts: a goal's ``before`` checked before anything starts,
typed as the node declared, the study's targets and its experiment."""

import numpy as np
import pytest
from rcl_interfaces.msg import ParameterType

from puma_osc.experiment import bringup
from puma_osc.experiment.bringup import BringupError, goal_actions, typed_parameter
from puma_osc.studies import payload

pytestmark = pytest.mark.pure

GOAL = {'xyz': [0.6709662599, -0.15005, 0.8790197058], 'pitch': 1.5707963267948966}


def test_before_is_split_off_each_goal():
    """Each goal comes back without its before, and the before as given."""
    before = {'sim': {'payload_attached_com': [0, 0, 0], 'payload_attached_mass': 2.0}}
    out = goal_actions([dict(GOAL), {**GOAL, 'before': before}])
    assert out == [(GOAL, {}), (GOAL, before)]


@pytest.mark.parametrize('before, says', [
    ({'simulator': {'payload_attached_mass': 2.0}}, "unknown node 'simulator'"),
    ([{'sim': {'payload_attached_mass': 2.0}}], 'before: expected a mapping'),
    ('sim', 'before: expected a mapping'),
    ({'sim': {}}, 'sim: expected a non-empty mapping'),
    ({'sim': [2.0]}, 'sim: expected a non-empty mapping'),
    ({'sim': {'payload_attached_mass': None}}, 'sim: expected a non-empty mapping'),
])
def test_a_bad_before_is_refused_saying_what_is_wrong(before, says):
    """A before that is not {known node: {name: value}} is a BringupError naming the goal."""
    with pytest.raises(BringupError, match='goal 2: ') as err:
        goal_actions([dict(GOAL), {**GOAL, 'before': before}])
    assert says in str(err.value)


def test_a_goal_that_is_not_a_mapping_is_refused():
    """A goal given as a list is refused with its number."""
    with pytest.raises(BringupError, match='goal 1: expected a mapping'):
        goal_actions([[0.6, -0.15, 0.8]])


def test_bringup_refuses_a_bad_before_before_starting_anything(tmp_path, capsys):
    """bringup exits with bad input and creates no output folder for a malformed before."""
    exp = tmp_path / 'bad.yaml'
    exp.write_text('goals:\n  - {xyz: [0.67, -0.15, 0.58], pitch: 1.5707963267948966,\n'
                   '     before: {robot: {payload_attached_mass: 2.0}}}\n')
    out = tmp_path / 'out'
    code = bringup.main(['--experiment', str(exp), '--mode', 'lockstep', '--out', str(out)])
    assert code == bringup.EXIT_BAD_INPUT
    assert not out.exists()
    assert "unknown node 'robot'" in capsys.readouterr().err


def test_values_take_the_type_the_node_declared():
    """An integer becomes a double (and an integer array a double array) where declared so;
    a parameter the node does not have, or a value of another kind, is refused."""
    p = typed_parameter('payload_attached_mass', ParameterType.PARAMETER_DOUBLE, 2)
    assert p.value == 2.0 and isinstance(p.value, float)
    com = typed_parameter('payload_attached_com', ParameterType.PARAMETER_DOUBLE_ARRAY,
                          [0, 0, 0.05])
    assert list(com.value) == [0.0, 0.0, 0.05]
    assert all(isinstance(v, float) for v in com.value)
    with pytest.raises(BringupError, match="no parameter 'nope'"):
        typed_parameter('nope', ParameterType.PARAMETER_NOT_SET, 1.0)
    with pytest.raises(BringupError, match='payload_attached_mass'):
        typed_parameter('payload_attached_mass', ParameterType.PARAMETER_DOUBLE, 'heavy')


def test_the_payload_experiment_attaches_its_mass_before_the_move_up():
    """config/experiments/payload.yaml: three goals, the second attaches 2 kg and goes back
    to the paper's start point (0.30 m above the paper's goal)."""
    doc = bringup._load_yaml(bringup.resolve('experiment', 'payload'))
    paper = bringup._load_yaml(bringup.resolve('experiment', 'paper'))
    goals = goal_actions(doc['goals'])
    assert [bool(b) for _, b in goals] == [False, True, False]
    assert goals[0][0] == paper['goals'][0] == goals[2][0]
    up = np.array(goals[1][0]['xyz']) - np.array(paper['goals'][0]['xyz'])
    assert np.allclose(up, [0.0, 0.0, 0.30])
    assert payload.pickup_mass() == 2.0


def test_time_to_learn_counts_from_the_given_instant():
    """Within 5 % from t = 1.3 s to the end, counted from 1.0 s: 0.3 s; not within at the
    end: None."""
    t = np.arange(0.0, 3.0, 0.1)
    mass = np.where(t >= 1.3 - 1e-9, 2.0, 1.5)
    assert payload.time_to_learn(t, mass, 2.0, after_s=1.0) == pytest.approx(0.3)
    assert payload.time_to_learn(t, np.full_like(t, 1.5), 2.0, after_s=1.0) is None


def test_the_checks_say_met_and_missed_against_the_targets():
    """The baseline has no target; the noisy variant adds the path and final error checks."""
    m = {'learn_from_move_s': 0.1, 'next_path_deviation_m': 2e-3,
         'after_path_deviation_m': 1e-3, 'final_error_m': 0.1e-3}
    assert payload.checks('lockstep-adaptation-off', m) == []
    assert [ok for *_, ok in payload.checks('lockstep-adaptation-on', m)] == [True, False]
    assert [ok for *_, ok in payload.checks('lockstep-adaptation-on-noise', m)] == \
        [True, False, True, True]
    never = dict(m, learn_from_move_s=None)
    assert payload.checks('realtime-adaptation-on', never)[0][3] is False
