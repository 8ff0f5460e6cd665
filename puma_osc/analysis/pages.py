"""The generated blocks of README.md and docs/*.md, made from the committed results.

    python -m puma_osc.analysis.pages            # rewrite every generated block
    python -m puma_osc.analysis.pages --check    # exit 1 and name each stale block

A page is prose around blocks delimited by HTML comments::

    <!-- generated: paper-table -->
    ... (written by this module) ...
    <!-- end generated -->

Each block name maps to a function of ``BLOCKS`` that makes its text from the committed JSON
files under results/ (``metrics.json``, ``runs.json``, ``robustness.json``, ``rates.json``,
``switch.json``, the two-host study's files), from the parameter tables of the nodes, or from
the named target constants of ``puma_osc.analysis.fidelity`` and the benchmarks (read from
their source with ``ast``: this floor does not import the benchmarks). A page names what it
shows; the numbers come from here.

The number rule (``hand_typed``, checked by test/test_pages.py): outside generated blocks,
fenced code blocks and inline code, a page types no number followed by a unit of measurement
(``UNITS``: mm, ms, us, %, m/s, m/s^2, N m, Hz, ticks/s, ...). A measured figure belongs in a
generated block; a figure that is a specification (a rate the paper sets, a parameter's default,
a size in a command) may stand in prose only when ``ALLOWED`` lists it with the reason. Plain
numbers without a unit (equation numbers, joint numbers, counts of scenarios) and lengths in
metres or seconds of a set-up (a 0.30 m move, a 0.5 s cut) are not checked.
"""

import argparse
import ast
import json
import math
from pathlib import Path
import re
import sys

from puma_osc.analysis import fidelity

ROOT = Path(__file__).resolve().parents[2]

BLOCK = re.compile(r'(<!-- generated: ([a-z0-9-]+) -->\n)(.*?)(<!-- end generated -->)', re.S)

UNITS = (r'mm', r'ms', r'us', r'µs', r'%', r'm/s\^2', r'm/s', r'N m/s', r'N m', r'Nm', r'kHz',
         r'Hz', r'ticks/s', r'steps/s', r'MiB', r'KiB')
"""Units of a measured figure; a number followed by one of them is checked."""

_NUMBER = r'\d+(?:[.,]\d+)*(?:e[-+]?\d+)?'
FIGURE = re.compile(
    rf'(?<![\w.^/]){_NUMBER}(?:\s*(?:-|/|to)\s*{_NUMBER})*\s*(?:{"|".join(UNITS)})(?![\w])')
"""A number (or a range or pair of numbers) with a unit of ``UNITS``."""

ALLOWED = {
    '100 Hz': 'the servo rate the paper sets (the servo default)',
    '50 Hz': 'the parameter-level rate the paper sets (its default)',
    '1 kHz': "the sim's physics and joint-state rate (sim default), a rate the rate study sets",
    '500 Hz': 'a servo rate the rate study sets',
    '0.381 m/s': 'V_max of Table 1 (15 in/s)',
    '0.5 ms': "the servo's real-time trigger slack, half a joint-state sample",
    '4 MiB': 'the socket buffers config/fastdds.xml asks for',
}
"""Specifications that may stand in prose: parameters, rates and targets, not measurements."""


class PagesError(Exception):
    """A page names a block this module does not know, or a results file is missing."""


# -- reading the results ----------------------------------------------------------------------

def _json(root: Path, rel: str):
    path = root / rel
    if not path.is_file():
        raise PagesError(f'{rel}: missing (run the target that writes it)')
    return json.loads(path.read_text())


def _runs(root: Path, rel: str) -> list:
    return _json(root, rel)['runs']


def _run(runs: list, **match) -> dict:
    for r in runs:
        if all(r.get(k) == v for k, v in match.items()):
            return r
    raise PagesError(f'no run with {match}')


def constant(rel: str, name: str, root: Path = ROOT):
    """The literal value of a module-level constant of a source file (without importing it)."""
    tree = ast.parse((root / rel).read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == name for t in node.targets):
            return ast.literal_eval(node.value)
    raise PagesError(f'{rel}: no constant {name}')


# -- formatting -------------------------------------------------------------------------------

def num(v, digits: int = 3) -> str:
    """A number to ``digits`` significant digits ('-' for None, '0' for zero)."""
    if v is None:
        return '-'
    if isinstance(v, bool):
        return 'yes' if v else 'no'
    if v == 0:
        return '0'
    a = abs(v)
    if a < 1e-3 or a >= 1e5:
        return f'{v:.{max(digits - 1, 0)}e}'
    text = f'{v:.{digits}g}'
    if 'e' in text:
        text = f'{v:.0f}'
    return text


ZERO_M = 1e-9
"""[m] a length below this (floating-point residue of an exact zero) is written 0."""


def mm(v_m, digits: int = 3) -> str:
    """A length [m] in millimetres."""
    return '-' if v_m is None else num(v_m * 1e3, digits)


def mm0(v_m, digits: int = 3) -> str:
    """A length [m] in millimetres, 0 below ``ZERO_M``."""
    return '-' if v_m is None else '0' if abs(v_m) < ZERO_M else mm(v_m, digits)


def tiny(v, unit: str, below: float = 1e-9) -> str:
    """'< 1e-12 m' style for a value at the floating-point floor, else the value."""
    if v is None:
        return '-'
    if abs(v) < below:
        exp = int(f'{abs(v):e}'.split('e')[1]) + 1 if v else -15
        return f'< 1e{exp} {unit}'
    return f'{num(v)} {unit}'


def table(head: list, rows: list) -> str:
    out = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    out += ['| ' + ' | '.join(str(c) for c in row) + ' |' for row in rows]
    return '\n'.join(out) + '\n'


def yes(v) -> str:
    return '-' if v is None else ('yes' if v else 'no')


def met(v) -> str:
    return {True: 'met', False: '**missed**', None: '-'}[v]


# -- the paper's experiment -------------------------------------------------------------------

PAPER_LAYER_ENTRY_S = 0.055
"""[s] the paper's report (section 4): u_L brings s inside its layer within this time."""

