"""``two_hosts``: the paper's experiment with ESPRIT and DAPROC on separate (emulated) hosts.

    python -m puma_osc.studies.two_hosts.run [--out results/two-hosts]
        [--layouts single paper model]
        [--modes realtime lockstep] [--controllers sliding pd] [--cuts 0.5 5 | --no-cuts]
        [--discovery subnet|static] [--experiment paper] [--domain-id N]

Root only (network namespaces). For each layout of ``netplan`` (``single``: all
on one host, for comparison under the same settings; ``paper``: sim, parameter and servo on
``daproc``, goals, recorder and analysis on ``esprit``; ``model``: the parameter level alone on
``model`` beside ``daproc``) it makes the hosts (``netns``), runs ``bringup``
on the host of the goals with ``--prefix NODE='ip netns exec HOST'`` for the nodes placed
elsewhere, in each mode, and tears the hosts down. DDS discovery crosses the links only
(``netplan.discovery_env``), UDPv4 only, with 4 MiB socket buffers (config/fastdds.xml).

Cut links (real time, sliding): in ``paper`` the link of ``esprit`` (the user's host), in
``model`` the link of ``model`` (the parameter level) goes down when the move is half done
(``CUT_AT``) for each of ``--cuts`` seconds, then up again; once with the neighbours found by
ARP as on a plain LAN, once with them pinned (``--cut-neighbours``). bringup takes the
recorder's gaps as the account of what the bag misses (``--accept-recorded-gaps``).

The machine's own interfaces (every interface of the initial namespace but lo) are captured the
whole time (``capture``): no DDS frame and no frame of 198.51.100.0/24 may show
up there. The same capture on the switch, for the first ``CONTROL_CAPTURE_S`` seconds of the
first two-host run, shows that it does see the DDS traffic where it flows.

Writes OUT/<layout>-<mode>/ (bringup's output: bags, logs, metrics.json, figures),
OUT/cut-<host>-<seconds>s-<arp|pinned>/, OUT/capture-*.json, and OUT/metrics.json: ``runs``
(every run with the keys of results/paper/metrics.json, plus its layout, mode, hosts, the
dynamics age at the servo, the goal round trip, the DDS delivery times at the recorder, the
completeness of its bag and, in real time, the sim's RTF, overruns and largest lag),
``targets`` (the fidelity targets per layout and mode, ``puma_osc.analysis.fidelity``), ``cuts``
and ``capture``. Exit 0
when every run arrived with a complete bag and met its targets, every cut was survived and the
capture is clean; 1 otherwise; 2 when namespaces cannot be made here.
"""

import argparse
import json
import os
from pathlib import Path
import shlex
import signal
import subprocess
import sys
import threading
import time

import yaml

from puma_osc.analysis import fidelity
from puma_osc.core.status import Status
from puma_osc.ros.domains import domain_id
from puma_osc.studies.two_hosts import link_metrics, netplan
from puma_osc.studies.two_hosts.netplan import NetPlan, placement

CUT_AT = 0.5  # [-] fraction of the move done when the link goes down
CONTROL_CAPTURE_S = 8.0  # [s] wall, the capture on the switch (it sees the DDS traffic)
RUN_TIMEOUT_S = 900.0  # [s] wall, longest a layout's bringup may take
CUT_HOSTS = {'paper': 'esprit', 'model': 'model'}
"""The link each layout cuts: the user's host in the paper's split, the parameter level's."""
BRINGUP_NODES = ('record', 'sim', 'parameter', 'servo')
GOES_ON = 0.5
"""[-] an esprit cut leaves the motion going on: the task point covers at least this fraction of
min(V_max x cut, the distance left) while the link is down."""


# -- inside the host of the goals ------------------------------------------------------------

