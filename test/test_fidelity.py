"""PASS/MISS per fidelity target and the disturbed-run warning (puma_osc.analysis.fidelity),
on the committed runs and on edited copies of them."""

import copy
import json
from pathlib import Path

import pytest

from puma_osc.analysis import fidelity

pytestmark = pytest.mark.pure
RESULTS = Path(__file__).resolve().parents[1] / 'results'


def runs(folder: str) -> list:
    return json.loads((RESULTS / folder / 'metrics.json').read_text())['runs']


def test_the_committed_lockstep_run_passes_every_target():
    """The paper experiment in lockstep meets every target, PD's included."""
    lines, met = fidelity.run_report(runs('paper-lockstep'))
    assert met, lines
    assert sum(line.lstrip().startswith('PASS') for line in lines) == 9, lines
    assert not any('WARNING' in line for line in lines)


def test_a_missed_target_is_a_miss_and_a_missing_metric_is_not_met():
    """A settle time past the target reads MISS; a missing entry time MISSING; neither is
    met."""
    edited = copy.deepcopy(runs('paper-lockstep'))
    sliding = next(r for r in edited if r['controller'] == 'sliding')
    sliding['settle_time_s'] = fidelity.SETTLE_S * 2
    sliding['boundary_layer_entry_s'] = None
    lines, met = fidelity.run_report(edited)
    assert not met
    assert any(line.lstrip().startswith('MISS ') and 'settled' in line for line in lines)
    assert any(line.lstrip().startswith('MISSING') and 'entered' in line for line in lines)


def test_a_disturbed_real_time_run_gets_a_loud_warning_and_lockstep_never():
    """Overruns or dropped time in a real-time run: a warning naming them and suggesting
    lockstep; the same figures in a lockstep run: none."""
    run = dict(next(r for r in runs('paper') if r['controller'] == 'sliding'))
    run.update(mode='realtime', sim_overruns=83, sim_dropped_s=1.9, watchdog_trips=0)
    warning = fidelity.disturbance_warning(run)
    assert warning and '83 sim overrun(s)' in warning and '1.9 s of dropped time' in warning
    assert 'lockstep' in warning
    run['mode'] = 'lockstep'
    assert fidelity.disturbance_warning(run) is None
    quiet = dict(run, mode='realtime', sim_overruns=0, sim_dropped_s=0.0, watchdog_trips=0)
    assert fidelity.disturbance_warning(quiet) is None