_PAPER_ROWS = (
    ('boundary layer entered [s]', lambda r: num(r['boundary_layer_entry_s'], 2)),
    ('largest abs(s) / phi after reaching the layer',
     lambda r: num(r['s_over_phi_after_reaching'])),
    ('largest path deviation [mm]', lambda r: mm(r['path_deviation_max_m'])),
    ('cruise speed / V_max', lambda r: num(r['cruise_speed_ratio'], 4)),
    ('overshoot along the line [mm]', lambda r: mm0(r['overshoot_m'])),
    ('final error', lambda r: tiny(r['final_error_m'], 'm')),
    ('settled to 1 mm after [s]', lambda r: num(r['settle_time_s'], 2)),
    ('torque saturation (fraction of ticks)', lambda r: num(r['saturation_fraction'], 2)),
    ('peak torque, joint 2 [N m]', lambda r: num(r['peak_torque_nm'][1], 4)),
    ('torque variation [N m/s]', lambda r: num(r['torque_total_variation_nm_per_s'])),
)


def _paper_runs(root: Path) -> list:
    lock = _runs(root, 'results/paper-lockstep/metrics.json')
    real = _runs(root, 'results/paper/metrics.json')
    return [('sliding, lockstep', _run(lock, controller='sliding')),
            ('sliding, real time', _run(real, controller='sliding')),
            ('PD (13), lockstep', _run(lock, controller='pd')),
            ('PD (13), real time', _run(real, controller='pd'))]


def _sliding_only(label: str, row: str) -> bool:
    return label.startswith('PD') and ('layer' in row or 'abs(s)' in row or 'cruise' in row)


def paper_summary(root: Path) -> str:
    runs = _paper_runs(root)
    keep = (0, 2, 3, 4, 6, 7, 9)
    rows = []
    for i in keep:
        name, f = _PAPER_ROWS[i]
        rows.append([name] + ['-' if _sliding_only(lab, name) else f(r) for lab, r in runs])
    verdict = []
    for mode, (_, sliding), (_, pd) in (('lockstep', runs[0], runs[2]),
                                         ('real time', runs[1], runs[3])):
        checks = fidelity.check(sliding, pd)
        n = sum(1 for t in checks if t['met'] is True)
        verdict.append(f'{n} of {len(checks)} in {mode}')
    return table([''] + [lab for lab, _ in runs], rows) + (
        f"\nFidelity targets (`puma_osc/analysis/fidelity.py`) met: {', '.join(verdict)}.\n")


def paper_table(root: Path) -> str:
    runs = _paper_runs(root)
    rows = [['starts outside the boundary layer'] +
            [('-' if lab.startswith('PD') else yes(r['starts_outside_boundary_layer']))
             for lab, r in runs]]
    for name, f in _PAPER_ROWS:
        rows.append([name] + ['-' if _sliding_only(lab, name) else f(r) for lab, r in runs])
    rows.append(['servo / parameter rate [Hz]'] +
                [f"{num(r['servo_rate_hz'], 4)} / {num(r['parameter_rate_hz'], 3)}"
                 for _, r in runs])
    rows.append(['joint state -> torque at the recorder, p50 / p99 [ms]'] +
                [('- (sim time)' if r['latency_p50_ms'] is None else
                  f"{num(r['latency_p50_ms'], 2)} / {num(r['latency_p99_ms'], 2)}")
                 for _, r in runs])
    rows.append(['sim overruns, largest physics lag [ms], watchdog trips, servo holds'] +
                [('- (sim time)' if r['mode'] == 'lockstep' else
                  f"{r['sim_overruns']}, {num(r['sim_max_lag_ms'], 2)}, {r['watchdog_trips']}, "
                  f"{r['hold_ticks']}") for _, r in runs])
    text = table([''] + [lab for lab, _ in runs], rows)
    return text + (f'\nThe paper reports the layer entered within {PAPER_LAYER_ENTRY_S:g} s '
                   '(`PAPER_LAYER_ENTRY_S`) and a straight line at V_max.\n')


def fidelity_targets(root: Path) -> str:
    lock = _runs(root, 'results/paper-lockstep/metrics.json')
    real = _runs(root, 'results/paper/metrics.json')
    checks = [fidelity.check(_run(runs, controller='sliding'), _run(runs, controller='pd'))
              for runs in (lock, real)]
    rows = []
    for a, b in zip(*checks, strict=True):
        def value(t):
            v = t['value']
            if t['target'].startswith('cruise'):
                return num(v, 4)
            return num(v, 3) if isinstance(v, float) else yes(v) if isinstance(v, bool) else v
        rows.append([a['target'], a['limit'], value(a), met(a['met']), value(b), met(b['met'])])
    head = ['target (`puma_osc/analysis/fidelity.py`)', 'limit', 'lockstep', '', 'real time', '']
    return table(head, rows)


def paper_counts(root: Path) -> str:
    topics = ('/joint_states', '/joint_torques', '/osc/dynamics', '/osc/state', '/osc/goal',
              '/osc/goal_status', '/clock', '/sim/stats', '/robot_description')
    rows = []
    for target, rel in (('make demo', 'results/paper/runs.json'),
                        ('make demo-lockstep', 'results/paper-lockstep/runs.json'),
                        ('make demo-spatial', 'results/spatial/runs.json')):
        for run in _json(root, rel)['runs']:
            msgs = run['messages']
            cells = []
            for t in topics:
                m = msgs.get(t)
                if not m or not m.get('published'):
                    cells.append('-')
                elif m['published'] == m['recorded']:
                    cells.append(str(m['recorded']))
                else:
                    cells.append(f"{m['recorded']} of {m['published']}")
            rows.append([f"`{target}`, {run['controller']}"] + cells +
                         [yes(run['messages_complete'])])
    return table(['run'] + [f'`{t}`' for t in topics] + ['complete'], rows)


# -- the other experiments --------------------------------------------------------------------

