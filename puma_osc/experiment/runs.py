"""What a study needs of the harness: run ``bringup`` on a scenario and read its run
records, analyse a bag as ``analyze`` does, the experiment's analysis window, a domain id.

Used by every study (``puma_osc.studies``), so that no study imports another.
"""

import json
import os
from pathlib import Path
import subprocess

import yaml

from puma_osc.analysis import metrics as analysis
from puma_osc.ros.domains import domain_id
from puma_osc.ros.paths import config_path, executable

EXPERIMENT = 'paper'
"""The experiment the studies run unless told otherwise (config/experiments/paper.yaml)."""

__all__ = ['EXPERIMENT', 'analyse_bag', 'domain_id', 'experiment_window_s', 'run_bringup']

def experiment_window_s(experiment: str = EXPERIMENT):
    """The experiment's analysis_window_s [s] (config/experiments/<experiment>.yaml), or None."""
    doc = yaml.safe_load(config_path('experiments', f'{experiment}.yaml').read_text()) or {}
    window = doc.get('analysis_window_s')
    return None if window is None else float(window)

def analyse_bag(bag: Path, controller: str, vmax: float, mode: str = 'lockstep',
                window_s: float = None, until_ns: int = None):
    """(metrics, series) of one bag: ``analysis.run_metrics`` as ``analyze`` computes it, over
    the goal's first ``window_s`` seconds when given (as bringup's ``analyze --window``: a
    real-time run's servo goes on with hold records after the sim stopped), and up to the stamp
    ``until_ns`` when given (the run record's ``recorded_until_ns``: what every lockstep run of
    the same inputs records, whatever its stop's timing)."""
    from puma_osc.analysis.analyze import LoadedBag
    loaded = LoadedBag(bag)
    if window_s is not None:
        loaded.series = analysis.window(loaded.series, window_s)
    if until_ns is not None:
        loaded.series = analysis.up_to(loaded.series, until_ns)
    end = int(loaded.series.stamp_ns[-1])
    dynamics = loaded.dynamics_stamps_ns[loaded.dynamics_stamps_ns <= end]
    metrics = analysis.run_metrics(
        loaded.series, controller=controller, mode=mode, vmax_mps=vmax,
        dynamics_stamps_ns=dynamics, latencies_ms=loaded.latencies_ms,
        latency_clock=loaded.log_clock, label=controller, bag=str(bag),
        sim_stats=loaded.sim_stats)
    if mode == 'lockstep' or loaded.log_clock == 'sim':
        # as analyze: the sim clock stands still while the graph computes, no latency to measure
        metrics['latency_p50_ms'] = metrics['latency_p99_ms'] = None
    return metrics, loaded.series

def run_bringup(scenario_file: Path, out: Path, controllers, domain_id: int, log: Path,
                say=print, mode: str = 'lockstep', experiment: str = EXPERIMENT) -> tuple:
    """Run bringup (a subprocess, its output in ``log``) and read what it reports in its run
    records (OUT/runs.json, schema in puma_osc.experiment.bringup).

    Returns (exit code, the controllers whose run is not ``status: ok`` or has no record)."""
    argv = [*executable('bringup'), '--experiment', experiment,
            '--scenario', str(scenario_file), '--mode', mode, '--controllers',
            *controllers, '--out', str(out), '--domain-id', str(domain_id), '--no-analyze']
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')
    env.pop('ROS_STATIC_PEERS', None)
    summary = out / 'runs.json'
    summary.unlink(missing_ok=True)
    with open(log, 'w') as f:
        code = subprocess.run(argv, env=env, stdout=f, stderr=subprocess.STDOUT).returncode
    records = {}
    if summary.exists():
        records = {r['controller']: r for r in json.loads(summary.read_text()).get('runs', [])}
    failed = [c for c in controllers if (records.get(c) or {}).get('status') != 'ok']
    for c in controllers:
        r = records.get(c)
        if r is None:
            say(f'      {c}: no run record (bringup exit code {code}; see {log})')
        else:
            say(f'      {c}: {r["status"]}, arrived {r.get("arrived")}, messages complete '
                f'{r.get("messages_complete")}' + (f', {r["error"]}' if r.get('error') else ''))
    return code, failed
