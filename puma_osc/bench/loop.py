"""Benchmark of the whole lockstep loop: ticks per second, and where the CPU goes.

    python -m puma_osc.bench.loop [--runs 5] [--controller sliding] [--experiment paper]

Each run is a bringup run of the experiment in lockstep (sim, parameter, servo, record and
bringup's goal client, every process as ``make robustness`` runs them), in a ROS domain of its
own on loopback. Printed per run and as medians:

* the loop's rate: ticks per wall second from the sim's first tick to its shutdown (the last
  /sim/stats record of the bag: ``sim_time_s`` = t_k of the waiting tick, ``wall_s`` since the
  start gate opened); the target is >= 500 ticks/s;
* the CPU each process spent per tick in that window (utime + stime from /proc, sampled every
  20 ms), so the slowest link shows; their sum against the wall time per tick says how much of
  the machine's cores the loop used (a loop that waits on DDS uses less than the cores);
* the run's wall time from the first process started to the closed bag, and how it splits
  into start-up (imports, discovery: until the first tick), the loop, and the stop.

No assertions: the machine is shared and noisy. Linux only (/proc).
"""

import argparse
import os
from pathlib import Path
import re
import tempfile
import threading
import time

import numpy as np

from puma_osc.experiment import bringup
from puma_osc.ros import domains

TARGET_TICKS_PER_S = 500.0
SAMPLE_S = 0.02
NODES = ('sim', 'parameter', 'servo', 'record')
_STAMP = re.compile(r'\[(\d+\.\d+)\]')


def _cpu_seconds(pid: int) -> float:
    """utime + stime of a process [s] (NaN once it is gone)."""
    try:
        with open(f'/proc/{pid}/stat') as f:
            fields = f.read().rsplit(')', 1)[1].split()
    except OSError:
        return float('nan')
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def _children() -> dict:
    """{pid: node name} of this process's children that run one of NODES."""
    me, out = str(os.getpid()), {}
    for pid in os.listdir('/proc'):
        if not pid.isdigit():
            continue
        try:
            with open(f'/proc/{pid}/stat') as f:
                ppid = f.read().rsplit(')', 1)[1].split()[1]
            if ppid != me:
                continue
            with open(f'/proc/{pid}/cmdline') as f:
                argv = f.read().split('\0')
        except OSError:
            continue
        names = [os.path.basename(a) for a in argv[:2]]
        for name in NODES:
            if name in names:
                out[int(pid)] = name
    return out


class Sampler(threading.Thread):
    """CPU time of bringup's children and of this process, every SAMPLE_S, on the wall clock
    of the nodes' log stamps (time.time())."""

    def __init__(self):
        super().__init__(daemon=True)
        self.samples = []  # (time.time(), {name: cpu seconds})
        self.stop = threading.Event()

    def run(self):
        pids = {}
        while not self.stop.is_set():
            if len(pids) < len(NODES):  # scanning /proc costs more than reading four files
                pids.update(_children())
            row = {name: _cpu_seconds(pid) for pid, name in pids.items()}
            row = {k: v for k, v in row.items() if v == v}
            t = os.times()
            row['bringup'] = t.user + t.system
            self.samples.append((time.time(), row))
            self.stop.wait(SAMPLE_S)

    def cpu_between(self, t0: float, t1: float) -> dict:
        """CPU seconds each process spent between wall times t0 and t1 (nearest samples)."""
        times = np.array([s[0] for s in self.samples])
        i0 = int(np.clip(np.searchsorted(times, t0), 0, len(times) - 1))
        i1 = int(np.clip(np.searchsorted(times, t1), 0, len(times) - 1))
        a, b = self.samples[i0][1], self.samples[i1][1]
        return {k: b[k] - a[k] for k in b if k in a}


def _log_times(text: str, needle: str) -> list:
    return [float(m.group(1)) for line in text.splitlines() if needle in line
            for m in [_STAMP.search(line)] if m]


def control_period_s(exp: dict) -> float:
    """[s] the lockstep control period of an experiment: 1 / the servo's rate (as bringup
    sets it: config/servo.yaml under the experiment's servo section)."""
    return 1.0 / float(bringup.node_params('servo', [exp.get('servo')]).get('rate_hz', 100.0))