def spatial_table(root: Path) -> str:
    runs = _runs(root, 'results/spatial/metrics.json')
    rs = [_run(runs, controller='sliding'), _run(runs, controller='velocity_pd')]
    is_pd = (False, True)

    def row(name, f, sliding_only=False):
        return [name] + ['-' if sliding_only and p else f(r)
                         for r, p in zip(rs, is_pd, strict=True)]
    rows = [
        row('distance [m]', lambda r: num(r['distance_m'])),
        row('boundary layer entered [s]', lambda r: num(r['boundary_layer_entry_s'], 2), True),
        row('largest abs(s) / phi after reaching', lambda r: num(r['s_over_phi_after_reaching']),
            True),
        row('largest path deviation [mm]', lambda r: mm(r['path_deviation_max_m'])),
        row('cruise speed / V_max', lambda r: num(r['cruise_speed_ratio'], 4)),
        row('overshoot [mm]', lambda r: mm0(r['overshoot_m'])),
        row('final position / orientation error',
            lambda r: f"{tiny(r['final_error_m'], 'm')} / "
                      f"{tiny(r['final_orientation_error_rad'], 'rad')}"),
        row('settled to 1 mm after [s]', lambda r: num(r['settle_time_s'], 2)),
        row('torque saturation (fraction of ticks)', lambda r: num(r['saturation_fraction'])),
        row('peak torques, joints 1-6 [N m]',
            lambda r: ', '.join(num(t, 3) for t in r['peak_torque_nm'])),
        row('torque variation [N m/s]', lambda r: num(r['torque_total_variation_nm_per_s'])),
    ]
    return table(['', 'sliding (lockstep)', 'velocity PD (lockstep)'], rows)


ROBUSTNESS_SELECTION = ('nominal', 'mass_low', 'mass_high', 'payload_2kg', 'friction',
                        'rate_10hz', 'no_rotor_inertia', 'all_errors')


def robustness_table(root: Path) -> str:
    data = _json(root, 'results/robustness/robustness.json')
    by = {s['scenario']: s for s in data['scenarios']}
    rows = []
    for name in ROBUSTNESS_SELECTION:
        s = by[name]
        runs = s['runs']

        def dev(c, runs=runs):
            r = runs[c]
            return f"{mm(r['path_deviation_max_m'])} / {mm(r['final_error_m'])}"
        sgn, bl = runs['sliding_sgn'], runs['sliding']
        ratio = sgn['torque_tv_window_nm_per_s'] / bl['torque_tv_window_nm_per_s']
        rows.append([f"{name}: {s['description']}", dev('sliding'), dev('velocity_pd'),
                     dev('pd'), dev('sliding_defaults'), f'{num(ratio, 2)}x'])
    head = ['scenario', 'sliding (bounds gains)', 'velocity PD', 'PD (13)',
            'sliding (default gains)', 'sgn(s) torque variation / layer']
    note = ('\nEach cell: largest path deviation / final error [mm]. The whole matrix: '
            '[`results/robustness/robustness.md`](../results/robustness/robustness.md).\n')
    return table(head, rows) + note


def robustness_targets(root: Path) -> str:
    data = _json(root, 'results/robustness/robustness.json')
    targets = data['targets']
    n_met = sum(1 for t in targets if t['met'])
    lines = [f'{n_met} of {len(targets)} target checks met '
             f"({len(data['scenarios'])} scenarios). The misses:", '']
    lines += [f"- {t['scenario']}: {t['target']} ({t['value']})"
              for t in targets if not t['met']]
    return '\n'.join(lines) + '\n'


ADAPTATION_RUNS = ('sliding', 'sliding_adapted', 'sliding_adapted_integral', 'velocity_pd',
                   'velocity_pd_adapted', 'sliding_defaults_adapted')
"""The runs the adaptation page shows, fixed model first (results/robustness)."""


def adaptation_table(root: Path) -> str:
    data = _json(root, 'results/robustness/robustness.json')
    rows = []
    for s in data['scenarios']:
        if not s.get('adapted'):
            continue
        for c in ADAPTATION_RUNS:
            r = s['runs'].get(c) or {}
            if 'path_deviation_max_m' not in r:
                continue
            rot = r['final_orientation_error_rad']
            rows.append([s['scenario'], c, mm(r['path_deviation_max_m']),
                         num(r.get('cruise_speed_ratio'), 4),
                         num(r['peak_speed_mps'] / r['vmax_mps'], 3),
                         mm(r['final_error_m']),
                         '-' if rot is None else num(math.degrees(rot), 2),
                         num(100 * r['saturation_fraction'], 2)])
    head = ['scenario', 'run', 'path dev. [mm]', 'cruise / V_max', 'peak / V_max',
            'final err. [mm]', 'final theta err. [deg]', 'sat. [%]']
    return table(head, rows)


def adaptation_gains(root: Path) -> str:
    data = _json(root, 'results/robustness/robustness.json')
    rows = []
    for s in data['scenarios']:
        a = s.get('adapted')
        if not a:
            continue
        g, ga = s['gains'], a['gains']
        rows.append([s['scenario'], f"{num(g['beta_0'])} / {num(ga['beta_0'])}",
                     f"{num(g['alpha_0_position'])} / {num(ga['alpha_0_position'])}",
                     f"{num(a['k_unknown_model']['cruise'])} / {num(a['k_adapted']['cruise'])}"
                     f" ({num(a['k_ratio']['cruise'], 2)}x)",
                     f"{num(a['k_unknown_model']['switch'])} / {num(a['k_adapted']['switch'])}"
                     f" ({num(a['k_ratio']['switch'], 2)}x)"])
    head = ['scenario', 'beta_0 unknown / adapted', 'alpha_0 position unknown / adapted '
            '[m/s^2]', 'k at cruise unknown / adapted [m/s^2]',
            'k at the switch unknown / adapted [m/s^2]']
    return table(head, rows)


def adaptation_targets(root: Path) -> str:
    data = _json(root, 'results/robustness/robustness.json')
    targets = [t for t in data['targets'] if t['target'].startswith('adapted:')]
    rows = [[t['scenario'], t['target'].removeprefix('adapted: '), t['value'], met(t['met'])]
            for t in targets]
    n_met = sum(1 for t in targets if t['met'])
    return (f'{n_met} of {len(targets)} checks met.\n\n'
            + table(['scenario (run)', 'target', 'measured', ''], rows))


def _pickup(root: Path) -> dict:
    return _json(root, 'results/payload/payload.json')