class Cutter:
    """bringup's progress hook: when the move is ``at`` done, take ``host``'s link down for
    ``seconds`` in a thread of its own (the loop keeps spinning), then up again."""

    def __init__(self, plan: NetPlan, host: str, seconds: float, at: float = CUT_AT):
        self.plan, self.host, self.seconds, self.at = plan, host, seconds, at
        self.thread = None
        self.result = {'host': host, 'seconds': seconds, 'at_fraction': None,
                       'down_requested_ns': None, 'down_ns': None, 'up_ns': None,
                       'error': None}

    def __call__(self, fraction: float, state):
        if self.thread is None and fraction >= self.at:
            self.result['at_fraction'] = round(float(fraction), 4)
            self.thread = threading.Thread(target=self._cut, name='cut', daemon=True)
            self.thread.start()

    def _cut(self):
        from puma_osc.studies.two_hosts.netns import ip
        try:
            # the link goes down somewhere inside the ip command (a process start: tens of ms
            # on a busy machine): the cut lies between these two stamps
            self.result['down_requested_ns'] = time.time_ns()
            ip(self.plan.link_command(self.host, up=False))
            self.result['down_ns'] = time.time_ns()
            time.sleep(self.seconds)
        except Exception as err:  # noqa: BLE001 - reported in cut.json
            self.result['error'] = f'{type(err).__name__}: {err}'
        finally:
            ip(self.plan.link_command(self.host, up=True), check=False)
            self.result['up_ns'] = time.time_ns()

    def join(self):
        if self.thread is not None:
            self.thread.join(self.seconds + 30.0)


def inner(ns) -> int:
    """Run bringup on this host (the one of the goals) with the nodes placed on theirs."""
    from puma_osc.experiment import bringup
    plan = NetPlan.for_layout(ns.layout, ns.prefix)
    where = placement(ns.layout)
    here = where['bringup']
    argv = ['--experiment', ns.experiment, '--mode', ns.mode, '--out', ns.out,
            '--open-discovery', '--domain-id', str(ns.domain_id),
            '--controllers', *ns.controllers]
    for node in BRINGUP_NODES:
        if where[node] != here:
            argv += ['--prefix', f'{node}={shlex.join(plan.exec_prefix(where[node]))}']
    cutter = None
    if ns.cut_host:
        argv.append('--accept-recorded-gaps')
        cutter = Cutter(plan, ns.cut_host, ns.cut_s)
    code = bringup.main(argv, on_progress=cutter)
    if cutter is not None:
        cutter.join()
        with open(Path(ns.out) / 'cut.json', 'w') as f:
            json.dump(cutter.result, f, indent=1)
    return code


# -- on the machine ------------------------------------------------------------------------

FASTDDS_PROFILE = 'fastdds.xml'
"""config/ file of the Fast DDS profile every run uses (the hosts' processes too): the
participants' announcements and 4 MiB socket buffers, the writers' heartbeat (see its comment).
"""


def _env(discovery: str, hosts, domain_id: int) -> dict:
    from puma_osc.ros.paths import config_path
    env = dict(os.environ, PYTHONUNBUFFERED='1', ROS_DOMAIN_ID=str(domain_id),
               FASTRTPS_DEFAULT_PROFILES_FILE=str(config_path(FASTDDS_PROFILE)))
    for key, value in netplan.discovery_env(discovery, hosts).items():
        if value is None:
            env.pop(key, None)
        else:
            env[key] = value
    return env


def _start_capture(out: Path, prefix=(), duration=None) -> subprocess.Popen:
    argv = [*prefix, sys.executable, '-m', 'puma_osc.studies.two_hosts.capture', '--out', str(out),
            '--skip', 'lo'] + ([] if duration is None else ['--duration', str(duration)])
    p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    line = p.stdout.readline()
    if 'capture: listening' not in line:
        p.kill()
        raise RuntimeError(f'the capture did not start: {line.strip()}')
    return p


def _stop_capture(p: subprocess.Popen, out: Path) -> dict:
    if p.poll() is None:
        p.send_signal(signal.SIGINT)
    try:
        p.wait(30.0)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait()
    return json.loads(out.read_text()) if out.exists() else {'error': 'no capture result'}


