"""``python -m puma_osc.studies.robustness.run``: the robustness study, end to end.

    python -m puma_osc.studies.robustness.run [--out results/robustness] [--scenarios NAME ...]
        [--controllers C ...] [--domain-id N] [--reuse] [--no-defaults] [--safety F]

For every scenario of config/scenarios (``SCENARIOS``: the exact model, unknown payloads of
0.5 to 2.5 kg, link masses 20 % low and high, rotor inertia missing, unmodelled friction, the
dynamics at 10, 25, 50 (= the exact-model run) and 100 Hz, and all errors at once):

1. computes the bounds of eqs. (24)-(26) and the sliding gains they ask for
   (``bounds_cli.evaluate``) and writes the scenario, with those gains as the
   ``servo_by_controller`` overrides of sliding and sliding_sgn, to OUT/bags/NAME/scenario.yaml
   (the scenario file's own generated block must hold the same gains: a stale one is reported);
2. runs ``bringup --experiment paper --mode lockstep --controllers sliding velocity_pd pd
   sliding_sgn`` on it (one bringup per scenario, every controller in it), bags in
   OUT/bags/NAME/bags/;
3. runs sliding once more with the servo's default gains (``DEFAULTS_VARIANT``, label
   sliding_defaults: Table 1 with alpha_1 = 0.2 /in; skipped with --no-defaults): the same law
   inside the bounds where those values exceed the model error, outside them where they do not
   (every run with the over-speed monitor off, ``LAW_ONLY``);
4. analyses each bag (``puma_osc.analysis.metrics.run_metrics``) and adds the robustness metrics of
   ``robustness_metrics``.

Then it writes (``puma_osc.studies.robustness.report``) OUT/robustness.md (the table: a row per
scenario and controller, and the targets checked one by one), OUT/robustness.json
(every metric, the bounds and gains of each scenario) and the figures
(``puma_osc.studies.robustness.plots``). ``--reuse`` skips the runs whose bags exist already (to
redraw). DDS stays on loopback; --domain-id (default: random in 1..100) is passed to every
bringup. Lockstep: each run starts at t = 0 on its goal, so its numbers are a deterministic
function of the inputs (per machine); the wall time is not deterministic. bringup reports each
run's outcome in its run records (OUT/bags/NAME/runs.json: ``status`` ok or failed, with the
error and the message counts); a controller whose run is not ok (a node that did not come up, a
bag that misses messages) or left no bag is run once more.
"""

import argparse
import json
from pathlib import Path
import sys
import time

import yaml

from puma_osc.analysis import metrics as analysis
from puma_osc.control import bounds as B
from puma_osc.control import gains as GAINS
from puma_osc.experiment.runs import (
    EXPERIMENT,
    analyse_bag,
    domain_id,
    run_bringup,
)
from puma_osc.ros.bag import read_topics
from puma_osc.ros.osc_msgs import decode_estimate
from puma_osc.ros.paths import config_path
from puma_osc.studies.robustness import bounds_cli as bounds_tool
from puma_osc.studies.robustness import report
from puma_osc.studies.robustness.metrics import (
    ADAPTED_INTEGRAL,
    ADAPTED_SCENARIOS,
    CONTROLLERS,
    DEFAULTS_VARIANT,
    PAPER_ADAPTED_VARIANT,
    SURFACE_PANELS,
    TV_WINDOW_S,
    nominal_start,
    robustness_metrics,
)

SCENARIOS = ('nominal', 'payload_0.5kg', 'payload_1kg', 'payload_2kg', 'payload_2.5kg',
             'mass_low', 'mass_high', 'no_rotor_inertia', 'friction', 'rate_10hz',
             'rate_25hz', 'rate_100hz', 'all_errors')
LAMBDA = 35.0  # [1/s] the servo's lambda (config/servo.yaml); read from the params when there
LAW_ONLY = {'overspeed_monitor': False}
"""Servo overrides of every run: the study measures what each law does under a model error, so
the over-speed monitor (a safety net that holds any law that has gone fast: docs/servo-level.md)
is off, as it is for the paper's PD. Lockstep has no loop delay: the delay guard stays on and
never acts."""


def law_only(doc: dict) -> dict:
    """The scenario document with ``LAW_ONLY`` over its servo overrides."""
    return {**doc, 'servo': {**(doc.get('servo') or {}), **LAW_ONLY}}