def pickup_table(root: Path) -> str:
    """The pick-up experiment's variants (results/payload/payload.json) with their targets."""
    data = _pickup(root)
    rows = []
    for label, v in data['variants'].items():
        checks = data['checks'].get(label) or []
        rows.append([label, num(v['final_mass_kg'], 4),
                     '-' if v['learn_from_move_s'] is None else num(v['learn_from_move_s'], 3),
                     ' / '.join(mm(m['path_deviation_max_m']) for m in v['moves']),
                     mm(v['final_error_m']), num(v['peak_speed_over_vmax'], 4),
                     ', '.join(f"{what.split(' [')[0]}: {met(ok)}"
                               for what, _, _, ok in checks) or 'baseline, no target'])
    failed = f"\n\nFailed runs (no analysis): {', '.join(data['failed'])}." \
        if data['failed'] else ''
    return table(['variant', 'final mass [kg]', 'within 5 % after [s of the next move]',
                  'path deviation per move [mm]', 'final error [mm]', 'peak speed / V_max',
                  'targets'], rows) + failed


def pickup_targets(root: Path) -> str:
    """The targets of the pick-up (named constants of puma_osc/studies/payload.py)."""
    t = _pickup(root)['targets']
    n = _pickup(root)['noise']
    return (f"After the pick-up, in every adaptive variant: the mass estimate within 5 % of the "
            f"plant's within {num(t['learn_s'])} s of the next move, that move's path deviation "
            f"<= {mm(t['next_path_m'])} mm. With the sim's noise (velocity std "
            f"{num(n['velocity_noise_std'])} rad/s, effort std {num(n['effort_noise_std'])} N m, "
            f"seed {n['noise_seed']}): every move after the pick-up <= {mm(t['noise_path_m'])} mm "
            f"from its line, the final error <= {mm(t['noise_final_m'])} mm.\n")


def obstacle_table(root: Path) -> str:
    runs = _runs(root, 'results/obstacle/metrics.json')
    rows = []
    for r in runs:
        machine = '-' if r['mode'] == 'lockstep' else (
            f"{r['sim_overruns']} / {num(r['sim_max_lag_ms'], 2)} / {r['watchdog_trips']} / "
            f"{r['hold_ticks']}")
        rows.append([r['experiment'].removeprefix('obstacle_'), r['label'],
                     mm(r['min_clearance_m']), num(r['min_clearance_over_rho_0'], 2),
                     yes(r['contact']), yes(r['arrived']), mm(r['final_error_m']),
                     num(r['duration_s']) if r['arrived'] else '-', num(r['path_length_m']),
                     num(100 * r['peak_torque_fraction']), num(r['saturation_fraction']),
                     yes(r['stalled']), machine])
    head = ['experiment', 'run', 'min clearance [mm]', '/ rho_0', 'contact', 'arrived',
            'final error [mm]', 'arrival [s]', 'path [m]', 'peak torque [% of max]',
            'saturation', 'stalled', 'overruns / largest lag [ms] / watchdog trips / holds']
    return table(head, rows)


def stall_summary(root: Path) -> str:
    data = _json(root, 'results/obstacle/stall_map.json')
    rows = []
    for response in ('hold', 'escape'):
        ps = [p for p in data['placements'] if p.get('stall_response') == response]
        arrived = [p for p in ps if p.get('arrived')]
        least = min((p['min_clearance_m'] for p in arrived), default=None)
        rows.append([response, len(ps), len(arrived), sum(1 for p in ps if p.get('stalled')),
                     sum(1 for p in ps if p.get('contact')), mm(least)])
    refused = sum(1 for p in data['placements'] if p.get('goal_refused'))
    head = ['stall_response', 'placements run', 'arrived', 'stalled', 'contact',
            'least clearance of an arrival [mm]']
    return table(head, rows) + f'\n{refused} placements were refused as goals.\n'


# -- the servo level --------------------------------------------------------------------------

SWITCH_VARIANTS = {
    'paper_filter_sigma': "the paper's kink, filter on sigma",
    'paper_filter_nu_dot': 'the kink, filter on nudot',
    'paper_no_filter': 'the kink, no filter',
    'c1_profile': '**C^1 profile, no filter (default)**',
    'c1_profile_filter_sigma': 'C^1 profile, filter on sigma',
}


def _margin_target(root: Path) -> float:
    return constant('puma_osc/studies/switch.py', 'MARGIN_TARGET', root)


def switch_table(root: Path) -> str:
    runs = _runs(root, 'results/switch/switch.json')
    rows = []
    for r in runs:
        rows.append([SWITCH_VARIANTS.get(r['variant'], r['variant']),
                     'lockstep' if r['mode'] == 'lockstep' else 'real time',
                     num(r['s_over_phi_after_reaching']), num(r['cruise_speed_ratio'], 5),
                     mm0(r['overshoot_m']), num(r['peak_u_hat_mps2']), num(r['max_u_step_mps2']),
                     num(r['torque_total_variation_nm_per_s']), num(r['settle_time_s'], 2)])
    head = ['variant', 'mode', 'max abs(s) / phi after reaching', 'cruise / V_max',
            'overshoot [mm]', 'peak abs(u_hat) [m/s^2]', 'largest step of u [m/s^2]',
            'torque variation [N m/s]', 'settled [s]']
    target = _margin_target(root)
    default = [r for r in runs if r['variant'] == 'c1_profile']
    ok = all(r['s_over_phi_after_reaching'] <= target for r in default)
    return table(head, rows) + (
        f'\nThe margin target (`MARGIN_TARGET` of `puma_osc/studies/switch.py`): max abs(s) / '
        f'phi <= {target:g} after reaching, for the default in both modes: {met(ok)}.\n')


def rates_lockstep(root: Path) -> str:
    runs = _json(root, 'results/rates/rates.json')['lockstep']
    rows = []
    pairs = sorted({(r['servo_rate_set_hz'], r['parameter_rate_set_hz']) for r in runs})
    for servo, param in pairs:
        s = _run(runs, controller='sliding', servo_rate_set_hz=servo,
                 parameter_rate_set_hz=param)
        v = _run(runs, controller='velocity_pd', servo_rate_set_hz=servo,
                 parameter_rate_set_hz=param)
        rows.append([f'{servo:g} / {param:g}', mm(s['path_deviation_max_m']),
                     num(s['s_over_phi_after_reaching']), mm0(s['overshoot_m']),
                     num(s['peak_torque_nm'][1]), num(s['torque_total_variation_nm_per_s']),
                     num(s['settle_time_s'], 2),
                     f"{mm(v['path_deviation_max_m'])} / {mm(v['overshoot_m'])}"])
    head = ['servo / parameter [Hz]', 'sliding: path dev. [mm]', 'max abs(s) / phi',
            'overshoot [mm]', 'peak tau_2 [N m]', 'torque variation [N m/s]', 'settled [s]',
            'velocity PD: path dev. / overshoot [mm]']
    return table(head, rows)