def run_layout(plan: NetPlan, layout: str, mode: str, out: Path, controllers, env: dict,
               experiment: str, domain_id: int, cut=None, say=print) -> int:
    """One bringup of ``layout`` in ``mode`` on the hosts of ``plan`` (made already)."""
    here = placement(layout)['bringup']
    argv = [*plan.exec_prefix(here), sys.executable, '-m',
            'puma_osc.studies.two_hosts.run', 'inner',
            '--layout', layout, '--prefix', plan.prefix, '--mode', mode, '--out', str(out),
            '--experiment', experiment, '--domain-id', str(domain_id),
            '--controllers', *controllers]
    if cut is not None:
        argv += ['--cut-host', cut[0], '--cut-s', str(cut[1])]
    say(f'two_hosts: {layout} / {mode}{f" / cut {cut[0]} {cut[1]:g} s" if cut else ""}: '
        f'bringup on {here}, out {out}')
    log = out.parent / f'{out.name}.log'
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(log, 'w') as f:
        r = subprocess.run(argv, env=env, stdout=f, stderr=subprocess.STDOUT,
                           timeout=RUN_TIMEOUT_S)
    say(f'two_hosts: {layout} / {mode}: bringup exited {r.returncode} (log {log})')
    return r.returncode


def _bag_arrays(bag: str) -> dict:
    from puma_osc.analysis.analyze import sim_stats_from_messages
    from puma_osc.ros import bag as rbag
    from puma_osc.ros.osc_msgs import decode_state
    topics = rbag.read_topics(bag, ['/osc/state', '/joint_states', '/sim/stats'])
    states = [decode_state(m.msg) for m in topics.get('/osc/state', [])]
    states.sort(key=lambda r: r['stamp_ns'])
    js = sorted(((m.stamp_ns, list(m.msg.position), list(m.msg.velocity))
                 for m in topics.get('/joint_states', [])), key=lambda r: r[0])
    return {
        'stamp': [r['stamp_ns'] for r in states],
        'status': [int(r['status'][0]) for r in states],
        'age': [float(r['dynamics_age'][0]) for r in states],
        'goal_seq': [int(r['goal_seq'][0]) for r in states],
        'x': [list(r['x'][:2]) for r in states],
        'js_stamp': [s for s, _, _ in js], 'q': [q for _, q, _ in js],
        'qdot': [v for _, _, v in js],
        'sim_stats': sim_stats_from_messages(topics.get('/sim/stats', [])),
        'custom': rbag.custom_data(bag)}


def collect(layout: str, mode: str, run_dir: Path, discovery: str) -> list:
    """The runs of one bringup output, each with the paper's metric keys and the link's."""
    runs_file, metrics_file = run_dir / 'runs.json', run_dir / 'metrics.json'
    if not runs_file.exists():
        return [{'label': f'{layout}/{mode}', 'layout': layout, 'mode': mode,
                 'run_status': 'failed', 'error': f'no {runs_file}'}]
    records = json.loads(runs_file.read_text())['runs']
    metrics = {m['controller']: m for m in json.loads(metrics_file.read_text())['runs']} \
        if metrics_file.exists() else {}
    out = []
    for r in records:
        c = r['controller']
        entry = dict(metrics.get(c, {}))
        entry.update(label=f'{layout}/{mode}/{c}', layout=layout, mode=mode, controller=c,
                     discovery=discovery, hosts=placement(layout), run_status=r['status'],
                     error=r['error'], arrived=r['arrived'],
                     messages_complete=r['messages_complete'], messages=r['messages'],
                     goal_round_trip_ms=r.get('goal_round_trip_ms'), gaps=r.get('gaps', []))
        try:
            a = _bag_arrays(r['bag'])
        except Exception as err:  # noqa: BLE001 - a run without a readable bag is reported
            entry['error'] = f'{entry["error"] or ""} bag: {err}'.strip()
            out.append(entry)
            continue
        entry['dynamics_age_ms'] = link_metrics.dynamics_age(a['status'], a['age'],
                                                             a['goal_seq'])
        entry['delivery_ms'] = json.loads(a['custom'].get('delivery_ms', '{}'))
        entry['bag_complete'] = bool(r['messages_complete'] and (
            mode != 'lockstep' or link_metrics.lockstep_ticks_complete(a['js_stamp'])))
        entry['sim_realtime'] = (link_metrics.realtime_summary(a['sim_stats'])
                                 if mode == 'realtime' else None)
        entry['_arrays'] = a
        out.append(entry)
    return out


