"""ESPRIT and DAPROC on separate emulated hosts (network namespaces, root only).

Each test runs ``python -m puma_osc.studies.two_hosts.run`` (which makes the hosts, runs bringup
across them, and tears everything down) and reads its OUT/metrics.json and bags. Where
namespaces cannot be made (not root, no iproute2) the tests skip and say why.
"""

import json
import os
from pathlib import Path
import signal
import subprocess
import sys

from graph import wait_for
import pytest

from puma_osc.core.status import Status
from puma_osc.ros import bag
from puma_osc.studies.two_hosts import link_metrics, netns
from puma_osc.studies.two_hosts.netplan import NetPlan

ROOT = Path(__file__).resolve().parents[1]
WHY = netns.unavailable()
pytestmark = [pytest.mark.root,
              pytest.mark.skipif(WHY is not None,
                                 reason=f'cannot make network namespaces: {WHY}')]


def _two_hosts(out: Path, *args, timeout=600) -> tuple:
    r = subprocess.run([sys.executable, '-m', 'puma_osc.studies.two_hosts.run', '--out', str(out),
                        *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout)
    doc = json.loads((out / 'metrics.json').read_text()) if (out / 'metrics.json').exists() \
        else None
    return r, doc


def _no_namespace_left():
    left = sorted(n for n in netns.existing() if n.startswith('osc'))
    mine = [n for n in left if n.split('-')[0][3:].isdigit()
            and not Path(f'/proc/{n.split("-")[0][3:]}').exists()]
    assert not mine, f'namespaces left behind: {mine}'


def test_the_split_graph_in_lockstep_arrives_with_a_complete_bag(tmp_path):
    """The paper's split (sim, parameter, servo on daproc; bringup and the recorder on
    esprit) in lockstep: the goal arrives, the fidelity targets of the sliding run are met,
    the bag on esprit holds every message from tick 0 with none missing, the machine's own
    interfaces saw no DDS frame, and no namespace is left."""
    r, doc = _two_hosts(tmp_path, '--layouts', 'paper', '--modes', 'lockstep',
                        '--controllers', 'sliding', '--cuts')
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    run = doc['runs'][0]
    assert run['hosts']['servo'] == 'daproc' and run['hosts']['record'] == 'esprit'
    assert run['run_status'] == 'ok' and run['arrived'] and run['bag_complete']
    assert all(c['published'] == c['recorded'] for c in run['messages'].values())
    assert doc['targets'][0]['all_met'], doc['targets']
    assert run['goal_round_trip_ms'] and run['dynamics_age_ms']['max'] <= 20.0
    exe = json.loads((tmp_path / 'paper-lockstep' / 'runs.json').read_text())['runs'][0]
    assert exe['executables']['sim'][:3] == ['ip', 'netns', 'exec']
    assert exe['executables']['record'][0] != 'ip'  # on esprit, where bringup runs
    cap = doc['capture']
    assert cap['machine_clean'] and cap['machine']['rtps'] == 0
    assert cap['switch']['paper']['rtps'] > 0  # the same capture sees DDS where it flows
    _no_namespace_left()


def test_a_cut_link_is_survived_and_the_bag_says_where_its_gap_is(tmp_path):
    """Real time, 0.5 s cuts mid-move. model's link (the parameter level): the servo holds on
    stale dynamics (status 1) after dynamics_timeout_s, the brakes hold the arm (no joint
    moves, no step above the motion's own), fresh dynamics come after the link returns, and
    the goal is reached. esprit's link (the user's host): the motion goes on (no hold, no
    brake), the recorder got nothing while the link was down and names the gaps, which
    account for every message the bag misses."""
    r, doc = _two_hosts(tmp_path, '--layouts', 'paper', 'model', '--modes', '--controllers',
                        'sliding', '--cuts', '0.5', '--cut-neighbours', 'arp')
    cuts = {c['host']: c for c in doc['cuts']}
    assert r.returncode == 0, (r.stdout[-3000:], cuts)
    model, esprit = cuts['model'], cuts['esprit']
    assert model['survived'] and esprit['survived']
    s = model['servo']
    assert s['held'] and s['hold_statuses'] == [Status.HOLD_NO_DATA]
    # held for want of fresh data: the last tracking tick's dynamics were at most the 60 ms
    # timeout old, the first hold's above it; the hold after the cut began (the ip command's
    # start) and within the timeout plus a few periods of its end. (From the command's end
    # alone a hold can come 23 ms after: the ip process itself took the rest.)
    assert s['last_age_before_hold_ms'] <= 60.0 < s['age_at_hold_ms'], s
    assert 0.0 < s['hold_after_request_ms'] and s['hold_after_down_ms'] <= 200.0, s
    assert s['fresh_after_up_ms'] > 0 and s['age_at_resume_ms'] <= 60.0
    assert model['arm']['max_speed_braked_rad_s'] <= 1e-3
    assert model['arrived'] and model['final_error_m'] <= 1e-3
    # the motion goes on (a stall of this machine may hold a few ticks: not the cut's, which
    # would hold all of them, as model's does)
    assert esprit['progress_in_cut_m'] >= 0.5 * esprit['expected_progress_m'] > 0.05
    assert esprit['servo_hold_ticks_in_cut'] <= 0.25 * esprit['seconds'] * 100
    assert model['servo_hold_ticks_in_cut'] >= 0.75 * model['seconds'] * 100
    assert esprit['arrived']
    ms = esprit['seconds'] * 1e3
    in_cut = [g for g in esprit['gaps'] if g['topic'] == '/joint_states'
              and g['from_down_ms'] < ms and g['to_up_ms'] > -ms]  # it spans the cut
    assert in_cut and in_cut[0]['missing'] >= 0.5 * ms, esprit['gaps']  # 1 kHz, minus history
    run = json.loads((tmp_path / 'cut-esprit-0.5s-arp' / 'runs.json').read_text())['runs'][0]
    assert run['status'] == 'ok' and not run['messages_complete'] and run['gaps']
    for topic, c in run['messages'].items():
        missing = sum(g['missing'] for g in run['gaps'] if g['topic'] == topic)
        assert c['published'] - c['recorded'] == missing, topic
    cut = json.loads((tmp_path / 'cut-esprit-0.5s-arp' / 'cut.json').read_text())
    during = [m.topic for m in bag.read_bag(run['bag'])  # /osc/goal: esprit's own
              if cut['down_ns'] + 50_000_000 < m.log_time_ns < cut['up_ns']
              and m.topic != '/osc/goal']
    assert during == [], f'{len(during)} messages reached esprit while its link was down'
    _no_namespace_left()


def test_a_cut_longer_than_the_lease_is_survived(tmp_path):
    """Real time, model's link cut 5 s mid-move (past the participants' 1.5 s lease): the servo
    holds for want of dynamics, its guard drops the parameter level, and when the link returns
    it takes the parameter level's writer back (the graph no longer names it: by its GID),
    control resumes and the goal is reached. Judged on the servo's log lines and the goal, not
    on stamps that a loaded machine's sim lets fall behind the wall clock."""
    r, doc = _two_hosts(tmp_path, '--layouts', 'model', '--modes', '--controllers', 'sliding',
                        '--cuts', '5', '--cut-neighbours', 'arp')
    assert doc is not None, r.stdout[-3000:] + r.stderr[-3000:]
    (model,) = doc['cuts']
    assert model['run_status'] == 'ok' and model['arrived'] and not model['cut_error'], model
    assert model['final_error_m'] <= 1e-3
    run_dir = tmp_path / 'cut-model-5s-arp'
    cut = json.loads((run_dir / 'cut.json').read_text())
    servo = (run_dir / 'logs' / 'sliding' / 'servo.log').read_text()

    def first(text, start_ns, end_ns=2**63):
        found = link_metrics.log_events(servo, text, start_ns, end_ns)
        assert found, f'no "{text}" in the servo log\n{servo[-3000:]}'
        return found[0][0]

    down, up = cut['down_requested_ns'], cut['up_ns']
    first('holding (hold: no fresh data)', down, up)
    gone = first('/parameter is gone from the graph', down, up)
    back = first('/parameter is the one publisher again', up)
    resumed = first('fresh data: resuming control', back)
    print(f"model's link cut {(up - cut['down_ns']) / 1e9:.2f} s: the parameter level gone at "
          f'the servo {(gone - cut["down_ns"]) / 1e6:.0f} ms after the cut, taken back '
          f'{(back - up) / 1e6:.0f} ms after the link came up, control resumed after '
          f'{(resumed - up) / 1e6:.0f} ms')
    _no_namespace_left()


def _dead_pid() -> int:
    pid = 4_000_000
    while Path(f'/proc/{pid}').exists():
        pid += 1
    return pid


def test_hosts_are_torn_down_after_a_failure_and_stale_ones_removed():
    """An exception inside the block: the namespaces are deleted and a process still inside is
    killed; namespaces left by a run whose process is gone (SIGKILL) are removed at the next
    start, while other names are left alone."""
    stale = f'osc{_dead_pid()}-esprit'
    netns.ip(['ip', 'netns', 'add', stale])
    plan = NetPlan.for_layout('model', f'osc{os.getpid()}t')
    sleeper = None
    try:
        with pytest.raises(RuntimeError, match='boom'):
            with netns.Hosts(plan, say=lambda *a: None):
                assert stale not in netns.existing()
                assert set(plan.namespaces) <= netns.existing()
                sleeper = subprocess.Popen(plan.exec_prefix('daproc') + ['sleep', '60'])
                raise RuntimeError('boom')
        assert not set(plan.namespaces) & netns.existing()
        assert sleeper.wait(10) == -signal.SIGKILL
    finally:
        netns.ip(['ip', 'netns', 'delete', stale], check=False)


def _pids_in(namespace: str) -> list:
    """The processes inside a network namespace (none when it does not exist)."""
    r = netns.ip(['ip', 'netns', 'pids', namespace], check=False)
    return [int(pid) for pid in r.stdout.split() if pid.isdigit()]


STARTUP_TIMEOUT_S = 120.0
"""[s] wall, a generous bound for the tool to make its hosts and start the nodes (a failsafe)."""


def test_sigterm_to_the_tool_tears_the_hosts_down(tmp_path):
    """SIGTERM while a run is under way: the tool exits, its runs are stopped and no namespace
    of it is left."""
    p = subprocess.Popen([sys.executable, '-m', 'puma_osc.studies.two_hosts.run', '--out',
                          str(tmp_path), '--layouts', 'paper', '--modes', 'lockstep',
                          '--controllers', 'sliding', '--cuts'], cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    mine = f'osc{p.pid}-'
    daproc = NetPlan.for_layout('paper', f'osc{p.pid}').namespace('daproc')
    # under way: bringup has started the sim, the parameter level and the servo on daproc
    wait_for(lambda: len(_pids_in(daproc)) >= 3 or p.poll() is not None, STARTUP_TIMEOUT_S)
    assert p.poll() is None and len(_pids_in(daproc)) >= 3, p.stdout.read()
    p.send_signal(signal.SIGTERM)
    out, _ = p.communicate(timeout=60)
    assert p.returncode != 0
    assert not [n for n in netns.existing() if n.startswith(mine)], out[-2000:]