def rates_realtime(root: Path) -> str:
    runs = _json(root, 'results/rates/rates.json')['realtime']
    rows = []
    for r in runs:
        rate = r['servo_rate_set_hz']
        rows.append([f"{rate:g} / {r['parameter_rate_set_hz']:g}",
                     f"{num(r['servo_rate_hz'], 4)} ({num(100 * r['servo_rate_hz'] / rate, 3)} %)",
                     f"{num(r['jitter_p50_ms'], 2)} / {num(r['jitter_p99_ms'], 3)}",
                     f"{num(r['latency_p50_ms'], 2)} / {num(r['latency_p99_ms'], 3)}",
                     r['holds_in_move'], f"{r['sim_overruns']} / {num(r['sim_max_lag_ms'], 2)}",
                     mm(r['path_deviation_max_m']), num(r['s_over_phi_after_reaching'])])
    head = ['servo / parameter [Hz]', 'achieved rate [Hz]', 'jitter p50 / p99 [ms]',
            'latency p50 / p99 [ms]', 'holds in the move', 'sim overruns / largest lag [ms]',
            'path dev. [mm]', 'max abs(s) / phi']
    targets = constant('puma_osc/bench/graph.py', 'TARGETS', root)
    verdicts = []
    for r in runs:
        rate = r['servo_rate_set_hz']
        checks = (r['servo_rate_hz'] >= targets['rate_fraction'] * rate,
                  r['latency_p50_ms'] <= targets['latency_p50_ms'], r['holds_in_move'] == 0)
        verdicts.append(f'{rate:g} Hz: rate {met(checks[0])}, latency {met(checks[1])}, '
                        f'holds {met(checks[2])}')
    return table(head, rows) + (
        f"\nTargets (`TARGETS` of `puma_osc/bench/graph.py`): an achieved rate of at least "
        f"{100 * targets['rate_fraction']:g} % of the set rate, latency p50 <= "
        f"{targets['latency_p50_ms']:g} ms, no hold during the move. "
        + '; '.join(verdicts) + '.\n')


# -- two hosts --------------------------------------------------------------------------------

def _pct(d, keys=('p50', 'p99', 'max')) -> str:
    return ' / '.join(num(d.get(k), 3) for k in keys) if d else '-'


def two_hosts_table(root: Path) -> str:
    data = _json(root, 'results/two-hosts/metrics.json')
    runs, targets = data['runs'], data['targets']
    rows = []
    for layout in ('single', 'paper', 'model'):
        for mode in ('realtime', 'lockstep'):
            s = _run(runs, layout=layout, mode=mode, controller='sliding')
            p = _run(runs, layout=layout, mode=mode, controller='pd')
            t = _run(targets, layout=layout, mode=mode)
            rt = s.get('sim_realtime') or {}
            age = s.get('dynamics_age_ms') or {}
            rows.append([layout, 'lockstep' if mode == 'lockstep' else 'real time',
                         mm(s['path_deviation_max_m']), num(s['cruise_speed_ratio'], 5),
                         num(s['boundary_layer_entry_s'], 2), mm(p['path_deviation_max_m']),
                         'all met' if t['all_met'] else 'missed', _pct(age),
                         ('-' if s['latency_p50_ms'] is None else
                          f"{num(s['latency_p50_ms'], 2)} / {num(s['latency_p99_ms'], 2)}"),
                         yes(s['bag_complete'] and p['bag_complete']),
                         '-' if mode == 'lockstep' else
                         f"{rt.get('rtf', '-')}, {rt.get('overruns', '-')}, {s['hold_ticks']}"])
    head = ['layout', 'mode', 'sliding path dev. [mm]', 'cruise / V_max', 'layer entered [s]',
            'PD path dev. [mm]', 'fidelity targets', 'dynamics age p50 / p99 / max [ms]',
            'state -> torque p50 / p99 [ms]', 'bags complete', 'sim RTF, overruns, holds']
    return table(head, rows)


def two_hosts_cuts(root: Path) -> str:
    data = _json(root, 'results/two-hosts/metrics.json')
    rows = []
    for c in data['cuts']:
        sv, arm = c['servo'], c['arm']
        if sv['held'] and c['host'] != 'esprit':
            statuses = ', '.join(map(str, sv['hold_statuses']))
            hold = f"{num(sv['hold_after_down_ms'], 2)} ms (status {statuses})"
            fresh = f"{num(sv['fresh_after_up_ms'], 3)} ms"
        else:
            hold = (f"none in the cut: {mm(c['progress_in_cut_m'])} of "
                    f"{mm(c['expected_progress_m'])} mm moved")
            fresh = '-'
        braked = ('-' if arm['max_speed_braked_rad_s'] is None else
                  f"{num(arm['max_speed_braked_rad_s'], 2)} rad/s")
        gaps = ', '.join(f"{g['missing']} {g['topic']}" for g in c['gaps']) or 'none'
        rows.append([c['label'], hold, fresh, braked, gaps, yes(c['arrived']),
                     yes(c['survived'])])
    head = ['cut', 'servo holds after the cut', 'fresh dynamics after the link is up',
            'joint speed while braked', 'recorder gaps', 'arrived', 'survived']
    return table(head, rows)


def two_hosts_capture(root: Path) -> str:
    data = _json(root, 'results/two-hosts/metrics.json')
    cap = data['capture']
    machine = cap['machine']
    skipped = machine['skipped_interfaces']
    names = ', '.join(i for i in machine['namespace_interfaces'] if i not in skipped)
    lines = [f"- the machine's own interfaces ({names}): {machine['frames']} frames captured, "
             f"{machine['rtps']} RTPS; clean: {yes(cap['machine_clean'])};"]
    for layout, sw in cap['switch'].items():
        lines.append(f'- the switch of the {layout} layout: {sw["frames"]} frames, '
                     f'{sw["rtps"]} RTPS;')
    errs = sum(h.get('RcvbufErrors', 0) for hosts in data['udp_by_layout'].values()
               for h in hosts.values())
    lines.append(f'- UDP receive-buffer errors on every host of every layout: {errs}.')
    return '\n'.join(lines) + '\n'


# -- the servo under delay --------------------------------------------------------------------

