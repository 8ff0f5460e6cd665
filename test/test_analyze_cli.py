"""``analyze`` on bags written here as the nodes would write them: CSV, metrics.json, figures."""

import csv
import json
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer

from puma_osc.analysis import metrics as analysis
from puma_osc.ros.bag import jazzy_typestore
from puma_osc.ros.osc_msgs import STATE_AXIS_FIELDS, encode_dynamics, encode_state

pytestmark = pytest.mark.pure

TS = jazzy_typestore()
ANALYZE = [sys.executable, '-m', 'puma_osc.analysis.analyze']
M = 3  # planar
T0 = 5_000_000_000  # [ns] stamp of the first servo tick
TICK = 10_000_000  # [ns] servo period
PRE = 5  # ticks before the goal (3 waiting for dynamics, 2 holding the start pose)
N = 100  # ticks of the goal
K_ARRIVE = 60  # tick at which the path reaches the goal
START = np.array([0.671, 0.879])
GOAL = np.array([0.671, 0.579])
V_MAX = 0.381
LATENCY_NS = 2_000_000
SLOW_LATENCY_NS = 10_000_000  # one /joint_torques message is late


def to_rosbags(msg):
    """A std_msgs/Float64MultiArray of rclpy (what the nodes publish) as a rosbags message."""
    t = TS.types
    dims = [t['std_msgs/msg/MultiArrayDimension'](label=d.label, size=d.size, stride=d.stride)
            for d in msg.layout.dim]
    return t['std_msgs/msg/Float64MultiArray'](
        layout=t['std_msgs/msg/MultiArrayLayout'](dim=dims, data_offset=0),
        data=np.asarray(msg.data, dtype=np.float64))


def joint_torques(stamp_ns: int, effort):
    t = TS.types
    return t['sensor_msgs/msg/JointState'](
        header=t['std_msgs/msg/Header'](
            stamp=t['builtin_interfaces/msg/Time'](sec=stamp_ns // 10**9,
                                                   nanosec=stamp_ns % 10**9), frame_id=''),
        name=[f'joint_{i}' for i in range(1, 7)], position=np.zeros(0), velocity=np.zeros(0),
        effort=np.asarray(effort, dtype=np.float64))


def tick_fields(k: int, controller: str, bow: float) -> dict:
    """The /osc/state record of tick k (k < 0: before the goal), with known metrics.

    The goal ticks k = 0..99: the task point goes straight down 5 mm per tick, bowed sideways
    by ``bow`` sin(pi k / 60), reaches the goal's height at k = 60, dips 0.5 mm past it
    (k = 60..64) and rests 0.2 mm above it. xdot_Z = -0.38 m/s with nu = 0.5 for k = 0..49
    (k = 0: -0.2). Sliding: s_Z = 0.381, 0.2, then 0.05 inside phi = 0.1, one excursion to
    0.13 at k = 70. tau_2 alternates 10 / 12 N m, tau_3 = -30 N m; joints clipped at k < 10.
    """
    z = np.zeros(M)
    x = np.array([START[0], START[1], 0.0])
    xdot, nu, s, phi = z.copy(), np.ones(M), z.copy(), z.copy()
    status, goal_seq = (3.0 if k < -2 else 0.0), 0.0
    x_goal = x.copy()
    tau = np.array([0.0, 50.0, -50.0, 0.0, 0.0, 0.0])  # before the goal: ignored by metrics
    sat = 0.0
    if k >= 0:
        goal_seq = 1.0
        x_goal = np.array([GOAL[0], GOAL[1], 0.0])
        if k < K_ARRIVE:
            x[0] += bow * np.sin(np.pi * k / K_ARRIVE)
            x[1] = START[1] - 0.005 * k
        elif k < K_ARRIVE + 5:
            x[1] = GOAL[1] - 0.0005
        else:
            x[1] = GOAL[1] + 0.0002
        if k < 50:
            xdot[1] = -0.2 if k == 0 else -0.38
            if controller != 'pd':
                nu[:2] = 0.5
        if controller == 'sliding':
            phi[:] = 0.1
            s[1] = {0: 0.381, 1: 0.2}.get(k, 0.05 if k != 70 else 0.13)
        tau = np.array([0.0, 12.0 if k % 2 else 10.0, -30.0, 0.0, 0.0, 0.0])
        sat = 1.0 if k < 10 else 0.0
    x_tilde = x - x_goal
    sig = {name: np.full(M, 0.1 * (i + 1)) for i, name in enumerate(STATE_AXIS_FIELDS)}
    sig.update(x=x, xdot=xdot, x_goal=x_goal, x_tilde=x_tilde, nu=nu, s=s, phi=phi)
    if controller == 'pd':
        sig.update(nu_dot=z, k=z, k_d=z, u_hat=z, u_r=z, u_L=z)
    return dict(sig, stamp=T0 + (PRE + k) * TICK, tau=tau, dynamics_age=0.004 + 1e-4 * (k % 3),
                status=status, goal_seq=goal_seq, cond=5.0, saturated=sat)


