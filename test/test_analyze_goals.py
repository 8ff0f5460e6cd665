"""``analyze`` on the bags ``ros2 bag record`` writes (sqlite3 storage, the default, and MCAP),
and the goals it takes from a bag: every goal, its answer, its own metrics."""

import json
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from test_analyze_cli import GOAL, START, V_MAX, to_rosbags, write_run_bag
import yaml

from puma_osc.analysis import metrics as analysis
from puma_osc.ros import bag as rbag
from puma_osc.ros.bag import jazzy_typestore
from puma_osc.ros.osc_msgs import STATE_AXIS_FIELDS, encode_state

pytestmark = pytest.mark.pure

TS = jazzy_typestore()
ANALYZE = [sys.executable, '-m', 'puma_osc.analysis.analyze']
F64 = 'std_msgs/msg/Float64MultiArray'
TICK = 10_000_000  # [ns]
M = 3
# two goals, 0.30 m down then 0.10 m sideways, and a rejected one between them
LEGS = ((START, GOAL, 0.002), (GOAL, GOAL + np.array([0.10, 0.0]), 0.0005))
LEG_TICKS = 80  # ticks per goal: 40 moving, 40 resting at the goal
REJECTED_STAMP = 7_000_000_000


def run(*args):
    return subprocess.run(ANALYZE + [str(a) for a in args], capture_output=True, text=True,
                          timeout=300)


def _record(k: int, seq: int, start, goal, bow) -> dict:
    """Tick k of a leg: straight from start to goal in 40 ticks (bowed sideways by ``bow`` at
    mid-way), then at rest on it."""
    frac = min(k / 40.0, 1.0)
    p = start + frac * (goal - start)
    d = (goal - start) / np.linalg.norm(goal - start)
    p = p + bow * np.sin(np.pi * frac) * np.array([-d[1], d[0]])
    x = np.array([p[0], p[1], 1.5708])
    x_goal = np.array([goal[0], goal[1], 1.5708])
    sig = {name: np.zeros(M) for name in STATE_AXIS_FIELDS}
    speed = 0.0 if k >= 40 else np.linalg.norm(goal - start) / 0.40
    sig.update(x=x, x_goal=x_goal, x_tilde=x - x_goal, nu=np.ones(M),
               xdot=np.array([*(speed * (goal - start) / np.linalg.norm(goal - start)), 0.0]))
    return dict(sig, tau=np.zeros(6), dynamics_age=0.005, status=0.0, goal_seq=float(seq),
                cond=5.0, saturated=0.0)


def _string(text):
    return TS.serialize_cdr(TS.types['std_msgs/msg/String'](data=text), 'std_msgs/msg/String')


def _pose(stamp_ns, xyz):
    t = TS.types
    msg = t['geometry_msgs/msg/PoseStamped'](
        header=t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](
            sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id='base_link'),
        pose=t['geometry_msgs/msg/Pose'](
            position=t['geometry_msgs/msg/Point'](x=xyz[0], y=xyz[1], z=xyz[2]),
            orientation=t['geometry_msgs/msg/Quaternion'](x=0.0, y=0.7071068, z=0.0,
                                                          w=0.7071068)))
    return TS.serialize_cdr(msg, 'geometry_msgs/msg/PoseStamped')


def write_goals_bag(path: Path, storage=StoragePlugin.SQLITE3, goal_topics=True) -> Path:
    """Two accepted goals (the first sent twice with the same stamp, as a client re-sends it)
    and a rejected one between them, with /osc/state ticks for both."""
    with Writer(path, version=9, storage_plugin=storage) as w:
        state = w.add_connection('/osc/state', F64, typestore=TS)
        if goal_topics:
            goal = w.add_connection('/osc/goal', 'geometry_msgs/msg/PoseStamped', typestore=TS)
            status = w.add_connection('/osc/goal_status', 'std_msgs/msg/String', typestore=TS)
        t = 5_000_000_000
        for seq, (start, end, bow) in enumerate(LEGS, start=1):
            stamp = t - 1000
            if goal_topics:
                for resend in range(2 if seq == 1 else 1):
                    w.write(goal, stamp + resend, _pose(stamp, (end[0], -0.15, end[1])))
                w.write(status, stamp + 10, _string(json.dumps({
                    'stamp_ns': stamp, 'accepted': True, 'reason': '',
                    'goal': [end[0], end[1], 1.5708], 'goal_seq': seq})))
            for k in range(LEG_TICKS):
                fields = _record(k, seq, start, end, bow)
                w.write(state, t, TS.serialize_cdr(to_rosbags(encode_state(
                    dict(fields, stamp=t))), F64))
                t += TICK
            if seq == 1 and goal_topics:  # a goal the servo rejects, while it rests
                w.write(goal, t, _pose(REJECTED_STAMP, (2.67, -0.15, 0.6)))
                w.write(status, t + 10, _string(json.dumps({
                    'stamp_ns': REJECTED_STAMP, 'accepted': False,
                    'reason': 'goal: outside the reachable workspace', 'goal': None,
                    'goal_seq': 1})))
    return path