def delay_rule(root: Path) -> str:
    """The delay each law tolerates at the servo's default gains (``puma_osc.control.delay``,
    computed from the code, not from a run)."""
    from puma_osc.control import delay as D
    from puma_osc.control.servo_config import SERVO_PARAMETERS, make_servo_config, rule_config
    from puma_osc.core.params import defaults
    rows = []
    for controller in ('sliding', 'velocity_pd', 'pd'):
        cfg = rule_config(make_servo_config({**defaults(SERVO_PARAMETERS),
                                             'controller': controller}))
        kv, kp = D.law_stiffness(controller, cfg.gains)
        tol = D.tolerated_delay(kv, kp)
        lim = cfg.delay
        rows.append([controller, num(kv), num(kp), num(tol * 1e3), num(tol / lim.margin * 1e3),
                     num(tol / lim.margin / lim.min_scale * 1e3)])
    return (table(['law', 'k_v [1/s]', 'k_p [1/s^2]', 'tolerated delay [ms]',
                   'allowed at full bandwidth [ms]', 'holds above [ms]'], rows)
            + f'\nAt the defaults `delay_margin` {num(lim.margin)}, `delay_min_scale` '
            f'{num(lim.min_scale)}, `delay_window_s` {num(lim.window_s)}.\n')


def _starvation(root: Path) -> dict:
    return _json(root, 'results/starvation/starvation.json')


def _largest(rows: list, key: str):
    """The largest ``key`` of the rows that have one (None if none has)."""
    return max((r[key] for r in rows if r[key] is not None), default=None)


def starvation_summary(root: Path) -> str:
    data = _starvation(root)
    lock = [r for r in data['lockstep'] if r['guard']]
    off = [r for r in data['lockstep'] if not r['guard']]
    real = data['realtime']
    t = data['targets']
    lines = [f"Targets (`TARGETS` of `puma_osc/studies/starvation.py`) for every run with the "
             f"guard on: peak tool speed <= {num(t['peak_over_vmax'])} V_max, path deviation <= "
             f"{num(t['path_deviation_mm'])} mm, saturated share of ticks <= "
             f"{num(t['saturation_fraction'])}, and the goal arrived (final error <= "
             f"{num(t['final_error_mm'])} mm) or the servo slowed or held and said why; lockstep"
             f" at 1 kHz with 10 ms of joint-state delay: path <= "
             f"{num(data['lockstep_1khz_10ms_path_mm'])} mm, arrived.", '',
             f"- with the guard: {data['met']} of {data['of']} runs meet every target "
             f"(lockstep {sum(r['met'] for r in lock)} of {len(lock)}, real time "
             f"{sum(r['met'] for r in real)} of {len(real)});"]
    if real:
        worst = max(real, key=lambda r: r['path_deviation_mm'] or 0.0)
        peak = _largest(real, 'peak_over_vmax')
        p99 = _largest(real, 'delay_p99_ms')
        lines.append(f"- real time ({data['runs_per_cell']} runs a cell, up to "
                     f"{max(r['loads'] for r in real)} busy loops): largest path deviation "
                     f"{num(worst['path_deviation_mm'])} mm ({worst['name']}), peak tool speed "
                     f"{num(peak, 4)} V_max, largest delay p99 {num(p99)} ms;")
    key = [r for r in lock if r['servo_rate_hz'] == 1000.0 and r['state_delay_ms'] == 10.0
           and r['command_delay_ms'] == 0.0]
    for r in key:
        lines.append(f"- lockstep, {r['move']} move, 1 kHz, 10 ms of joint-state delay: path "
                     f"{num(r['path_deviation_mm'])} mm, arrived {num(r['arrived'])};")
    for r in off:
        lines.append(f"- without the guard, lockstep, {r['move']} move, {num(r['servo_rate_hz'])}"
                     f" Hz, {num(r['state_delay_ms'])} ms: path {num(r['path_deviation_mm'])} mm,"
                     f" peak {num(r['peak_over_vmax'])} V_max, saturated ticks "
                     f"{num(r['saturation_fraction'])}, arrived {num(r['arrived'])};")
    lines[-1] = lines[-1][:-1] + '.'
    return '\n'.join(lines) + '\n'


# -- headlines for the README -----------------------------------------------------------------

def headlines(root: Path) -> str:
    sp = _run(_runs(root, 'results/spatial/metrics.json'), controller='sliding')
    rob = _json(root, 'results/robustness/robustness.json')
    n_met = sum(1 for t in rob['targets'] if t['met'])
    obs = _runs(root, 'results/obstacle/metrics.json')
    contacts = sum(1 for r in obs if r['contact'])
    least = min(r['min_clearance_m'] for r in obs)
    stalled = sorted({r['experiment'].removeprefix('obstacle_') for r in obs if r['stalled']})
    two = _json(root, 'results/two-hosts/metrics.json')
    two_met = sum(1 for t in two['targets'] if t['all_met'])
    survived = sum(1 for c in two['cuts'] if c['survived'])
    sw = [r for r in _runs(root, 'results/switch/switch.json') if r['variant'] == 'c1_profile']
    rates = _json(root, 'results/rates/rates.json')
    rt = {r['servo_rate_set_hz']: r for r in rates['realtime']}
    khz = rt.get(1000.0)
    pick = _pickup(root)['variants'].get('lockstep-adaptation-on')
    lines = [
        f"- **Spatial** (all six joints, position and orientation): path deviation "
        f"{mm(sp['path_deviation_max_m'])} mm, cruise {num(sp['cruise_speed_ratio'], 4)} V_max; "
        '[docs/spatial.md](docs/spatial.md).',
        f"- **Robustness** ({len(rob['scenarios'])} model-error scenarios x "
        f"{len(rob['scenarios'][0]['runs'])} controllers): "
        f"{n_met} of {len(rob['targets'])} target checks met; "
        '[docs/robustness.md](docs/robustness.md).',
        f"- **Obstacles** (Khatib's potential field, {len(obs)} runs): {contacts} contacts, "
        f'least clearance {mm(least)} mm; a reported local minimum in: '
        f"{', '.join(stalled) or 'none'}; [docs/obstacles.md](docs/obstacles.md).",
        f"- **Two hosts** (ESPRIT and DAPROC in network namespaces): fidelity targets met in "
        f"{two_met} of {len(two['targets'])} layout and mode pairs, {survived} of "
        f"{len(two['cuts'])} link cuts survived; [docs/two-hosts.md](docs/two-hosts.md).",
        '- **Servo level, switch**: the C^1 speed profile keeps max abs(s) / phi at '
        + ' and '.join(num(r['s_over_phi_after_reaching']) for r in sw)
        + ' (lockstep, real time); [docs/servo-level.md](docs/servo-level.md).',
    ]
    if khz is not None:
        lines.append(
            f"- **Servo level, rates** (50 to 1000 Hz): at 1 kHz in real time the servo ticks "
            f"{num(100 * khz['servo_rate_hz'] / 1000.0, 3)} % of its grid, latency p50 "
            f"{num(khz['latency_p50_ms'], 2)} ms; "
            '[docs/servo-level.md](docs/servo-level.md#servo-rates).')
    if (root / 'results/starvation/starvation.json').is_file():
        st = _starvation(root)
        real = st['realtime']
        peak = _largest(real, 'peak_over_vmax')
        lines.append(
            f"- **Servo level, delay** (the servo measures the age of the joint state it acts "
            f"on and lowers its bandwidth, then holds, beyond what the law tolerates): "
            f"{st['met']} of {st['of']} starved and injected-delay runs meet the targets, peak "
            f"tool speed {num(peak, 4)} V_max with up to "
            f"{max((r['loads'] for r in real), default=0)} busy loops beside the graph; "
            '[docs/servo-level.md](docs/servo-level.md#delay).')
    if pick is not None:
        learnt = pick['learn_from_move_s']
        lines.append(
            f"- **Pick-up** ({num(pick['truth_mass_kg'])} kg attached at the bottom of the paper "
            'move, adaptation on, lockstep): the mass estimate within 5 % '
            + ('never' if learnt is None else f'{num(learnt, 3)} s into the next move')
            + f", that move {mm(pick['next_path_deviation_m'])} mm from its line; "
            '[docs/adaptation.md](docs/adaptation.md#the-pick-up).')
    return '\n'.join(lines) + '\n'