def write_run_bag(path: Path, controller='sliding', bow=0.002, run_json=None,
                  storage=StoragePlugin.MCAP) -> Path:
    """A bag of one run: /osc/state per tick, /joint_torques per tracking tick, /osc/dynamics
    at 50 Hz, a goal status; serialized with the Jazzy typestore as ``record`` stores them."""
    f64 = 'std_msgs/msg/Float64MultiArray'
    with Writer(path, version=9, storage_plugin=storage) as w:
        state = w.add_connection('/osc/state', f64, typestore=TS)
        dyn = w.add_connection('/osc/dynamics', f64, typestore=TS)
        torq = w.add_connection('/joint_torques', 'sensor_msgs/msg/JointState', typestore=TS)
        status = w.add_connection('/osc/goal_status', 'std_msgs/msg/String', typestore=TS)
        for k in range(-PRE, N):
            stamp = T0 + (PRE + k) * TICK
            if (stamp - T0) % (2 * TICK) == 0:
                d = encode_dynamics(stamp, np.zeros(6), np.zeros(M), np.eye(M),
                                    np.zeros(M * M * (M + 1) // 2), np.zeros(M), 5.0)
                w.write(dyn, stamp + 3_000_000, TS.serialize_cdr(to_rosbags(d), f64))
            fields = tick_fields(k, controller, bow)
            if k == 0:
                text = json.dumps({'stamp_ns': stamp - 1, 'accepted': True, 'reason': '',
                                   'goal': [GOAL[0], GOAL[1], 0.0], 'goal_seq': 1})
                w.write(status, stamp - 1, TS.serialize_cdr(TS.types['std_msgs/msg/String'](
                    data=text), 'std_msgs/msg/String'))
            if fields['status'] == 0.0:
                late = SLOW_LATENCY_NS if k == 40 else LATENCY_NS
                w.write(torq, stamp + late, TS.serialize_cdr(
                    joint_torques(stamp, fields['tau']), 'sensor_msgs/msg/JointState'))
            w.write(state, stamp + 1_000_000,
                    TS.serialize_cdr(to_rosbags(encode_state(fields)), f64))
    if run_json is not None:
        (path / 'run.json').write_text(json.dumps(run_json))
    return path


def run(*args, cwd=None):
    return subprocess.run(ANALYZE + [str(a) for a in args], capture_output=True, text=True,
                          timeout=300, cwd=cwd)


def expected_columns():
    cols = ['t']
    for i in range(M):  # axis by axis, with the nudot uhat used
        cols += [f'{name}_{i}' for name in ('x', 'xdot', 'x_tilde', 'nu', 'nu_dot',
                                            'nu_dot_used', 's', 'phi', 'k', 'k_d', 'u_hat',
                                            'u_r', 'u_L', 'u', 'F')]
    return cols + [f'tau_{j}' for j in range(6)] + ['dynamics_age']


@pytest.fixture(scope='module')
def sliding_run(tmp_path_factory):
    """analyze on one sliding bag with a run.json: (result, out dir, csv path)."""
    tmp = tmp_path_factory.mktemp('sliding')
    bag = write_run_bag(tmp / 'sliding', run_json={'controller': 'sliding',
                                                   'mode': 'realtime', 'vmax_mps': V_MAX})
    out, csv_file = tmp / 'out', tmp / 'servo.csv'
    return run(bag, '--out', out, '--csv', csv_file), out, csv_file


def test_csv_has_the_documented_columns_and_one_row_per_tick(sliding_run):
    """The CSV header is exactly t, the per-axis fields, tau_0..5, dynamics_age; one row per
    /osc/state message; t is 0 at the goal's first tick, from the stamps."""
    r, _, csv_file = sliding_run
    assert r.returncode == 0, r.stderr
    with csv_file.open() as f:
        rows = list(csv.reader(f))
    assert rows[0] == expected_columns()
    body = np.array(rows[1:], dtype=float)
    assert body.shape == (PRE + N, len(expected_columns()))
    col = {name: i for i, name in enumerate(rows[0])}
    assert np.allclose(body[:, col['t']], (np.arange(PRE + N) - PRE) * 0.01, atol=1e-12)
    k = PRE + 30
    assert body[k, col['x_0']] == pytest.approx(START[0] + 0.002)
    assert body[k, col['tau_1']] == 10.0 and body[k, col['tau_2']] == -30.0
    assert body[k, col['dynamics_age']] == pytest.approx(0.004)
    assert body[PRE, col['s_1']] == pytest.approx(0.381)


def test_metrics_json_has_the_documented_keys_and_values(sliding_run):
    """metrics.json is {"runs": [one object]} with every METRIC_KEYS entry and the values the
    hand-made run was built to give."""
    r, out, _ = sliding_run
    assert r.returncode == 0, r.stderr
    doc = json.loads((out / 'metrics.json').read_text())
    assert list(doc) == ['runs'] and len(doc['runs']) == 1
    m = doc['runs'][0]
    assert tuple(m) == analysis.METRIC_KEYS + ('goals',)
    assert m['controller'] == 'sliding' and m['mode'] == 'realtime'
    assert m['metadata_from'] == {'controller': 'run.json', 'mode': 'run.json',
                                  'vmax_mps': 'run.json'}
    assert m['label'] == 'sliding' and m['coords'] == 'planar'
    assert m['ticks'] == N and m['hold_ticks'] == 0 and m['goal_seq'] == 1
    assert m['goal_start_in_bag'] is True
    assert m['duration_s'] == pytest.approx(0.99)
    assert m['path_deviation_max_m'] == pytest.approx(0.002)
    assert m['overshoot_m'] == pytest.approx(0.0005)
    assert m['cruise_speed_mps'] == pytest.approx(0.38)
    assert m['vmax_mps'] == V_MAX
    assert m['cruise_speed_ratio'] == pytest.approx(0.38 / V_MAX)
    assert m['boundary_layer_entry_s'] == pytest.approx(0.02)
    assert m['starts_outside_boundary_layer'] is True
    assert m['stays_in_boundary_layer_after_entry'] is False
    assert m['boundary_layer_excursion_max'][1] == pytest.approx(0.03)
    assert m['max_abs_s_after_entry'][1] == pytest.approx(0.13)
    assert m['final_error_m'] == pytest.approx(0.0002)
    assert m['settle_time_s'] == pytest.approx(0.60)
    assert m['peak_torque_nm'] == [0.0, 12.0, 30.0, 0.0, 0.0, 0.0]
    assert m['saturation_fraction'] == pytest.approx(0.10)
    assert m['torque_total_variation_nm_per_s'] == pytest.approx(99 * 2.0 / 0.99)
    assert m['servo_rate_hz'] == pytest.approx(100.0)
    assert m['parameter_rate_hz'] == pytest.approx(50.0)
    assert m['latency_p50_ms'] == pytest.approx(2.0)
    # one late message among the 102 answers (2 ticks before the goal + 100): numpy's p99
    lat = [LATENCY_NS * 1e-6] * 101 + [SLOW_LATENCY_NS * 1e-6]
    assert m['latency_p99_ms'] == pytest.approx(np.percentile(lat, 99))
    assert m['max_dynamics_age_s'] == pytest.approx(0.0042)


def test_table_is_printed(sliding_run):
    """The metrics table goes to stdout with one column per run."""
    r, _, _ = sliding_run
    assert 'path_deviation_max_m' in r.stdout and 'sliding' in r.stdout.splitlines()[0]


def is_png(path: Path) -> bool:
    return path.is_file() and path.stat().st_size > 1000 and \
        path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_figures_are_written_as_png(sliding_run):
    """Every figure of plots.FIGURES but the spatial one is a non-empty PNG in --out."""
    r, out, _ = sliding_run
    assert r.returncode == 0, r.stderr
    from puma_osc.analysis.plots import FIGURES
    for name in FIGURES:
        if name == 'trajectory_planes.png':  # spatial runs only
            assert not (out / name).exists()
            continue
        assert is_png(out / name), name


def test_two_runs_share_the_figures_and_get_one_csv_each(tmp_path):
    """A sliding and a PD bag: metrics for both (PD's sliding metrics null, controller taken
    from the data), CSV files named by label, figures written."""
    slide = write_run_bag(tmp_path / 'a', run_json={'controller': 'sliding', 'vmax_mps': V_MAX})
    pd = write_run_bag(tmp_path / 'b', controller='pd', bow=0.02)
    out = tmp_path / 'out'
    r = run(slide, pd, '--out', out, '--csv', tmp_path / 'servo.csv', '--mode', 'lockstep')
    assert r.returncode == 0, r.stderr
    runs = json.loads((out / 'metrics.json').read_text())['runs']
    assert [x['label'] for x in runs] == ['sliding', 'pd']
    assert [x['mode'] for x in runs] == ['lockstep', 'lockstep']
    p = runs[1]
    assert p['controller'] == 'pd' and p['metadata_from']['controller'] == 'data'
    assert p['cruise_speed_mps'] is None and p['boundary_layer_entry_s'] is None
    assert p['path_deviation_max_m'] == pytest.approx(0.02)
    for label in ('sliding', 'pd'):
        with (tmp_path / f'servo-{label}.csv').open() as f:
            assert sum(1 for _ in f) == PRE + N + 1
    assert is_png(out / 'trajectory.png') and is_png(out / 'sliding_surface.png')


def test_run_file_beside_the_bag_as_bringup_writes_it(tmp_path):
    """bags/pd.run.json beside bags/pd/ gives the controller, mode and V_max; extra keys are
    ignored; main() returns the exit code to a caller in the same process."""
    bags = tmp_path / 'bags'
    bags.mkdir()
    bag = write_run_bag(bags / 'pd', controller='pd', bow=0.02)
    (bags / 'pd.run.json').write_text(json.dumps({'controller': 'pd', 'mode': 'lockstep',
                                                  'vmax_mps': 0.3, 'arrived': True,
                                                  'bag': str(bag)}))
    from puma_osc.analysis import analyze
    out = tmp_path / 'out'
    assert analyze.main([str(bag), '--out', str(out), '--no-figures']) == 0
    m = json.loads((out / 'metrics.json').read_text())['runs'][0]
    assert (m['controller'], m['mode'], m['vmax_mps']) == ('pd', 'lockstep', 0.3)
    assert m['metadata_from'] == {'controller': 'run.json', 'mode': 'run.json',
                                  'vmax_mps': 'run.json'}


def test_labels_and_no_figures(tmp_path):
    """--label names the run; --no-figures writes metrics.json and no PNG; sqlite3 bags work."""
    bag = write_run_bag(tmp_path / 'run', storage=StoragePlugin.SQLITE3)
    out = tmp_path / 'out'
    r = run(bag, '--out', out, '--label', 'mine', '--no-figures', '--vmax', '0.381')
    assert r.returncode == 0, r.stderr
    m = json.loads((out / 'metrics.json').read_text())['runs'][0]
    assert m['label'] == 'mine' and m['controller'] == 'sliding' and m['vmax_mps'] == 0.381
    assert m['mode'] == 'realtime' and m['metadata_from']['mode'] == 'data'
    assert not list(out.glob('*.png'))


def test_runs_of_the_same_controller_get_distinct_labels(tmp_path):
    """Two unlabelled sliding bags are labelled sliding-<bag name>, and their CSVs differ."""
    a, b = write_run_bag(tmp_path / 'a'), write_run_bag(tmp_path / 'b')
    out = tmp_path / 'out'
    r = run(a, b, '--out', out, '--no-figures', '--csv', tmp_path / 'x.csv')
    assert r.returncode == 0, r.stderr
    runs = json.loads((out / 'metrics.json').read_text())['runs']
    assert [x['label'] for x in runs] == ['sliding-a', 'sliding-b']
    assert (tmp_path / 'x-sliding-a.csv').is_file() and (tmp_path / 'x-sliding-b.csv').is_file()


def test_missing_or_empty_bag_is_a_clear_error(tmp_path):
    """A path that does not exist, an empty directory, and a bag without /osc/state each exit
    non-zero with a message naming the problem."""
    r = run(tmp_path / 'nope', '--out', tmp_path)
    assert r.returncode != 0 and 'no such bag' in r.stderr
    (tmp_path / 'empty').mkdir()
    r = run(tmp_path / 'empty', '--out', tmp_path)
    assert r.returncode != 0 and 'cannot open the bag' in r.stderr
    with Writer(tmp_path / 'nostate', version=9, storage_plugin=StoragePlugin.MCAP) as w:
        w.add_connection('/osc/state', 'std_msgs/msg/Float64MultiArray', typestore=TS)
    r = run(tmp_path / 'nostate', '--out', tmp_path)
    assert r.returncode != 0 and 'no /osc/state messages' in r.stderr
    assert 'Traceback' not in r.stderr


def test_wrong_number_of_labels_is_rejected(tmp_path):
    """Two labels for one bag: exit non-zero, the message says one per bag."""
    bag = write_run_bag(tmp_path / 'run')
    r = run(bag, '--out', tmp_path, '--label', 'a', 'b', '--no-figures')
    assert r.returncode != 0 and 'one per bag' in r.stderr


def test_each_fidelity_target_gets_a_verdict_and_check_exits_3_on_a_miss(sliding_run,
                                                                         tmp_path):
    """After the table: a PASS, MISS or MISSING line per target of the sliding run; the exit
    code is 0 without --check, and with it 3 exactly when a line is not PASS."""
    r, _, _ = sliding_run
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    start = lines.index('fidelity targets of the paper experiment, sliding:')
    verdicts = [s.split()[0] for s in lines[start + 1:start + 8]]
    assert len(verdicts) == 7 and set(verdicts) <= {'PASS', 'MISS', 'MISSING'}, lines[start:]
    bag = write_run_bag(tmp_path / 'again', run_json={'controller': 'sliding',
                                                      'mode': 'realtime', 'vmax_mps': V_MAX})
    checked = run(bag, '--out', tmp_path / 'out', '--no-figures', '--check')
    assert checked.returncode == (0 if set(verdicts) == {'PASS'} else 3), checked.stdout