def cut_figures(entry: dict, cut: dict, run_dir: Path) -> dict:
    """What the cut did to the run (``link_metrics``), for OUT/metrics.json ``cuts``."""
    a = entry.get('_arrays')
    res = {'label': entry.get('label'), 'host': cut['host'], 'seconds': cut['seconds'],
           'at_fraction': cut['at_fraction'], 'cut_error': cut['error'],
           'arrived': entry.get('arrived'), 'run_status': entry.get('run_status'),
           'error': entry.get('error'), 'final_error_m': entry.get('final_error_m'),
           'path_deviation_max_m': entry.get('path_deviation_max_m')}
    if a is None or cut['down_ns'] is None:
        return res
    down, up = cut['down_ns'], cut['up_ns']
    res['servo'] = link_metrics.hold_after_cut(a['stamp'], a['status'], a['age'], down, up)
    requested = cut.get('down_requested_ns') or down
    if res['servo']['hold_after_down_ms'] is not None:
        res['servo']['hold_after_request_ms'] = (
            res['servo']['hold_after_down_ms'] + (down - requested) / 1e6)
    logs = run_dir / 'logs' / 'sliding'
    sim = (logs / 'sim.log').read_text() if (logs / 'sim.log').exists() else ''
    brakes = link_metrics.log_events(sim, 'brakes on:', down, up + int(1e8))
    res['sim_brakes_on'] = [{'after_down_ms': (t - down) / 1e6, 'text': text[:120]}
                            for t, text in brakes]
    # braked from the sim's 'brakes on' (plus one physics step) to the link's return
    braked_from = brakes[0][0] + 2_000_000 if brakes else up
    res['arm'] = link_metrics.braking(a['js_stamp'], a['q'], a['qdot'], braked_from, up,
                                      100_000_000)
    res['progress_in_cut_m'] = link_metrics.progress_m(a['stamp'], a['x'], down, up)
    distance = entry.get('distance_m') or 0.0
    res['expected_progress_m'] = min(float(entry.get('vmax_mps') or 0.381) * cut['seconds'],
                                     distance * (1.0 - (cut['at_fraction'] or 0.0)))
    res['servo_hold_ticks_in_cut'] = int(sum(
        1 for s, st in zip(a['stamp'], a['status'], strict=True)
        if down <= s <= up + int(1e8) and st != Status.TRACKING))
    gaps = entry.get('gaps') or json.loads(a['custom'].get('gaps', '[]'))
    res['gaps'] = [{'topic': g['topic'], 'missing': g['missing'],
                    'from_down_ms': (g['after_log_time_ns'] - down) / 1e6,
                    'to_up_ms': (g['before_log_time_ns'] - up) / 1e6} for g in gaps]
    res['messages_complete'] = entry.get('messages_complete')
    return res


def cut_survived(c: dict) -> bool:
    """The cut's checks: arrived; model's link: the servo held on stale dynamics (status 1),
    the brakes held the arm (no joint faster than 1e-3 rad/s while braked, no step above the
    motion's own) and it resumed; esprit's link: the motion went on during the cut (at least
    ``GOES_ON`` of the way it would go at V_max; a stall of the machine may still hold a few
    ticks, and ``servo_hold_ticks_in_cut`` and ``sim_brakes_on`` say so)."""
    if not c.get('arrived') or c.get('cut_error') or c.get('run_status') != 'ok':
        return False
    servo, arm = c.get('servo') or {}, c.get('arm') or {}
    if c['host'] == 'model':
        return bool(servo.get('held') and servo.get('hold_statuses') == [Status.HOLD_NO_DATA]
                    and servo.get('fresh_after_up_ms') is not None
                    and arm.get('max_speed_braked_rad_s') is not None
                    and arm['max_speed_braked_rad_s'] <= 1e-3
                    and arm['max_step_rad'] <= max(arm['max_step_moving_rad'] or 0.0, 1e-4))
    return bool(c.get('progress_in_cut_m') is not None
                and c['progress_in_cut_m'] >= GOES_ON * c['expected_progress_m'])