# -- parameters -------------------------------------------------------------------------------

def _param_rows(params) -> str:
    rows = []
    for p in params:
        if p.choices:
            bounds = ' \\| '.join(str(c) for c in p.choices)
        elif p.lo is not None or p.hi is not None:
            lo = '' if p.lo is None else f'{p.lo:g}'
            hi = '' if p.hi is None else f'{p.hi:g}'
            bounds = f'[{lo}, {hi}]'
        else:
            bounds = ''
        default = json.dumps(p.default) if not isinstance(p.default, str) else p.default
        rows.append([f'`{p.name}`', f'`{default}`', p.kind, bounds,
                     'yes' if p.live else '', p.description.replace('|', '\\|')])
    return table(['name', 'default', 'kind', 'bounds or choices', 'live', 'description'], rows)


def parameters_servo(root: Path) -> str:
    from puma_osc.control.servo_config import SERVO_PARAMETERS
    return _param_rows(SERVO_PARAMETERS)


def parameters_parameter(root: Path) -> str:
    from puma_osc.core.parameter_level import PARAMETER_NODE_PARAMETERS
    return _param_rows(PARAMETER_NODE_PARAMETERS)


def parameters_sim(root: Path) -> str:
    from sim_bridge.core.config import SIM_PARAMETERS
    return _param_rows(SIM_PARAMETERS)


INCH = 0.0254  # [m]
TABLE_1 = (
    # symbol, paper value, its unit (from the equation it enters), servo parameter, SI factor
    ('V_max', 15.0, 'in/s', 'v_max', INCH),
    ('lambda', 35.0, '1/s (k_p / k_v, the bandwidth)', 'lam', 1.0),
    ('alpha_0', 100.0, 'in/s^2 (an acceleration bound, eq. 23)', 'alpha_0_position', INCH),
    ('alpha_1', 2.0, '1/in (times a squared velocity: an acceleration)', 'alpha_1_position',
     1.0 / INCH),
    ('beta_0', 1.2, '- (gain margin, eq. 25)', 'beta_0', 1.0),
    ('g_0', 1.0, '- (gain estimate)', 'g_0', 1.0),
    ('omega_c', 20.0, "rad/s (the filter's -3 dB cutoff)", 'omega_c', 1.0),
    ('k_L', 300.0, 'in/s^2 (eq. 33: an acceleration)', 'k_L_position', INCH),
    ('alpha_L', 2.9, 'in/s (added to s in eq. 34)', 'alpha_L_position', INCH),
)
"""Table 1 of the paper as printed, the unit its equation gives it, and the servo parameter."""


def table_1(root: Path) -> str:
    from puma_osc.control.servo_config import SERVO_PARAMETERS
    defaults = {p.name: p.default for p in SERVO_PARAMETERS}
    rows = []
    for sym, value, unit, name, factor in TABLE_1:
        ours = defaults[name]
        si = value * factor
        note = '' if abs(ours - si) <= 1e-9 * max(1.0, abs(si)) else \
            f'Table 1 in SI would be {num(si, 4)}: {num(si / ours, 3)} times ours (below)'
        rows.append([sym, num(value, 4), unit, f'`{name}: {num(ours, 4)}`', note])
    return table(['Table 1', 'value', 'unit', 'config/servo.yaml (SI)', 'note'], rows)


# -- benchmarks -------------------------------------------------------------------------------