# -- running --------------------------------------------------------------------------------

def scenario_document(name: str, gains: dict) -> dict:
    """The scenario file's document with ``gains`` as servo_by_controller of both sliding laws."""
    _, doc = bounds_tool.load_scenario(name)
    doc = dict(doc)
    doc['servo_by_controller'] = {c: dict(gains) for c in bounds_tool.SLIDING_CONTROLLERS}
    return law_only(doc)


def _variant_run(sdir: Path, sub: str, doc: dict, controllers, domain_id: int, reuse: bool,
                 say, note: str) -> bool:
    """One more bringup of a scenario's variant in sdir/sub (the scenario file written there),
    retried once; True if it ran."""
    tdir = sdir / sub
    tdir.mkdir(parents=True, exist_ok=True)
    scen = tdir / 'scenario.yaml'
    with open(scen, 'w') as f:
        f.write(f'# written by the robustness study: {note}\n')
        yaml.safe_dump(law_only(doc), f, sort_keys=False)
    todo = [c for c in controllers
            if not (reuse and (tdir / 'bags' / c / 'metadata.yaml').exists())]
    if not todo:
        return False
    say(f'    {note}:')
    for attempt in ('bringup.log', 'bringup-retry.log'):
        _, failed = run_bringup(scen, tdir, todo, domain_id, tdir / attempt, say)
        todo = [c for c in todo if c in failed
                or not (tdir / 'bags' / c / 'metadata.yaml').exists()]
        if not todo:
            break
    return True


def adapted_documents(doc: dict, gains: dict, paper: bool) -> dict:
    """sub-directory -> (scenario document, controllers, {label: controller}) of the adapted
    variants (``ADAPTED_VARIANTS``; with ``paper`` also ``PAPER_ADAPTED_VARIANT``)."""
    base = {k: v for k, v in doc.items() if k != 'servo_by_controller'}
    base['parameter'] = {**(doc.get('parameter') or {}), 'adaptation': True}
    out = {
        'adapted': ({**base, 'servo_by_controller': {'sliding': dict(gains)}},
                    ['sliding', 'velocity_pd'],
                    {'sliding_adapted': 'sliding', 'velocity_pd_adapted': 'velocity_pd'}),
        'adapted_integral': ({**base, 'servo_by_controller': {
            'sliding': {**gains, **ADAPTED_INTEGRAL}}}, ['sliding'],
            {'sliding_adapted_integral': 'sliding'}),
    }
    if paper:
        out['adapted_defaults'] = (base, ['sliding'], {PAPER_ADAPTED_VARIANT: 'sliding'})
    return out