def main(args=None) -> int:
    ap = argparse.ArgumentParser(prog='two_hosts', description=__doc__.split('\n')[0])
    sub = ap.add_subparsers(dest='command')
    i = sub.add_parser('inner', help='(internal) bringup on the host of the goals')
    i.add_argument('--layout', required=True, choices=sorted(netplan.LAYOUTS))
    i.add_argument('--prefix', required=True)
    i.add_argument('--mode', required=True, choices=('realtime', 'lockstep'))
    i.add_argument('--out', required=True)
    i.add_argument('--experiment', default='paper')
    i.add_argument('--domain-id', type=int, required=True)
    i.add_argument('--controllers', nargs='+', default=['sliding', 'pd'])
    i.add_argument('--cut-host')
    i.add_argument('--cut-s', type=float, default=0.5)
    ap.add_argument('--out', default='results/two-hosts')
    ap.add_argument('--layouts', nargs='+', default=['single', 'paper', 'model'],
                    choices=sorted(netplan.LAYOUTS))
    ap.add_argument('--modes', nargs='*', default=['realtime', 'lockstep'],
                    choices=('realtime', 'lockstep'), help='modes of the runs without a cut '
                    '(none: only the cut runs)')
    ap.add_argument('--controllers', nargs='+', default=['sliding', 'pd'])
    ap.add_argument('--cuts', nargs='*', type=float, default=[0.5, 5.0],
                    help='cut durations [s] (none: no cut runs)')
    ap.add_argument('--cut-neighbours', nargs='*', default=['arp', 'pinned'],
                    choices=('arp', 'pinned'),
                    help='cut runs with neighbours found by ARP (a plain LAN) and/or pinned '
                         '(permanent entries: no ARP retry after the link returns)')
    ap.add_argument('--discovery', choices=netplan.DISCOVERY, default='subnet')
    ap.add_argument('--experiment', default='paper')
    ap.add_argument('--domain-id', type=int, default=None)
    ns = ap.parse_args(args)
    if ns.command == 'inner':
        return inner(ns)
    return outer(ns)


def outer(ns, say=print) -> int:
    from puma_osc.studies.two_hosts import netns
    why = netns.unavailable()
    if why:
        print(f'two_hosts: error: cannot make network namespaces here: {why}', file=sys.stderr)
        return 2
    netns.terminate_on_signals()
    out = Path(ns.out)
    out.mkdir(parents=True, exist_ok=True)
    domain = domain_id(ns.domain_id if ns.domain_id is not None
                       else os.environ.get('ROS_DOMAIN_ID') or None)
    prefix = f'{netplan.NAME_PREFIX}{os.getpid()}'
    machine = _start_capture(out / 'capture-machine.json')
    say(f"two_hosts: capturing the machine's interfaces; layouts {ns.layouts}, modes "
        f'{ns.modes}, cuts {ns.cuts}, discovery {ns.discovery}, ROS_DOMAIN_ID={domain}')
    runs, cuts, controls, udp = [], [], {}, {}
    started = time.time_ns()
    try:
        for layout in ns.layouts:
            plan = NetPlan.for_layout(layout, prefix)
            env = _env(ns.discovery, plan.hosts, domain)
            with netns.Hosts(plan, say=say) as hosts:
                control = None
                if len(plan.hosts) > 1 and not controls:
                    path = out / f'capture-switch-{layout}.json'
                    control = (_start_capture(path, plan.exec_prefix(netplan.SWITCH),
                                              CONTROL_CAPTURE_S), path)
                for mode in ns.modes:
                    run_dir = out / f'{layout}-{mode}'
                    run_layout(plan, layout, mode, run_dir, ns.controllers, env,
                               ns.experiment, domain, say=say)
                    runs += collect(layout, mode, run_dir, ns.discovery)
                host = CUT_HOSTS.get(layout)
                for neighbours in (ns.cut_neighbours if host and ns.cuts else []):
                    if neighbours == 'pinned':
                        hosts.pin_neighbours()
                    for seconds in ns.cuts:
                        run_dir = out / f'cut-{host}-{seconds:g}s-{neighbours}'
                        cuts.append(_cut_run(plan, layout, host, seconds, neighbours, run_dir,
                                             env, ns, domain, say))
                if control is not None:
                    controls[layout] = _stop_capture(*control)
                udp[layout] = {h: _udp_counters(plan.namespace(h)) for h in plan.hosts}
    finally:
        capture = _stop_capture(machine, out / 'capture-machine.json')
        left = sorted(n for n in netns.existing() if n.startswith(prefix + '-'))
        if left:
            say(f'two_hosts: WARNING: namespaces left: {left}')
    return report(out, runs, cuts, capture, controls, started, say, udp)