def bench_targets(root: Path) -> str:
    model = constant('puma_osc/bench/model.py', 'MEDIAN_TARGET_US', root)
    ratio = constant('puma_osc/bench/model.py', 'RATIO_TARGET', root)
    loop = constant('puma_osc/bench/loop.py', 'TARGET_TICKS_PER_S', root)
    graph = constant('puma_osc/bench/graph.py', 'TARGETS', root)
    far = constant('puma_osc/bench/obstacles.py', 'FAR_TARGET_US', root)
    near = constant('puma_osc/bench/obstacles.py', 'NEAR_TARGET_US', root)
    tick = constant('puma_osc/bench/obstacles.py', 'TICK_RATIO_TARGET', root)
    loop_p99 = constant('puma_osc/bench/obstacles.py', 'LOOP_P99_TARGET_US', root)
    rows = [
        ['`python -m puma_osc.bench.model`', 'parameter evaluation (x, J, Lambda, Pi, p)',
         f"median <= {model['planar']:g} us planar, {model['spatial']:g} us spatial; "
         f'<= {ratio:g}x its Pinocchio floor'],
        ['`python -m puma_osc.bench.sim`', 'physics steps/s; real-time factor; lockstep '
         'against a trivial responder', 'printed beside each figure'],
        ['`python -m puma_osc.bench.control`', 'the sliding law alone, planar and spatial',
         f"p99 <= {graph['law_p99_us']:g} us (`bench.graph.TARGETS`)"],
        ['`python -m puma_osc.bench.graph`', "the servo's whole tick and its parts; the "
         'real-time graph (rates, jitter, latency), with and without stall windows',
         f"tick p99 <= {graph['tick_p99_us']:g} us; rate >= {100 * graph['rate_fraction']:g} %"
         f" of set; jitter p99 <= {graph['jitter_p99_ms']:g} ms; latency p50 <= "
         f"{graph['latency_p50_ms']:g} ms, p99 <= {graph['latency_p99_ms']:g} ms"],
        ['`python -m puma_osc.bench.loop`', 'the whole lockstep loop, CPU per tick per node',
         f'>= {loop:g} ticks/s'],
        ['`python -m puma_osc.bench.obstacles`', 'the obstacle term, 10 obstacles and 5 '
         'points; the whole tick with them; the 1 kHz lockstep loop with the crossing sphere',
         f'median <= {far:g} us all far, <= {near:g} us with 8 within rho_0; tick with 8 '
         f'within <= {tick:g}x the tick without; loop tick p99 < {loop_p99:g} us'],
    ]
    return table(['command', 'what it measures', 'target (named constant in the module)'], rows)


BLOCKS = {
    'paper-summary': paper_summary,
    'paper-table': paper_table,
    'fidelity-targets': fidelity_targets,
    'paper-counts': paper_counts,
    'headlines': headlines,
    'spatial-table': spatial_table,
    'robustness-table': robustness_table,
    'robustness-targets': robustness_targets,
    'adaptation-table': adaptation_table,
    'adaptation-gains': adaptation_gains,
    'adaptation-targets': adaptation_targets,
    'pickup-table': pickup_table,
    'pickup-targets': pickup_targets,
    'obstacle-table': obstacle_table,
    'stall-summary': stall_summary,
    'switch-table': switch_table,
    'rates-lockstep': rates_lockstep,
    'rates-realtime': rates_realtime,
    'delay-rule': delay_rule,
    'starvation-summary': starvation_summary,
    'two-hosts-table': two_hosts_table,
    'two-hosts-cuts': two_hosts_cuts,
    'two-hosts-capture': two_hosts_capture,
    'parameters-servo': parameters_servo,
    'parameters-parameter': parameters_parameter,
    'parameters-sim': parameters_sim,
    'table-1': table_1,
    'bench-targets': bench_targets,
}
"""Block name -> function(root) -> the block's text."""


# -- pages ------------------------------------------------------------------------------------

def pages(root: Path = ROOT) -> list:
    """README.md and every docs/*.md."""
    return [root / 'README.md'] + sorted((root / 'docs').glob('*.md'))


FENCE = re.compile(r'^```.*?^```[^\n]*$', re.S | re.M)
"""A fenced code block (an example of a block's markers inside one is not a block)."""


def blocks(text: str) -> list:
    """The generated blocks of a page (regex matches), those inside fenced code left out."""
    fences = [m.span() for m in FENCE.finditer(text)]
    return [m for m in BLOCK.finditer(text)
            if not any(a <= m.start() < b for a, b in fences)]


def block_text(name: str, root: Path = ROOT, cache: 'dict | None' = None) -> str:
    """What the block ``name`` holds when made from the results under ``root``."""
    cache = {} if cache is None else cache
    if name not in BLOCKS:
        raise PagesError(f'unknown generated block {name!r} (known: {sorted(BLOCKS)})')
    if name not in cache:
        cache[name] = BLOCKS[name](root)
    return cache[name]


def render(text: str, root: Path = ROOT, cache: 'dict | None' = None) -> str:
    """The page with every generated block made anew from the results under ``root``."""
    out, pos = [], 0
    for m in blocks(text):
        out += [text[pos:m.start()], m.group(1), block_text(m.group(2), root, cache), m.group(4)]
        pos = m.end()
    return ''.join(out) + text[pos:]


def stale_blocks(text: str, root: Path = ROOT, cache: 'dict | None' = None) -> list:
    """Names of the blocks of a page whose text differs from what the results make."""
    return [m.group(2) for m in blocks(text)
            if m.group(3) != block_text(m.group(2), root, cache)]


def _masked(text: str) -> str:
    """The page with generated blocks, fenced code and inline code blanked (newlines kept)."""
    def blank(m):
        return re.sub(r'[^\n]', ' ', m.group(0))
    text = FENCE.sub(blank, text)
    text = BLOCK.sub(blank, text)
    text = re.sub(r'`[^`\n]*`', blank, text)
    return re.sub(r'<!--.*?-->', blank, text, flags=re.S)


def hand_typed(text: str) -> list:
    """(line number, figure) of every number with a unit outside generated blocks and code,
    but for the specifications of ``ALLOWED``."""
    out = []
    for i, line in enumerate(_masked(text).splitlines(), 1):
        for m in FIGURE.finditer(line):
            figure = re.sub(r'\s+', ' ', m.group(0))
            if figure not in ALLOWED:
                out.append((i, figure))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='python -m puma_osc.analysis.pages',
                                 description=__doc__.split('\n\n')[0])
    ap.add_argument('--check', action='store_true',
                    help='change nothing; exit 1 listing each stale block')
    ap.add_argument('--root', type=Path, default=ROOT, help='the checkout (default: this one)')
    opts = ap.parse_args(argv)
    cache, stale = {}, []
    for page in pages(opts.root):
        text = page.read_text()
        rel = page.relative_to(opts.root)
        names = stale_blocks(text, opts.root, cache)
        if opts.check:
            stale += [f'{rel}: {n}' for n in names]
        elif names:
            page.write_text(render(text, opts.root, cache))
            print(f'{rel}: rewrote {", ".join(names)}')
    if opts.check:
        for s in stale:
            print(f'stale: {s}')
        return 1 if stale else 0
    return 0


if __name__ == '__main__':
    sys.exit(main())