def run_scenario(name: str, out: Path, controllers, domain_id: int, reuse: bool,
                 safety: float, workspace: B.Workspace, defaults: bool = True,
                 say=print, adapted: bool = True) -> tuple:
    """Bounds, gains, bringup and metrics of one scenario (module docstring)."""
    info = bounds_tool.evaluate(name, workspace, safety)
    _, doc = bounds_tool.load_scenario(name)
    stale = bounds_tool.stale_gains(doc, info['gains'])
    if stale:
        say(f'    warning: the generated gains in {info["file"]} are stale ({stale[0]}, ...): '
            f'run `bounds --write {name}`; this run uses the computed ones')
    sdir = out / 'bags' / name
    sdir.mkdir(parents=True, exist_ok=True)
    scen_file = sdir / 'scenario.yaml'
    with open(scen_file, 'w') as f:
        f.write(f'# written by the robustness study for scenario {name}: the scenario file '
                'with the gains of the bounds tool\n')
        yaml.safe_dump(scenario_document(name, info['gains']), f, sort_keys=False)
    servo = bounds_tool.node_params('servo', [doc.get('servo')])
    lam = float(servo.get('lam', LAMBDA))
    vmax = float(servo.get('v_max', 0.381))
    bag_of = {c: sdir / 'bags' / c for c in controllers}
    todo = [c for c in controllers if not (reuse and (bag_of[c] / 'metadata.yaml').exists())]
    t0 = time.monotonic()
    code = None
    if todo:
        code, failed = run_bringup(scen_file, sdir, todo, domain_id, sdir / 'bringup.log', say)
        again = [c for c in todo if c in failed or not (bag_of[c] / 'metadata.yaml').exists()]
        if again:
            say(f'    bringup failed for {again} (exit code {code}): retrying once')
            code, _ = run_bringup(scen_file, sdir, again, domain_id, sdir / 'bringup-retry.log',
                               say)
    ran = bool(todo)
    labels = {c: c for c in controllers}
    if defaults:
        # sliding once more, with the servo's default gains: no servo_by_controller
        tdir = sdir / 'defaults'
        tdir.mkdir(parents=True, exist_ok=True)
        defaults_file = tdir / 'scenario.yaml'
        with open(defaults_file, 'w') as f:
            f.write(f'# written by the robustness study for scenario {name}: the scenario '
                    "with the servo's default gains\n")
            yaml.safe_dump(law_only({k: v for k, v in doc.items()
                                     if k != 'servo_by_controller'}), f, sort_keys=False)
        bag_of[DEFAULTS_VARIANT] = tdir / 'bags' / 'sliding'
        labels[DEFAULTS_VARIANT] = 'sliding'
        if not (reuse and (bag_of[DEFAULTS_VARIANT] / 'metadata.yaml').exists()):
            say("    sliding with the servo's default gains:")
            for attempt in ('bringup.log', 'bringup-retry.log'):
                _, failed = run_bringup(defaults_file, tdir, ['sliding'], domain_id,
                                        tdir / attempt, say)
                if not failed and (bag_of[DEFAULTS_VARIANT] / 'metadata.yaml').exists():
                    break
            ran = True
    adapted_info = None
    if adapted and name in ADAPTED_SCENARIOS:
        adapted_info = bounds_tool.evaluate_adapted(name, workspace, safety)
        for sub, (vdoc, ctrls, labels_of) in adapted_documents(
                doc, adapted_info['gains'], name == 'nominal').items():
            ran |= _variant_run(sdir, sub, vdoc, ctrls, domain_id, reuse, say,
                                f'{", ".join(labels_of)} (adaptation on)')
            for label, law in labels_of.items():
                bag_of[label] = sdir / sub / 'bags' / law
                labels[label] = law
    timing = sdir / 'timing.json'
    if ran:
        timing.write_text(json.dumps({'runs_wall_s': time.monotonic() - t0}) + '\n')
    runs_wall = json.loads(timing.read_text())['runs_wall_s'] if timing.exists() else None
    runs, series = {}, {}
    for c, law in labels.items():
        if not (bag_of[c] / 'metadata.yaml').exists():
            runs[c] = {'controller': law, 'error': f'no bag (bringup exit code {code}; see '
                       f'{bag_of[c].parent.parent / "bringup.log"})'}
            continue
        run_file = bag_of[c].parent / f'{law}.run.json'
        run = json.loads(run_file.read_text()) if run_file.exists() else {}
        m, s = analyse_bag(bag_of[c], law, vmax, until_ns=run.get('recorded_until_ns'))
        m['label'] = c
        runs[c], series[c] = m, s
        if run:
            m['arrived_1mm'] = run.get('arrived')
    start = nominal_start()
    for c, s in series.items():
        runs[c].update(robustness_metrics(s, lam, start))
    if adapted_info is not None:
        info['adapted'] = adapted_info
    info.update({'name': name, 'lambda': lam, 'runs': runs,
                 'gains_file_current': not stale, 'runs_wall_s': runs_wall,
                 'bringup_exit_code': code})
    return info, series


# -- main -----------------------------------------------------------------------------------