def sim_loop(bag: Path, period_s: float) -> tuple:
    """(ticks, wall seconds) of the sim's lockstep loop from the last /sim/stats record of
    the bag (sent at shutdown): t_k / period ticks in ``wall_s`` since the gate opened."""
    from puma_osc.analysis.analyze import SIM_STATS_TOPIC, sim_stats_from_messages
    from puma_osc.ros import bag as rbag
    stats = sim_stats_from_messages(rbag.read_topics(bag, [SIM_STATS_TOPIC])[SIM_STATS_TOPIC])
    if stats is None:
        raise SystemExit(f'bench.loop: no /sim/stats in {bag}')
    return int(round(stats['sim_time_s'][-1] / period_s)), float(stats['wall_s'][-1])


def one_run(exp: dict, controller: str, domain_id: int, out: Path) -> dict:
    env = bringup.ros_env(domain_id)
    sampler = Sampler()
    sampler.start()
    t_start = time.time()
    record = bringup.run_one(exp, {}, controller, 'lockstep', out, env, say=lambda *_: None)
    t_end = time.time()
    sampler.stop.set()
    sampler.join()
    if record['status'] != 'ok':
        raise SystemExit(f'bench.loop: the run failed: {record["error"]}')
    ticks, loop_s = sim_loop(Path(record['bag']), control_period_s(exp))
    # the CPU window on the wall clock of the samples: from the gate's opening (its log
    # line's stamp: when, not what) for the sim's own wall time of the loop
    sim_log = (out / 'logs' / controller / 'sim.log').read_text()
    first = _log_times(sim_log, 'start gate open')[0]
    last = first + loop_s
    cpu = sampler.cpu_between(first, last)
    return {'ticks': ticks, 'loop_s': loop_s, 'ticks_per_s': ticks / loop_s,
            'cpu_ms_per_tick': {k: 1e3 * v / ticks for k, v in cpu.items()},
            'start_s': first - t_start, 'stop_s': t_end - last, 'run_s': t_end - t_start}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--runs', type=int, default=5)
    ap.add_argument('--controller', default='sliding')
    ap.add_argument('--experiment', default='paper')
    args = ap.parse_args(argv)
    exp = bringup._load_yaml(bringup.resolve('experiment', args.experiment))
    print(f'whole lockstep loop: {args.experiment}, {args.controller}, {args.runs} runs, '
          f'{os.cpu_count()} CPUs (sim, parameter, servo, record and the goal client)')
    runs = []
    ids = domains.DomainIds(150, 200)
    with tempfile.TemporaryDirectory(prefix='bench_loop_') as tmp:
        for k in range(args.runs):
            domain = ids.next()
            r = one_run(exp, args.controller, domain, Path(tmp) / f'run{k}')
            runs.append(r)
            cpu = r['cpu_ms_per_tick']
            print(f'  run {k + 1}: {r["ticks"]} ticks in {r["loop_s"]:.2f} s = '
                  f'{r["ticks_per_s"]:.0f} ticks/s; CPU per tick [ms]: '
                  + ', '.join(f'{n} {cpu.get(n, float("nan")):.2f}'
                              for n in (*NODES, 'bringup'))
                  + f'; run {r["run_s"]:.1f} s (start {r["start_s"]:.1f}, loop '
                    f'{r["loop_s"]:.1f}, stop {r["stop_s"]:.1f})')
    rate = np.median([r['ticks_per_s'] for r in runs])
    wall_ms = 1e3 / rate
    cpu = {n: np.median([r['cpu_ms_per_tick'].get(n, np.nan) for r in runs])
           for n in (*NODES, 'bringup')}
    total = float(np.nansum(list(cpu.values())))
    print(f'median: {rate:.0f} ticks/s ({wall_ms:.2f} ms per tick), target >= '
          f'{TARGET_TICKS_PER_S:.0f}: {"met" if rate >= TARGET_TICKS_PER_S else "missed"} '
          f'(min {min(r["ticks_per_s"] for r in runs):.0f}, max '
          f'{max(r["ticks_per_s"] for r in runs):.0f})')
    print('  CPU per tick, medians [ms]: ' + ', '.join(f'{n} {v:.2f}' for n, v in cpu.items())
          + f'; sum {total:.2f} ms = {total / wall_ms:.2f} of the {os.cpu_count()} cores')
    for key in ('run_s', 'start_s', 'loop_s', 'stop_s'):
        print(f'  {key[:-2]:>5} [s]: median {np.median([r[key] for r in runs]):.2f}')


if __name__ == '__main__':
    main()