def _cut_run(plan, layout, host, seconds, neighbours, run_dir, env, ns, domain, say) -> dict:
    """One real-time sliding run with ``host``'s link cut mid-move; its cut figures."""
    exp = _cut_experiment(ns.experiment, seconds, run_dir)
    run_layout(plan, layout, 'realtime', run_dir, ['sliding'], env, str(exp), domain,
               cut=(host, seconds), say=say)
    cut_file = run_dir / 'cut.json'
    cut = json.loads(cut_file.read_text()) if cut_file.exists() else {
        'host': host, 'seconds': seconds, 'at_fraction': None, 'down_ns': None,
        'up_ns': None, 'error': 'no cut.json (bringup failed before the cut)'}
    entry = collect(layout, 'realtime', run_dir, ns.discovery)[0]
    entry['label'] = f'cut {host} {seconds:g} s, {neighbours} neighbours'
    res = cut_figures(entry, cut, run_dir)
    res['neighbours'] = neighbours
    res['layout'] = layout
    res['sim_realtime'] = entry.get('sim_realtime')
    return res


def _cut_experiment(name: str, seconds: float, run_dir: Path) -> Path:
    """The experiment with its goal time-out and analysis window stretched by the cut."""
    from puma_osc.experiment.bringup import _load_yaml, resolve
    exp = _load_yaml(resolve('experiment', name))
    exp['goal_timeout_s'] = float(exp.get('goal_timeout_s', 8.0)) + seconds
    exp['analysis_window_s'] = float(exp.get('analysis_window_s', 3.0)) + seconds
    run_dir.mkdir(parents=True, exist_ok=True)
    path = run_dir.parent / f'{run_dir.name}.experiment.yaml'
    path.write_text(yaml.safe_dump(exp, sort_keys=False))
    return path


def _udp_counters(namespace: str) -> dict:
    """The Udp counters of a namespace's /proc/net/snmp (datagrams, buffer errors)."""
    from puma_osc.studies.two_hosts.netns import ip
    lines = [line.split() for line in ip(['ip', 'netns', 'exec', namespace, 'cat',
                                          '/proc/net/snmp']).stdout.splitlines()
             if line.startswith('Udp:')]
    if len(lines) < 2:
        return {}
    values = dict(zip(lines[0][1:], lines[1][1:], strict=False))
    return {k: int(values[k]) for k in ('InDatagrams', 'OutDatagrams', 'RcvbufErrors',
                                        'SndbufErrors', 'InErrors') if k in values}