@pytest.mark.parametrize('storage', [StoragePlugin.SQLITE3, StoragePlugin.MCAP],
                         ids=['sqlite3', 'mcap'])
def test_a_bag_in_either_storage_of_ros2_bag_record_is_analysed(tmp_path, storage):
    """A rosbag2 bag in sqlite3 (ros2 bag record's default) or MCAP, written by rosbags, gives
    the same metrics as the other storage."""
    bag = write_run_bag(tmp_path / 'run', storage=storage,
                        run_json={'controller': 'sliding', 'vmax_mps': V_MAX})
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['storage_identifier'] == ('sqlite3' if storage == StoragePlugin.SQLITE3
                                          else 'mcap')
    r = run(bag, '--out', tmp_path / 'out', '--no-figures')
    assert r.returncode == 0, r.stderr
    (m,) = json.loads((tmp_path / 'out' / 'metrics.json').read_text())['runs']
    assert m['path_deviation_max_m'] == pytest.approx(0.002)
    assert m['final_error_m'] == pytest.approx(0.0002)
    assert m['parameter_rate_hz'] == pytest.approx(50.0)


def test_a_bare_db3_file_is_read(tmp_path):
    """The storage file of a sqlite3 bag alone (no metadata.yaml) is read as well."""
    bag = write_goals_bag(tmp_path / 'goals')
    (db3,) = bag.glob('*.db3')
    assert rbag.topic_counts(db3)['/osc/state'] == 2 * LEG_TICKS


@pytest.fixture(scope='module')
def goals_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('goals')
    bag = write_goals_bag(tmp / 'goals')
    r = run(bag, '--controller', 'velocity_pd', '--out', tmp / 'out', '--no-figures')
    assert r.returncode == 0, r.stderr
    (m,) = json.loads((tmp / 'out' / 'metrics.json').read_text())['runs']
    return m, r


def test_every_goal_of_the_bag_is_listed_once_with_its_answer(goals_run):
    """Three goals: the two accepted ones (the re-sent one once) and the rejected one with the
    servo's reason, in stamp order, each as sent."""
    m, _ = goals_run
    goals = m['goals']
    assert [g['stamp_ns'] for g in goals] == [5_000_000_000 - 1000, 5_800_000_000 - 1000,
                                              REJECTED_STAMP]
    first, second, rejected = goals
    assert first['recorded'] and first['answered'] and first['accepted']
    assert first['position'] == pytest.approx([GOAL[0], -0.15, GOAL[1]])
    assert second['goal_seq'] == 2 and second['accepted']
    assert rejected['accepted'] is False and 'reachable workspace' in rejected['reason']
    assert rejected['metrics'] is None


def test_each_accepted_goal_has_its_own_metrics(goals_run):
    """Per goal: start, goal, distance, deviation (the leg's own bow), arrival and timing on
    its own segment; the whole-run keys stay those of the last goal."""
    m, _ = goals_run
    first, second = (g['metrics'] for g in m['goals'][:2])
    assert tuple(first) == analysis.GOAL_METRIC_KEYS
    assert first['start_m'] == pytest.approx(START) and first['goal_m'] == pytest.approx(GOAL)
    assert first['distance_m'] == pytest.approx(0.30)
    assert first['path_deviation_max_m'] == pytest.approx(0.002)
    assert first['ticks'] == LEG_TICKS and first['t0_s'] == 0.0
    assert first['final_error_m'] == pytest.approx(0.0, abs=1e-12)
    assert second['start_m'] == pytest.approx(GOAL) and second['distance_m'] == \
        pytest.approx(0.10)
    assert second['path_deviation_max_m'] == pytest.approx(0.0005)
    assert second['t0_s'] == pytest.approx(LEG_TICKS * TICK * 1e-9)
    assert second['settle_time_s'] == pytest.approx(0.40, abs=0.011)
    assert m['goal_seq'] == 2 and m['path_deviation_max_m'] == \
        pytest.approx(second['path_deviation_max_m'])
    assert m['goal_start_in_bag'] is True


def test_a_bag_without_goal_topics_lists_the_goals_of_its_records(tmp_path):
    """Without /osc/goal and /osc/goal_status the goals come from goal_seq (stamp null)."""
    bag = write_goals_bag(tmp_path / 'nogoals', goal_topics=False)
    r = run(bag, '--controller', 'velocity_pd', '--out', tmp_path / 'out', '--no-figures')
    assert r.returncode == 0, r.stderr
    (m,) = json.loads((tmp_path / 'out' / 'metrics.json').read_text())['runs']
    assert [(g['stamp_ns'], g['goal_seq']) for g in m['goals']] == [(None, 1), (None, 2)]
    assert m['goals'][1]['metrics']['distance_m'] == pytest.approx(0.10)