def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='robustness', description=__doc__.split('\n')[0])
    ap.add_argument('--out', default='results/robustness', help='output directory')
    ap.add_argument('--scenarios', nargs='+', default=list(SCENARIOS), metavar='NAME')
    ap.add_argument('--controllers', nargs='+', default=list(CONTROLLERS), metavar='C')
    ap.add_argument('--domain-id', type=int, help='ROS_DOMAIN_ID (default: random in 1..100)')
    ap.add_argument('--reuse', action='store_true', help='reuse existing bags (redraw only)')
    ap.add_argument('--no-defaults', action='store_true',
                    help="skip the extra sliding run with the servo's default gains")
    ap.add_argument('--no-adapted', action='store_true',
                    help='skip the runs with the parameter level adapting')
    ap.add_argument('--safety', type=float, default=1.2,
                    help="factor on the discrete-time switch's share of alpha_0 (bounds --safety)")
    ns = ap.parse_args(argv)
    out = Path(ns.out)
    out.mkdir(parents=True, exist_ok=True)
    domain = domain_id(ns.domain_id)
    workspace = B.Workspace()
    print(f'robustness: {len(ns.scenarios)} scenarios x {len(ns.controllers)} controllers, '
          f'lockstep, ROS_DOMAIN_ID={domain}, output {out}')
    t_start = time.monotonic()
    results, kept = [], {}
    keep_series = {'nominal', 'payload_2kg', *SURFACE_PANELS, *ADAPTED_SCENARIOS}
    estimates = {}
    for i, name in enumerate(ns.scenarios):
        t = time.monotonic()
        elapsed = t - t_start
        eta = '' if i == 0 else f', ~{elapsed / i * (len(ns.scenarios) - i) / 60:.1f} min left'
        print(f'[{i + 1}/{len(ns.scenarios)}] {name} (elapsed {elapsed / 60:.1f} min{eta})',
              flush=True)
        try:
            info, series = run_scenario(name, out, ns.controllers, domain, ns.reuse, ns.safety,
                                        workspace, defaults=not ns.no_defaults,
                                        adapted=not ns.no_adapted)
        except Exception as e:  # noqa: BLE001 - one scenario's failure is reported, not fatal
            print(f'    FAILED: {type(e).__name__}: {e}', flush=True)
            results.append({'name': name, 'error': f'{type(e).__name__}: {e}', 'runs': {},
                            'bounds': None, 'gains': None})
            continue
        results.append(info)
        if name in keep_series:
            kept[name] = series
        bag = out / 'bags' / name / 'adapted' / 'bags' / 'sliding'
        if 'sliding_adapted' in series and (bag / 'metadata.yaml').exists():
            estimates[name] = [decode_estimate(m.msg) for m in
                               read_topics(bag, ['/osc/estimate'])['/osc/estimate']]
        if PAPER_ADAPTED_VARIANT in series:
            info['paper_adapted'] = report.compare_with_paper(series[PAPER_ADAPTED_VARIANT])
        s = info['runs'].get('sliding') or {}
        pd = info['runs'].get('pd') or {}
        print(f'    done in {time.monotonic() - t:.0f} s; sliding: path '
              f'{report.mm(s.get("path_deviation_max_m"))} mm, final '
              f'{report.mm(s.get("final_error_m"))} mm; pd: path '
              f'{report.mm(pd.get("path_deviation_max_m"))} '
              'mm', flush=True)
    ok = [r for r in results if 'error' not in r]
    wall = time.monotonic() - t_start
    targets = report.check_targets(ok)
    figs = report.draw(out, ok, kept)
    figs += report.draw_adaptation(out, kept, estimates, vmax=GAINS.V_MAX)
    doc = {'generated_by': 'python -m puma_osc.studies.robustness.run', 'experiment': EXPERIMENT,
           'mode': 'lockstep', 'wall_time_s': wall, 'controllers': ns.controllers,
           'tv_window_s': TV_WINDOW_S, 'targets': targets,
           'scenarios': [{k: v for k, v in r.items()} for r in results]}
    (out / 'robustness.json').write_text(json.dumps(analysis.json_ready(doc), indent=1) + '\n')
    experiment = yaml.safe_load(config_path('experiments', f'{EXPERIMENT}.yaml').read_text())
    report.write_markdown(out / 'robustness.md', ok, targets, wall, figs, experiment)
    failed = [r['name'] for r in results if 'error' in r]
    print(f'robustness: wrote {out / "robustness.md"}, {out / "robustness.json"} and '
          f'{len(figs)} figures in {wall / 60:.1f} min'
          + (f'; FAILED scenarios: {failed}' if failed else ''))
    for t in targets:
        if t['target'].startswith('adapted:'):
            verdict = '-' if t['met'] is None else ('met' if t['met'] else 'MISSED')
            print(f'  {verdict:6s} {t["target"]} [{t["scenario"]}]: {t["value"]}')
    met = sum(1 for t in targets if t['met'])
    print(f'robustness: {met} of {len(targets)} target checks met')
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