def report(out: Path, runs, cuts, capture, controls, started_ns, say=print,
           udp=None) -> int:
    """OUT/metrics.json and the summary lines; the exit code."""
    from puma_osc.analysis.metrics import json_ready
    targets = []
    for layout_mode in dict.fromkeys((r['layout'], r['mode']) for r in runs):
        by = {r['controller']: r for r in runs if (r['layout'], r['mode']) == layout_mode
              and 'controller' in r}
        if 'sliding' in by:
            checks = fidelity.check(by['sliding'], by.get('pd'))
            targets.append({'layout': layout_mode[0], 'mode': layout_mode[1],
                            'all_met': fidelity.all_met(checks), 'checks': checks})
    for r in runs:
        r.pop('_arrays', None)
    for c in cuts:
        c['survived'] = cut_survived(c)
    clean = capture.get('rtps') == 0 and capture.get('doc_range') == 0 and \
        'error' not in capture
    doc = {'runs': runs, 'targets': targets, 'cuts': cuts, 'udp_by_layout': udp or {},
           'capture': {'machine': capture, 'machine_clean': clean, 'switch': controls},
           'started_ns': started_ns}
    with open(out / 'metrics.json', 'w') as f:
        json.dump(json_ready(doc), f, indent=1)
    (out / 'report.md').write_text(markdown(doc))
    say(f'two_hosts: wrote {out / "metrics.json"} and {out / "report.md"}')
    for r in runs:
        age = r.get('dynamics_age_ms') or {}
        say(f"  {r['label']:28s} {r.get('run_status')} arrived {r.get('arrived')} bag complete "
            f"{r.get('bag_complete')} dyn age p50/p99 {age.get('p50', float('nan')):.1f}/"
            f"{age.get('p99', float('nan')):.1f} ms, latency p50 {r.get('latency_p50_ms')} "
            f"ms, goal round trip {r.get('goal_round_trip_ms')} ms")
    for t in targets:
        missed = [c['target'] for c in t['checks'] if c['met'] is not True]
        verdict = 'all met' if t['all_met'] else 'MISSED: ' + ', '.join(missed)
        say(f"  targets {t['layout']}/{t['mode']}: {verdict}")
    for c in cuts:
        s = c.get('servo') or {}
        say(f"  {c['label']}: survived {c['survived']}, held {s.get('held')}, fresh dynamics "
            f"{s.get('fresh_after_up_ms')} ms after the link came up, gaps "
            f"{[(g['topic'], g['missing']) for g in c.get('gaps', [])]}")
    say(f"  capture on the machine's interfaces: {capture.get('frames')} frames, "
        f"{capture.get('rtps')} RTPS, {capture.get('doc_range')} of 198.51.100.0/24: "
        f"{'clean' if clean else 'NOT clean'}")
    ok = all(r.get('run_status') == 'ok' and r.get('arrived') and r.get('bag_complete')
             for r in runs) and all(t['all_met'] for t in targets) and \
        all(c['survived'] for c in cuts) and clean
    return 0 if ok else 1


def _f(value, scale=1.0, fmt='.2f') -> str:
    return '-' if value is None else format(value * scale, fmt)


def markdown(doc: dict) -> str:
    """OUT/report.md: the tables of metrics.json (every figure from it)."""
    lines = ['# Two hosts: the paper experiment across emulated hosts', '',
             'Made by `make demo-two-hosts` (`puma_osc.studies.two_hosts.run`); every figure is '
             'from `metrics.json` beside this file.', '', '## Runs', '',
             '| layout, mode | controller | path deviation [mm] | cruise / V_max | layer '
             'entered [s] | settled [s] | saturation | dynamics age at the servo p50 / p99 / '
             'max [ms] | state -> torque at the recorder p50 / p99 [ms] | goal -> accepted '
             '[ms] | /joint_states delivery at the recorder p50 / p99 [ms] | bag complete | '
             'sim RTF, overruns; servo holds |', '|' + '---|' * 13]
    for r in doc['runs']:
        a = r.get('dynamics_age_ms') or {}
        dl = (r.get('delivery_ms') or {}).get('/joint_states') or {}
        rt = r.get('sim_realtime') or {}
        rtt = r.get('goal_round_trip_ms') or [None]
        lines.append(
            f"| {r['layout']}, {r['mode']} | {r.get('controller')} | "
            f"{_f(r.get('path_deviation_max_m'), 1e3, '.3f')} | "
            f"{_f(r.get('cruise_speed_ratio'), 1, '.4f')} | "
            f"{_f(r.get('boundary_layer_entry_s'), 1, '.3f')} | "
            f"{_f(r.get('settle_time_s'))} | {_f(r.get('saturation_fraction'), 1, '.3f')} | "
            f"{_f(a.get('p50'), 1, '.1f')} / {_f(a.get('p99'), 1, '.1f')} / "
            f"{_f(a.get('max'), 1, '.1f')} | {_f(r.get('latency_p50_ms'))} / "
            f"{_f(r.get('latency_p99_ms'), 1, '.1f')} | {_f(rtt[0], 1, '.1f')} | "
            f"{_f(dl.get('p50'))} / {_f(dl.get('p99'), 1, '.1f')} | {r.get('bag_complete')} | "
            f"{rt.get('rtf', '-')}, {rt.get('overruns', '-')}; {r.get('hold_ticks', '-')} |")
    failed = [r for r in doc['runs'] if r.get('run_status') != 'ok']
    for r in failed:
        lines.append(f"\n{r['label']} failed: {(r.get('error') or '').splitlines()[0]}")
    lines += ['', '## Fidelity targets', '', '| layout, mode | all met | missed |',
              '|---|---|---|']
    for t in doc['targets']:
        missed = ', '.join(f"{c['target']} ({c['value']})" for c in t['checks']
                           if c['met'] is not True) or '-'
        lines.append(f"| {t['layout']}, {t['mode']} | {t['all_met']} | {missed} |")
    lines += ['', '## Cut links (real time, sliding, cut when half the move is done)', '',
              '| cut | neighbours | servo holds after the cut [ms] | statuses | fresh '
              'dynamics after the link is up [ms] | held [ms] | joint speed braked [rad/s] | '
              'largest joint step in the cut / in the move [mrad] | gaps the recorder names '
              '(messages) | moved while cut / at V_max [mm] | hold ticks in the cut | '
              'arrived | survived |', '|' + '---|' * 13]
    for c in doc['cuts']:
        sv, arm = c.get('servo') or {}, c.get('arm') or {}
        held = c['host'] == 'model'
        gaps = ', '.join(f"{g['topic']} {g['missing']}" for g in c.get('gaps', [])) or 'none'
        lines.append(
            f"| {c['host']} {c['seconds']:g} s | {c.get('neighbours')} | "
            f"{_f(sv.get('hold_after_down_ms'), 1, '.0f') if held else '-'} | "
            f"{sv.get('hold_statuses') if held else '-'} | "
            f"{_f(sv.get('fresh_after_up_ms'), 1, '.0f') if held else '-'} | "
            f"{_f(sv.get('hold_ms'), 1, '.0f') if held else '-'} | "
            f"{_f(arm.get('max_speed_braked_rad_s'), 1, '.1e')} | "
            f"{_f(arm.get('max_step_rad'), 1e3, '.3f')} / "
            f"{_f(arm.get('max_step_moving_rad'), 1e3, '.3f')} | {gaps} | "
            f"{_f(c.get('progress_in_cut_m'), 1e3, '.0f')} / "
            f"{_f(c.get('expected_progress_m'), 1e3, '.0f')} | "
            f"{c.get('servo_hold_ticks_in_cut')} | {c.get('arrived')} | {c.get('survived')} |")
    lines += ['', '## UDP counters per host (each layout, all its runs)', '',
              '| layout | host | datagrams in | receive buffer errors | send buffer errors |',
              '|---|---|---|---|---|']
    for layout, hosts in doc.get('udp_by_layout', {}).items():
        for host, c in hosts.items():
            lines.append(f"| {layout} | {host} | {c.get('InDatagrams')} | "
                         f"{c.get('RcvbufErrors')} | {c.get('SndbufErrors')} |")
    m = doc['capture']['machine']
    sent = {k: v.get('tx_packets') for k, v in (m.get('interface_packets') or {}).items()}
    lines += ['', '## Capture', '',
              f"The machine's interfaces ({', '.join(m.get('namespace_interfaces', []))}; lo "
              f"skipped), for the whole demo: {m.get('frames')} frames, {m.get('rtps')} RTPS, "
              f"{m.get('doc_range')} from or to 198.51.100.0/24, kernel drops "
              f"{m.get('kernel_drops')}; packets sent per interface (sysfs): {sent}."]
    for layout, c in doc['capture']['switch'].items():
        lines.append(f"The same capture on the switch of `{layout}` for "
                     f"{(c.get('end_ns', 0) - c.get('start_ns', 0)) / 1e9:.1f} s: "
                     f"{c.get('frames')} frames, {c.get('rtps')} RTPS.")
    return '\n'.join(lines) + '\n'


if __name__ == '__main__':
    sys.exit(main())
