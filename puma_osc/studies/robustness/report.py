"""The report of the robustness study: the table, the targets, the findings, the figures.

Every number it prints comes from the results it reports (``run_scenario`` of
``puma_osc.studies.robustness.run``: the bounds, the gains and each run's metrics) or from a named
constant of the package (``metrics``, the servo's parameter table, the robot's
limits). The findings are prose templates whose statements are chosen by the data.
"""

import datetime
from pathlib import Path

import numpy as np

from puma_osc.analysis import metrics as analysis
from puma_osc.core import robot
from puma_osc.core.status import Status
from puma_osc.studies.robustness.metrics import (
    ADAPTED_INTEGRAL,
    ADAPTED_SCENARIOS,
    ADAPTED_TARGETS,
    ADAPTED_VARIANTS,
    CONTROLLERS,
    DEFAULTS_VARIANT,
    PAPER_ADAPTED_VARIANT,
    PAPER_TAU_TOLERANCE_NM,
    PAPER_X_TOLERANCE_M,
    SURFACE_PANELS,
    TARGET_FRICTION_ARRIVAL_S,
    TARGET_MASS_DEVIATION_M,
    TARGET_MASS_FINAL_M,
    TARGET_PAYLOAD_DEVIATION_M,
    TARGET_PD_RATIO,
    TARGET_TV_RATIO,
    TV_WINDOW_S,
    VACUOUS_BOUND_M,
)

CLOSE_FRACTION = 0.1
"""Two path deviations within this fraction of each other count as equal."""
PEAK_JOINT = 1
"""Index of the joint whose peak torque the table shows: joint 2, the shoulder, which carries
the planar move's largest torques."""
MM = 1e3  # [mm/m]


def _tol_mm() -> str:
    return f'{analysis.SETTLE_TOLERANCE_M * MM:g} mm'


def _payload(results, name) -> str:
    """The unknown payload of a scenario, as the report names it ('2 kg')."""
    for r in results:
        if r['name'] == name:
            return f'{(r.get("model_error") or {}).get("plant_payload_kg", float("nan")):g} kg'
    return '?'

# -- tables -----------------------------------------------------------------------------

def mm(v, digits=3):
    return '-' if v is None else f'{1e3 * v:.{digits}g}'


def _num(v, fmt='.3g'):
    return '-' if v is None else format(v, fmt)


def _yes(v):
    return '-' if v is None else ('yes' if v else '**no**')


TABLE_HEAD = ('| scenario | controller | hold drift [mm] | path dev. [mm] | overshoot [mm] | '
              'cruise [m/s] | final err. [mm] | final theta err. [deg] | layer bound '
              'phi/lambda [mm] | settle [s] | BL entry [s] | stays in BL | peak tau2 [N m] '
              '| sat. [%] | torque TV [N m/s] |')


def table_rows(results) -> list:
    """The Markdown rows of the table (one per scenario and controller)."""
    rows = [TABLE_HEAD, '|' + '|'.join(['---'] * (TABLE_HEAD.count('|') - 1)) + '|']
    for r in results:
        for c, m in r['runs'].items():
            if 'error' in m:
                rows.append(f'| {r["name"]} | {c} | ' + ' | '.join(['n/a'] * 13) + ' |')
                continue
            rot = m['final_orientation_error_rad']
            rows.append(
                f'| {r["name"]} | {c} | {mm(m["start_offset_m"])} | '
                f'{mm(m["path_deviation_max_m"])} | '
                f'{mm(m["overshoot_m"])} | {_num(m["cruise_speed_mps"], ".3f")} | '
                f'{mm(m["final_error_m"])} | '
                f'{"-" if rot is None else format(np.degrees(rot), ".2g")} | '
                f'{mm(m["layer_bound_m"])} | '
                f'{_num(m["settle_time_s"], ".2f")} | {_num(m["boundary_layer_entry_s"], ".2f")} '
                f'| {_yes(m["stays_in_boundary_layer_after_entry"])} | '
                f'{_num(m["peak_torque_nm"][1], ".0f")} | '
                f'{_num(100 * m["saturation_fraction"], ".0f")} | '
                f'{_num(m["torque_tv_window_nm_per_s"], ".3g")} |')
    return rows


def _get(results, name, controller, key):
    for r in results:
        if r['name'] == name:
            return (r['runs'].get(controller) or {}).get(key)
    return None


def check_targets(results) -> list:
    """The robustness targets, one dict each: target, scenario, value, met (bool/None)."""
    out = []

    def add(target, scenario, value, met):
        out.append({'target': target, 'scenario': scenario, 'value': value,
                    'met': None if met is None else bool(met)})

    for r in results:
        s = r['runs'].get('sliding') or {}
        if 'error' in s or not s:
            continue
        stays = s.get('stays_in_boundary_layer_after_entry')
        within = s.get('within_layer_bound')
        bound = s.get('layer_bound_m') or 0.0
        vacuous = bound > VACUOUS_BOUND_M
        add('sliding: s stays in the boundary layer after entry, final error <= phi/lambda',
            r['name'], f'stays {_yes(stays)}, final {mm(s["final_error_m"])} mm <= '
            f'{mm(s["layer_bound_m"])} mm: {_yes(within)}'
            + (f' (vacuous: the bound exceeds the {VACUOUS_BOUND_M:g} m move)' if vacuous
               else ''),
            None if vacuous else bool(stays) and bool(within))
    for name in ('mass_low', 'mass_high'):
        dev, fin = _get(results, name, 'sliding', 'path_deviation_max_m'), \
            _get(results, name, 'sliding', 'final_error_m')
        if dev is not None:
            scale = ((next(r for r in results if r['name'] == name).get('model_error') or {})
                     .get('estimate_mass_scale', float('nan')))
            add(f'masses {abs(scale - 1) * 100:.0f} % off: path deviation <= '
                f'{TARGET_MASS_DEVIATION_M * MM:g} mm, final error <= '
                f'{TARGET_MASS_FINAL_M * MM:g} mm', name,
                f'{mm(dev)} mm, {mm(fin)} mm',
                dev <= TARGET_MASS_DEVIATION_M and fin <= TARGET_MASS_FINAL_M)
    dev = _get(results, 'payload_2kg', 'sliding', 'path_deviation_max_m')
    if dev is not None:
        reached = _get(results, 'payload_2kg', 'sliding', 'within_layer_bound')
        add(f'{_payload(results, "payload_2kg")} payload: path deviation <= '
            f'{TARGET_PAYLOAD_DEVIATION_M * MM:g} mm and the goal reached (within phi/lambda)',
            'payload_2kg', f'{mm(dev)} mm, reached {_yes(reached)} (final '
            f'{mm(_get(results, "payload_2kg", "sliding", "final_error_m"))} mm)',
            dev <= TARGET_PAYLOAD_DEVIATION_M and bool(reached))
    if _get(results, 'friction', 'sliding', 'controller'):
        st = _get(results, 'friction', 'sliding', 'settle_time_s')
        stall = _get(results, 'friction', 'sliding', 'stall_s')
        add(f'friction: no stall, the goal reached ({_tol_mm()}) within '
            f'{TARGET_FRICTION_ARRIVAL_S:g} s', 'friction',
            f'within {_tol_mm()} from {_num(st, ".2f")} s on, longest stall '
            f'{_num(stall, ".2f")} s',
            st is not None and st <= TARGET_FRICTION_ARRIVAL_S and stall == 0.0)
    for r in results:
        a = (r['runs'].get('sliding') or {}).get('torque_tv_window_nm_per_s')
        b = (r['runs'].get('sliding_sgn') or {}).get('torque_tv_window_nm_per_s')
        if a and b:
            add(f'boundary layer cuts the torque TV of sgn(s) >= {TARGET_TV_RATIO:g}x', r['name'],
                f'{b / a:.3g}x ({b:.4g} / {a:.4g} N m/s)', b / a >= TARGET_TV_RATIO)
    for r in results:
        a = (r['runs'].get('sliding') or {}).get('path_deviation_max_m')
        b = (r['runs'].get('pd') or {}).get('path_deviation_max_m')
        if a is not None and b is not None:
            add(f'PD (13) >= {TARGET_PD_RATIO:g}x worse in path deviation than sliding',
                r['name'],
                f'{b / max(a, 1e-12):.3g}x ({mm(b)} / {mm(a)} mm)',
                b >= TARGET_PD_RATIO * a)
    return out + adapted_targets(results)


# -- adaptation -------------------------------------------------------------------------------

PAPER_RUN_CSV = 'results/paper-lockstep/signals-sliding.csv'
"""The committed paper run the paper experiment with adaptation on is compared with."""


def compare_with_paper(series, csv_path=None) -> dict:
    """Largest |x(t) - x_paper(t)| over the position axes [m] and |tau(t) - tau_paper(t)| [N m]
    of a run's goal segment against the committed paper run's CSV (``PAPER_RUN_CSV``, same
    ticks: t = 0 at the goal), over the ticks both have."""
    from puma_osc.ros.paths import source_root
    root = source_root()
    if csv_path is None and root is None:
        return {'error': f'no source tree: {PAPER_RUN_CSV} not found'}
    path = Path(csv_path) if csv_path else root / PAPER_RUN_CSV
    ref = np.genfromtxt(path, delimiter=',', names=True)
    k0 = analysis.goal_segment(series.column('goal_seq'))
    t = analysis.relative_time(series.stamp_ns[k0:], series.stamp_ns[k0])
    # a lockstep tick the sim re-published is recorded again: the first record of each stamp
    _, first = np.unique(series.stamp_ns[k0:], return_index=True)
    rows = k0 + first
    t = t[first]
    n = min(len(t), len(ref['t']))
    if n == 0 or np.max(np.abs(t[:n] - ref['t'][:n])) > 1e-6:
        return {'error': f'the ticks of the run and of {path.name} differ'}
    rows = rows[:n]
    pos = analysis.position_axes(series.m)
    x = series.fields['x'][rows]
    x_ref = np.column_stack([ref[f'x_{i}'][:n] for i in pos])
    tau = series.fields['tau'][rows]
    tau_ref = np.column_stack([ref[f'tau_{j}'][:n] for j in range(6)])
    dx = float(np.max(np.linalg.norm(x[:, pos] - x_ref, axis=1)))
    dtau = float(np.max(np.abs(tau - tau_ref)))
    return {'ticks': int(n), 'x_max_diff_m': dx, 'tau_max_diff_nm': dtau,
            'met': dx <= PAPER_X_TOLERANCE_M and dtau <= PAPER_TAU_TOLERANCE_NM}


def adapted_targets(results) -> list:
    """The adaptation's targets (``ADAPTED_TARGETS``), one check per quantity and scenario,
    for sliding_adapted_integral if it ran, else sliding_adapted; and the paper experiment with
    adaptation on against the committed run."""
    out = []
    for r in results:
        name = r['name']
        if name not in ADAPTED_TARGETS:
            continue
        dev_t, cruise_t, peak_t, fin_t, rot_t, sat_t = ADAPTED_TARGETS[name]
        for variant in ('sliding_adapted', 'sliding_adapted_integral'):
            m = r['runs'].get(variant) or {}
            if 'path_deviation_max_m' not in m:
                continue
            vmax = m.get('vmax_mps') or float('nan')

            def add(what, value, met, variant=variant, name=name):
                out.append({'target': f'adapted: {what}', 'scenario': f'{name} ({variant})',
                            'value': value, 'met': None if met is None else bool(met)})
            add(f'path deviation <= {dev_t * MM:g} mm', f'{mm(m["path_deviation_max_m"])} mm',
                m['path_deviation_max_m'] <= dev_t)
            c = m.get('cruise_speed_ratio')
            add(f'cruise within {100 * cruise_t:g} % of V_max', f'{_num(c, ".4f")} V_max',
                c is not None and abs(c - 1.0) <= cruise_t)
            if peak_t is not None:
                pk = m['peak_speed_mps'] / vmax
                add(f'peak speed <= {peak_t:g} V_max', f'{pk:.3f} V_max', pk <= peak_t)
            add(f'final error <= {fin_t * MM:g} mm', f'{mm(m["final_error_m"])} mm',
                m['final_error_m'] <= fin_t)
            if rot_t is not None:
                rot = m['final_orientation_error_rad']
                add(f'final orientation error <= {np.degrees(rot_t):g} deg',
                    f'{np.degrees(rot):.2g} deg', rot <= rot_t)
            sat = m['saturation_fraction']
            add(f'saturated ticks <= {100 * sat_t:g} %', f'{100 * sat:.2g} %', sat <= sat_t)
    for r in results:
        p = r.get('paper_adapted')
        if p is None:
            continue
        if 'error' in p:
            out.append({'target': 'adapted: the paper experiment with adaptation on',
                        'scenario': r['name'], 'value': p['error'], 'met': False})
            continue
        out.append({'target': f'adapted: the paper experiment with adaptation on: x(t) within '
                              f'{PAPER_X_TOLERANCE_M * MM:g} mm and tau(t) within '
                              f'{PAPER_TAU_TOLERANCE_NM:g} N m of the committed run',
                    'scenario': f'{r["name"]} ({PAPER_ADAPTED_VARIANT})',
                    'value': f'{mm(p["x_max_diff_m"])} mm, {p["tau_max_diff_nm"]:.3g} N m over '
                             f'{p["ticks"]} ticks', 'met': p['met']})
    return out


ADAPTED_HEAD = ('| scenario | run | path dev. [mm] | cruise / V_max | peak / V_max | final err. '
                '[mm] | final theta err. [deg] | sat. [%] | settle [s] |')


def adapted_rows(results) -> list:
    """Fixed against adapted model, per scenario of ``ADAPTED_SCENARIOS``."""
    rows = [ADAPTED_HEAD, '|' + '---|' * (ADAPTED_HEAD.count('|') - 1)]
    for r in results:
        if r['name'] not in ADAPTED_SCENARIOS:
            continue
        for c in ('sliding', 'velocity_pd', *ADAPTED_VARIANTS, PAPER_ADAPTED_VARIANT):
            m = r['runs'].get(c) or {}
            if 'path_deviation_max_m' not in m:
                continue
            vmax = m.get('vmax_mps') or float('nan')
            rot = m['final_orientation_error_rad']
            rows.append(
                f'| {r["name"]} | {c} | {mm(m["path_deviation_max_m"])} | '
                f'{_num(m.get("cruise_speed_ratio"), ".3f")} | '
                f'{m["peak_speed_mps"] / vmax:.3f} | {mm(m["final_error_m"])} | '
                f'{"-" if rot is None else format(np.degrees(rot), ".2g")} | '
                f'{100 * m["saturation_fraction"]:.2g} | {_num(m["settle_time_s"], ".2f")} |')
    return rows


def adapted_gain_rows(results) -> list:
    """The adapted model's bounds and gains against the unknown model's, per scenario."""
    rows = ['| scenario | beta_0 unknown / adapted | alpha_0 pos. unknown / adapted [m/s^2] | '
            'alpha_0 parts adapted: model, friction, switch [m/s^2] | k cruise unknown / adapted '
            '[m/s^2] | k at the switch unknown / adapted [m/s^2] |', '|' + '---|' * 6]
    for r in results:
        a = r.get('adapted')
        if not a:
            continue
        g, ga, pa = r['gains'], a['gains'], a['gain_parts']
        kf, ka, kr = a['k_unknown_model'], a['k_adapted'], a['k_ratio']
        rows.append(
            f'| {r["name"]} | {g["beta_0"]:.3g} / {ga["beta_0"]:.3g} | '
            f'{g["alpha_0_position"]:.3g} / {ga["alpha_0_position"]:.3g} | '
            f'{pa["alpha_0_model"][0]:.3g}, {pa["alpha_0_friction"][0]:.3g}, '
            f'{pa["alpha_0_filter"][0]:.3g} | {kf["cruise"]:.3g} / {ka["cruise"]:.3g} '
            f'({kr["cruise"]:.2g}x) | {kf["switch"]:.3g} / {ka["switch"]:.3g} '
            f'({kr["switch"]:.2g}x) |')
    return rows


def velocity_pd_comparison(results) -> list:
    """Per scenario: sliding against velocity_pd (same lambda = k_v): deviation, final error."""
    rows = ['| scenario | path dev. sliding / velocity PD [mm] | final err. sliding / velocity PD '
            '[mm] | better path |', '|---|---|---|---|']
    for r in results:
        s, v = r['runs'].get('sliding') or {}, r['runs'].get('velocity_pd') or {}
        if 'path_deviation_max_m' not in s or 'path_deviation_max_m' not in v:
            continue
        a, b = s['path_deviation_max_m'], v['path_deviation_max_m']
        f = 1.0 - CLOSE_FRACTION
        better = 'sliding' if a < f * b else ('velocity PD' if b < f * a else
                                              f'equal ({100 * CLOSE_FRACTION:g} %)')
        rows.append(f'| {r["name"]} | {mm(a)} / {mm(b)} | {mm(s["final_error_m"])} / '
                    f'{mm(v["final_error_m"])} | {better} |')
    return rows


def _defaults() -> dict:
    """The servo's default gains (its parameter table: Table 1 in SI, alpha_1 reduced)."""
    from puma_osc.control.servo_config import SERVO_PARAMETERS
    return {p.name: p.default for p in SERVO_PARAMETERS}


def bounds_rows(results) -> list:
    d = _defaults()
    rows = ['| scenario | sigma_min | sigma_max | beta_0 | g_0 | alpha_0 X, Z, theta '
            '(model) | alpha_1 X, Z, theta | friction d X, Z, theta | alpha_0 set (pos., or.) '
            '| alpha_1 set (pos., or.) |', '|' + '---|' * 10]
    for r in results:
        b, g = r['bounds'], r['gains']
        rows.append(
            f'| {r["name"]} | {b["sigma_min"]:.3g} | {b["sigma_max"]:.3g} | {b["beta_0"]:.3g} | '
            f'{b["g_0"]:.3g} | ' + ', '.join(f'{v:.3g}' for v in b['alpha_0_axis']) + ' | '
            + ', '.join(f'{v:.3g}' for v in b['alpha_1_axis']) + ' | '
            + ', '.join(f'{v:.3g}' for v in b['friction_axis']) + ' | '
            f'{g["alpha_0_position"]:.3g}, {g["alpha_0_orientation"]:.3g} | '
            f'{g["alpha_1_position"]:.3g}, {g["alpha_1_orientation"]:.3g} |')
    rows.append(f'| servo defaults (Table 1 in SI) | | | {d["beta_0"]:g} | {d["g_0"]:g} | | | | '
                f'{d["alpha_0_position"]:.3g}, {d["alpha_0_orientation"]:.3g} | '
                f'{d["alpha_1_position"]:.3g}, {d["alpha_1_orientation"]:.3g} |')
    return rows


FIGURE_CAPTIONS = {
    'payload_sweep': 'Path deviation and final error against the unknown payload, every law; '
    "the dotted line is the sliding run's boundary-layer bound phi/lambda.",
    'rate_sweep': 'Path deviation and final error against the rate of the parameter level.',
    'speed': 'Speed of the task point, every law overlaid: the exact model and an unknown '
    'payload.',
    'torques_sgn_vs_layer': 'Joint torques of sgn(s) against the boundary layer, exact model '
    '(right: a zoom on the cruise).',
    'sliding_surface_layer': "s_Z and the boundary layer +-phi_Z: the bounds' gains (shaded) and "
    "the servo's defaults (dashed).",
    'path_deviation_overview': 'Path deviation of every law in every scenario.',
    'final_error_overview': 'Final error of every law in every scenario.',
    'adaptation': 'Fixed against adapted model: distance from the straight line and speed over '
    'time (docs/adaptation.md).',
    'estimate': 'What the parameter level learnt, from /osc/estimate of the sliding_adapted '
    'runs.',
}


def _v(results, name, controller, key, scale=1e3, fmt='.3g'):
    v = _get(results, name, controller, key)
    return '?' if v is None else format(scale * v, fmt)


def _names(items) -> str:
    return ', '.join(items) if items else 'none'


def findings(results) -> list:
    """The study's conclusions as Markdown bullets. Every number is read from ``results`` (the
    run reported) or is a named constant of the package; which statement is made is decided
    by the data (e.g. whether a run stalled, whether a target was met)."""
    from puma_osc.control import gains as G
    g = {r['name']: r for r in results}
    d = _defaults()
    t1 = DEFAULTS_VARIANT
    runs = {r['name']: r['runs'] for r in results}

    def m(name, c, key):
        return (runs.get(name, {}).get(c) or {}).get(key)

    def b(name, key, i=None, fmt='.3g'):
        v = ((g.get(name) or {}).get('bounds') or {}).get(key)
        return '?' if v is None else format(v[i] if i is not None else v, fmt)

    def fe(name, c):
        return _v(results, name, c, 'final_error_m')

    def dev(name, c):
        return _v(results, name, c, 'path_deviation_max_m')

    def sat(name, c):
        return _v(results, name, c, 'saturation_fraction', 100, '.0f')

    def deg(name, c):
        return _v(results, name, c, 'final_orientation_error_rad', 180 / np.pi, '.2g')

    lam = next((r['lambda'] for r in results if r.get('lambda')), d['lam'])
    kg2 = _payload(results, 'payload_2kg')
    c = (results, g, d, t1, runs, m, b, fe, dev, sat, deg, lam, kg2, G)
    return [line for section in _SECTIONS for line in section(c)]



def _finding_1(c) -> list:
    """Finding 1: the layer with the bounds' gains, and with the defaults."""
    results, g, d, t1, runs, m, b, fe, dev, sat, deg, lam, kg2, G = c
    out = []
    stays = [r['name'] for r in results if m(r['name'], 'sliding',
                                             'stays_in_boundary_layer_after_entry')]
    within = [r['name'] for r in results if m(r['name'], 'sliding', 'within_layer_bound')]
    left = [r['name'] for r in results
            if m(r['name'], t1, 'stays_in_boundary_layer_after_entry') is False]
    excursions = [(m(n, t1, 'boundary_layer_excursion_max')[1], n) for n in runs
                  if m(n, t1, 'boundary_layer_excursion_max')]
    worst = max(excursions) if excursions else (float('nan'), '?')
    out.append(
        f"* **The boundary layer with the bounds' gains.** s stayed in the layer after entry in "
        f'{len(stays)} of {len(results)} scenarios, and the final error was within phi/lambda in '
        f"{len(within)} of them. With the servo's defaults it left the layer in "
        f'{len(left)} ({_names(left)}); the largest excursion (|s_Z| - phi_Z) / phi_Z was '
        f'{worst[0]:.2g} ({worst[1]}). At the velocity switch uhat starts braking by up to '
        f"lambda V_max = {lam * G.V_MAX:.3g} m/s^2 (over the C^1 profile's blend, or at once "
        "with the paper's kink); what the discrete-time law needs there beyond the model error "
        "is the switch's share of alpha_0 below.")
    return out


def _finding_2(c) -> list:
    """Finding 2: what the bounds say."""
    results, g, d, t1, runs, m, b, fe, dev, sat, deg, lam, kg2, G = c
    out = []
    parts = (g.get('nominal') or {}).get('gain_parts') or {}
    share = parts.get('alpha_0_filter')
    safety = parts.get('filter_safety')
    fric = (g.get('friction') or {}).get('gains') or {}
    out.append(
        f'* **What the bounds say.** On the exact model the model part of alpha_0 on Z is '
        f'{b("nominal", "alpha_0_axis", 1)} m/s^2 (the estimate is up to one parameter period '
        'old), the discrete-time switch asks '
        + ('?' if share is None else f'{share[0]:.3g} m/s^2') + ' more (with the safety factor '
        f'{"?" if safety is None else format(safety, "g")}), against the defaults\' alpha_0 = '
        f'{d["alpha_0_position"]:.3g} m/s^2. An unknown {kg2} payload needs alpha_0 = '
        f'{b("payload_2kg", "alpha_0_axis", 1)} m/s^2 on Z and '
        f'{b("payload_2kg", "alpha_0_axis", 2)} rad/s^2 on theta, beta_0 = '
        f'{b("payload_2kg", "beta_0")}, g_0 = {b("payload_2kg", "g_0")}; eq. (24) as printed '
        f'(products of norms) gives {b("payload_2kg", "alpha_0_eq24")}. Friction is a '
        f'disturbance of up to {b("friction", "friction_axis", 1)} m/s^2 on Z at V_max (the '
        "friction scenario's alpha_0 = "
        + ('?' if not fric else f'{fric["alpha_0_position"]:.3g}') + ' m/s^2).')
    return out


def _finding_3(c) -> list:
    """Finding 3: outside the bounds: the defaults under payloads."""
    results, g, d, t1, runs, m, b, fe, dev, sat, deg, lam, kg2, G = c
    out = []
    payloads = [n for n in ('payload_0.5kg', 'payload_1kg', 'payload_2kg', 'payload_2.5kg')
                if n in runs]
    stalled = [n for n in payloads if (m(n, t1, 'stall_s') or 0.0) > 0.0]
    ratio = []
    for n in payloads:
        a, c = m(n, 'sliding', 'final_error_m'), m(n, t1, 'final_error_m')
        if a and c:
            ratio.append(c / a)
    eps_theta = b('payload_2kg', 'alpha_0_axis', 2)
    if stalled:
        what = (f'the arm stalls with the defaults in {_names(stalled)} ({kg2}: '
                f'{fe("payload_2kg", t1)} mm short)')
    else:
        what = ('no run with the defaults stalls: they end '
                + (f'{min(ratio):.2g}-{max(ratio):.2g} times' if ratio else '?')
                + " as far from the goal as the bounds' gains")
    out.append(
        "* **Outside its bounds.** The unknown payload's eps on the wrist axis "
        f"({eps_theta} rad/s^2 at {kg2}) exceeds the defaults' alpha_0 there "
        f'({d["alpha_0_orientation"]:.3g} rad/s^2): {what}; at {kg2} '
        f'{fe("payload_2kg", t1)} mm and {deg("payload_2kg", t1)} deg off, within their layer '
        f'bound: {_yes(m("payload_2kg", t1, "within_layer_bound"))}.')
    return out


def _finding_4(c) -> list:
    """Finding 4: anisotropic errors: no rotor inertia."""
    results, g, d, t1, runs, m, b, fe, dev, sat, deg, lam, kg2, G = c
    out = []
    g0 = ((g.get('no_rotor_inertia') or {}).get('gains') or {}).get('g_0')
    out.append(
        '* **Errors that are not a bounded scalar gain.** Without rotor inertia in the estimate, '
        f'sigma_min(G) = {b("no_rotor_inertia", "sigma_min")}, so eq. (25) asks beta_0 = '
        f'{b("no_rotor_inertia", "beta_0")}, g_0 = {b("no_rotor_inertia", "g_0")}: 1/g_0 '
        f'amplifies every term of u {"?" if not g0 else format(1 / g0, ".3g")} times. Torques '
        f'saturate on {sat("no_rotor_inertia", "sliding")} % of the ticks and the arm ends '
        f'{fe("no_rotor_inertia", "sliding")} mm and {deg("no_rotor_inertia", "sliding")} deg '
        f'off; velocity PD ends {fe("no_rotor_inertia", "velocity_pd")} mm and '
        f'{deg("no_rotor_inertia", "velocity_pd")} deg off, sliding with the defaults '
        f'{fe("no_rotor_inertia", t1)} mm and {deg("no_rotor_inertia", t1)} deg. One g_0 for '
        'all axes (eq. 25) cannot represent an anisotropic G: model the rotor inertia.')
    return out


def _finding_5(c) -> list:
    """Finding 5: precision and lambda."""
    results, g, d, t1, runs, m, b, fe, dev, sat, deg, lam, kg2, G = c
    out = []
    f2, v2 = m('payload_2kg', 'sliding', 'final_error_m'), \
        m('payload_2kg', 'velocity_pd', 'final_error_m')
    bb = (g.get('payload_2kg') or {}).get('bounds') or {}
    nu0 = m('payload_2kg', 'sliding', 'nu_at_start')
    d2 = m('payload_2kg', 'sliding', 'path_deviation_max_m')
    met = None if d2 is None else d2 <= TARGET_PAYLOAD_DEVIATION_M
    out.append(
        '* **The precision is set by lambda, not by the bounds.** Inside the layer the law is a '
        'velocity servo of gain lambda / beta_0, so a constant eps leaves a static error of '
        f'order eps / lambda^2: {fe("payload_2kg", "sliding")} mm at {kg2}, '
        + ('?' if not (f2 and v2) else f'{f2 / v2:.3g}') + " times velocity PD's (beta_0 g_0 = "
        + ('?' if not bb else f'{bb["beta_0"] * bb["g_0"]:.3g}') + '). Across the line the '
        'error is corrected at the rate lambda nu only (nu = '
        + ('?' if nu0 is None else f'{nu0:.3g}') + ' at the start of the move): the path bends '
        f'by {dev("payload_2kg", "sliding")} mm at {kg2} (target '
        f'{TARGET_PAYLOAD_DEVIATION_M * 1e3:g} mm: {_yes(met)}). sgn(s) keeps '
        f'{dev("payload_2kg", "sliding_sgn")} mm, saturating '
        f'{sat("payload_2kg", "sliding_sgn")} % of the ticks.')
    return out


def _finding_6(c) -> list:
    """Finding 6: torque limits."""
    results, g, d, t1, runs, m, b, fe, dev, sat, deg, lam, kg2, G = c
    out = []
    limit = float(robot.TAU_MAX[PEAK_JOINT])
    at_limit = [n for n in runs if m(n, 'sliding', 'peak_torque_nm') is not None
                and m(n, 'sliding', 'peak_torque_nm')[PEAK_JOINT] >= limit * (1 - 1e-9)]
    sgn_sat = sorted((m(n, 'sliding_sgn', 'saturation_fraction'), n) for n in runs
                     if m(n, 'sliding_sgn', 'saturation_fraction') is not None)
    out.append(
        f"* **Torque limits.** Sliding reaches joint {PEAK_JOINT + 1}'s peak torque "
        f'({limit:g} N m) in '
        f'{_names(at_limit)}; sgn(s) saturates on '
        + ('?' if not sgn_sat else f'{100 * sgn_sat[0][0]:.0f} % ({sgn_sat[0][1]}) to '
           f'{100 * sgn_sat[-1][0]:.0f} % ({sgn_sat[-1][1]})') + ' of the ticks.')
    return out


def _finding_7(c) -> list:
    """Finding 7: friction."""
    results, g, d, t1, runs, m, b, fe, dev, sat, deg, lam, kg2, G = c
    out = []
    if 'friction' in runs:
        st = m('friction', 'sliding', 'settle_time_s')
        out.append(
            '* **Friction** (a disturbance of eq. 9, bounded separately): longest stall '
            f'{_v(results, "friction", "sliding", "stall_s", 1, ".2g")} s; within {_tol_mm()} '
            + ('never' if st is None else f'from {st:.2f} s on') + ', cruising at '
            f'{_v(results, "friction", "sliding", "cruise_speed_mps", 1)} m/s with a path bent '
            f'by {dev("friction", "sliding")} mm (velocity PD: {dev("friction", "velocity_pd")} '
            f'mm, sgn(s): {dev("friction", "sliding_sgn")} mm).')
    return out


def _finding_8(c) -> list:
    """Finding 8: sliding against velocity PD."""
    results, g, d, t1, runs, m, b, fe, dev, sat, deg, lam, kg2, G = c
    out = []
    both = [r['name'] for r in results if m(r['name'], 'sliding', 'path_deviation_max_m')
            is not None and m(r['name'], 'velocity_pd', 'path_deviation_max_m') is not None]
    close, s_better, v_better = [], [], []
    for n in both:
        a, c = m(n, 'sliding', 'path_deviation_max_m'), m(n, 'velocity_pd',
                                                           'path_deviation_max_m')
        (close if abs(a - c) <= CLOSE_FRACTION * c else
         (s_better if a < c else v_better)).append(n)
    out.append(
        '* **Sliding against velocity PD at equal bandwidth** (k_v = lambda): within '
        f'{100 * CLOSE_FRACTION:g} % of '
        f'each other in path deviation in {len(close)} of {len(both)} scenarios; sliding is '
        f'straighter in {_names(s_better)}, velocity PD in {_names(v_better)}. Sliding '
        "overshoots less (uhat's -lambda nudot x~ feeds the deceleration forward): "
        f'{_v(results, "nominal", "sliding", "overshoot_m")} against '
        f'{_v(results, "nominal", "velocity_pd", "overshoot_m")} mm on the exact model. With all '
        f'errors at once sliding ends {fe("all_errors", "sliding")} mm off, velocity PD '
        f'{fe("all_errors", "velocity_pd")} mm.')
    return out


def _finding_9(c) -> list:
    """Finding 9: PD of eq. (13)."""
    results, g, d, t1, runs, m, b, fe, dev, sat, deg, lam, kg2, G = c
    out = []
    pd_devs = [(m(n, 'pd', 'path_deviation_max_m'), n) for n in runs
               if m(n, 'pd', 'path_deviation_max_m') is not None]
    below = [n for n in runs if m(n, 'pd', 'path_deviation_max_m') is not None
             and m(n, 'sliding', 'path_deviation_max_m') is not None
             and m(n, 'pd', 'path_deviation_max_m')
             < TARGET_PD_RATIO * m(n, 'sliding', 'path_deviation_max_m')]
    if pd_devs:
        out.append(
            f'* **PD of eq. (13)** is {1e3 * min(pd_devs)[0]:.3g}-{1e3 * max(pd_devs)[0]:.3g} mm '
            f"off the line; it is less than {TARGET_PD_RATIO:g} times sliding's deviation in "
            f'{_names(below)}.')

    out.append(
        '* **Reproducibility.** Every run is in lockstep and starts at t = 0 on its goal (the '
        'servo answers no tick before it, `lockstep_start_on_goal`), its goal ends at its '
        'arrival tick or its time limit in sim time, and the analysis stops a fixed settling '
        'time after that, so the matrix is a deterministic function of its inputs on a given '
        'machine (last digits differ between machines).')
    return out


_SECTIONS = (_finding_1, _finding_2, _finding_3, _finding_4, _finding_5, _finding_6,
             _finding_7, _finding_8, _finding_9)
"""The findings in the order the report gives them."""



def write_markdown(path: Path, results, targets, wall_s: float, figures, experiment=None):
    """robustness.md; ``experiment`` is the experiment document (config/experiments) whose
    goal timeout and settling time the text states."""
    from puma_osc.control import gains as G
    d = _defaults()
    exp = experiment or {}
    runs_wall = sum(r.get('runs_wall_s') or 0.0 for r in results)
    L = d['v_max'] / d['omega_max']
    lines = ['# Robustness of the sliding controller: the matrix', '',
             'Written by `make robustness` (`python -m puma_osc.studies.robustness.run`) on '
             f'{datetime.date.today().isoformat()}: the paper experiment (straight down at '
             f'V_max = {G.V_MAX:g} m/s, planar, joints '
             f'{", ".join(str(j + 1) for j in robot.PLANAR_ACTIVE)}), lockstep, every scenario of '
             'config/scenarios with every controller; sliding and sliding_sgn with the gains the '
             'bounds tool (`bounds SCENARIO`) derives for the scenario, and sliding once more '
             "with the servo's default gains of config/servo.yaml (sliding_defaults: Table 1 "
             f'with alpha_1 = {G.ALPHA_1_USED_IN:g} /in). Wall time: '
             f'{runs_wall / 60:.1f} min of lockstep runs (bringup, summed over the scenarios), '
             f'{wall_s / 60:.1f} min for this invocation (with --reuse it only redraws).', '',
             'Columns: path dev. = largest distance of the task point from the straight '
             'start-goal line; overshoot along the line; cruise = median speed while the '
             'velocity is saturated (nu < 1; none for PD); final err. = position error '
             f'{exp.get("settle_s", "?")} s of sim time after the arrival tick, or after the '
             f'{exp.get("goal_timeout_s", "?")} s goal timeout (the run record\'s '
             '`recorded_until_ns`; every metric is taken up to it); layer bound = '
             '|phi_pos| / lambda at the end, the precision the boundary layer guarantees; settle '
             f'= time after which the error stays below {_tol_mm()} (- = never); BL entry, stays '
             'in BL = boundary layer |s_i| <= phi_i (sliding only); peak tau2 = joint '
             f'{PEAK_JOINT + 1}; sat. = '
             f'ticks with a clipped torque; torque TV = total variation of the six torques per '
             f'second over t in [0, {TV_WINDOW_S:g}] s.', '']
    lines += table_rows(results)
    lines += ['', '## Findings', ''] + findings(results)
    lines += ['', '## Targets', '', '| target | scenario | measured | met |',
              '|---|---|---|---|']
    for t in targets:
        lines.append(f'| {t["target"]} | {t["scenario"]} | {t["value"]} | {_yes(t["met"])} |')
    if any(r.get('adapted') for r in results):
        lines += ['', '## The parameter level adapting (docs/adaptation.md)', '',
                  "Runs with `adaptation: true` on the parameter level (the scenario's estimate "
                  "is the estimator's prior): sliding_adapted with the gains of the adapted "
                  "model's bounds (`bounds.Adaptation`), sliding_adapted_integral the same with "
                  f'the integral of s (integral_gain {ADAPTED_INTEGRAL["integral_gain"]:g} '
                  f'/s^2, integral_limit {ADAPTED_INTEGRAL["integral_limit"]:g} m/s^2), '
                  'velocity_pd_adapted velocity PD on the same adapted model; '
                  f'{PAPER_ADAPTED_VARIANT}: the paper experiment (servo defaults) with '
                  'adaptation on. sliding and velocity_pd: the fixed model, as above.', '']
        lines += adapted_rows(results)
        lines += ['', "Gains: the unknown model's bounds against the adapted model's (k of "
                  'eq. 22 on the position axes at cruise, uhat zero, and at the velocity switch, '
                  '|uhat| = lambda V_max).', ''] + adapted_gain_rows(results)
    lines += ['', '## Sliding against velocity PD (eq. 14) at equal bandwidth (k_v = lambda = '
              f'{d["kv"]:g})', ''] + velocity_pd_comparison(results)
    lines += ['', '## Bounds of eqs. (24)-(26) and the gains set', '',
              'sigma of G = Lambda^-1 Lambda-hat with theta counted at L = V_max / omega_max = '
              f'{L:.3g} m/rad; alpha per axis = max over the grid of |(Lambda^-1 p~)_i| [m/s^2, '
              'rad/s^2] and ||(Lambda^-1 Pi~ T)_i|| [1/m, rad/m^2] (T: the products of eq. 6 in '
              'length units); friction d = worst-case |(Lambda^-1 '
              'J^-T tau_f)_i| at V_max (a disturbance, not part of eps). alpha_0 set = model + '
              "friction + the discrete-time switch's share (puma_osc.control.bounds).", ''] \
        + bounds_rows(results)
    lines += ['', '## Figures', '']
    for p in figures:
        lines += [f'![{p.stem}]({p.name})', '', FIGURE_CAPTIONS.get(p.stem, ''), '']
    path.write_text('\n'.join(lines) + '\n')


# -- figures --------------------------------------------------------------------------------

def draw(out: Path, results, kept) -> list:
    """The figures of the study (module docstring); kept: scenario -> controller -> series."""
    from puma_osc.studies.robustness import plots as P
    figs = []
    ctrls = [c for c in (*CONTROLLERS, DEFAULTS_VARIANT) if any(c in r['runs'] for r in results)]
    by_name = {r['name']: r for r in results}
    payload = [(n, by_name[n]['model_error']['plant_payload_kg']) for n in
               ('nominal', 'payload_0.5kg', 'payload_1kg', 'payload_2kg', 'payload_2.5kg')
               if n in by_name]
    if len(payload) > 1:
        pts = {}
        for c in ctrls:
            pts[c] = [(kg, by_name[n]['runs'][c]['path_deviation_max_m'],
                       by_name[n]['runs'][c]['final_error_m']) for n, kg in payload
                      if 'path_deviation_max_m' in (by_name[n]['runs'].get(c) or {})]
        bounds = [(kg, 1e3 * by_name[n]['runs']['sliding']['layer_bound_m'])
                  for n, kg in payload
                  if (by_name[n]['runs'].get('sliding') or {}).get('layer_bound_m')]
        figs.append(P.payload_sweep(pts, out / 'payload_sweep.png',
                                    targets={'deviation_mm': (2.0, 10.0)}, bounds_mm=bounds))
    rates = [(n, by_name[n]['model_error']['parameter_rate_hz']) for n in
             ('rate_10hz', 'rate_25hz', 'nominal', 'rate_100hz') if n in by_name]
    if len(rates) > 1:
        pts = {c: [(hz, by_name[n]['runs'][c]['path_deviation_max_m'],
                    by_name[n]['runs'][c]['final_error_m']) for n, hz in rates
                   if 'path_deviation_max_m' in (by_name[n]['runs'].get(c) or {})]
               for c in ctrls}
        figs.append(P.rate_sweep(pts, out / 'rate_sweep.png'))
    panels = {}
    for n, title in (('nominal', 'exact model (dynamics at 50 Hz)'),
                     ('payload_2kg', 'unknown payload of 2 kg')):
        if n in kept:
            panels[title] = {}
            for c, s in kept[n].items():
                if c not in ctrls:  # the adapted runs have a figure of their own
                    continue
                k0 = analysis.goal_segment(s.column('goal_seq'))
                t = analysis.relative_time(s.stamp_ns, s.stamp_ns[k0])
                panels[title][c] = (t, np.linalg.norm(s.fields['xdot'][:, :2], axis=1))
    if panels:
        figs.append(P.speed_overlay(panels, out / 'speed.png', vmax=0.381))
    if 'nominal' in kept and {'sliding', 'sliding_sgn'} <= set(kept['nominal']):
        runs = {}
        for c in ('sliding', 'sliding_sgn'):
            s = kept['nominal'][c]
            k0 = analysis.goal_segment(s.column('goal_seq'))
            runs[c] = (analysis.relative_time(s.stamp_ns, s.stamp_ns[k0]), s.fields['tau'])
        r = by_name['nominal']['runs']
        ratio = r['sliding_sgn']['torque_tv_window_nm_per_s'] / \
            r['sliding']['torque_tv_window_nm_per_s']
        figs.append(P.torque_traces(
            runs, out / 'torques_sgn_vs_layer.png', zoom=(0.3, 0.5),
            title=f'exact model: joint torques, sgn(s) against the boundary layer (torque TV '
                  f'{ratio:.0f}x)'))
    panels = {}
    for n in SURFACE_PANELS:
        if n in kept and 'sliding' in kept[n]:
            panels[n] = {}
            for c in ('sliding', DEFAULTS_VARIANT):
                if c not in kept[n]:
                    continue
                s = kept[n][c]
                k0 = analysis.goal_segment(s.column('goal_seq'))
                t = analysis.relative_time(s.stamp_ns[k0:], s.stamp_ns[k0])
                tr = s.fields['status'][k0:, 0] == Status.TRACKING
                panels[n][c] = (t[tr], s.fields['s'][k0:, 1][tr], s.fields['phi'][k0:, 1][tr])
    if panels:
        figs.append(P.sliding_surface_panels(panels, out / 'sliding_surface_layer.png'))
    names = [r['name'] for r in results]
    values = {c: {r['name']: (r['runs'].get(c) or {}).get('path_deviation_max_m')
                  for r in results} for c in ctrls}
    figs.append(P.overview(values, names, out / 'path_deviation_overview.png',
                           'largest distance from the line [mm]',
                           'Path deviation in every scenario (log scale; <= 1 um drawn at 1 um)'))
    values = {c: {r['name']: (r['runs'].get(c) or {}).get('final_error_m') for r in results}
              for c in ctrls}
    figs.append(P.overview(values, names, out / 'final_error_overview.png',
                           'final position error [mm]',
                           'Final error in every scenario (log scale; dotted: the settling '
                           'tolerance; <= 1 um drawn '
                           'at 1 um)', hline=1.0))
    return figs




ESTIMATE_TRACES = {
    'payload_2kg': (('payload mass [kg]', 0, 1.0, 2.0),),
    'no_rotor_inertia': tuple((f'A_{j + 1} / Jm G^2', 16 + j, float(robot.ROTOR_INERTIA[j]),
                               1.0) for j in robot.PLANAR_ACTIVE),
    'friction': tuple((f'Fv_{j + 1} / [C94]', 22 + j, float(robot.JOINT_VISCOUS[j]), 1.0)
                      for j in robot.PLANAR_ACTIVE[:2]),
    'all_errors': (('payload mass [kg]', 0, 1.0, 2.0), ('link scale 2', 11, 1.0, 1.0),
                   ('link scale 3', 12, 1.0, 1.0)),
}
"""scenario -> (label, index in theta, divisor, the plant's value after dividing) per trace."""


def estimate_trace(estimates: list, name: str) -> tuple:
    """(t, values, std, labels, truths) of ``ESTIMATE_TRACES[name]`` from decoded
    /osc/estimate records (``puma_osc.ros.osc_msgs.decode_estimate``; t = 0 at the goal, the
    lockstep run's first stamp)."""
    spec = ESTIMATE_TRACES[name]
    t = np.array([e['stamp'] for e in estimates], dtype=float) * 1e-9
    idx = [i for _, i, _, _ in spec]
    div = np.array([d for _, _, d, _ in spec])
    v = np.array([e['theta'][idx] for e in estimates]) / div
    sd = np.array([e['std'][idx] for e in estimates]) / div
    return t, v, sd, [lab for lab, _, _, _ in spec], [tr for _, _, _, tr in spec]


def _deviation(series) -> tuple:
    """(t, distance from the start-goal line [m], speed [m/s]) of a run's goal segment."""
    k0 = analysis.goal_segment(series.column('goal_seq'))
    t = analysis.relative_time(series.stamp_ns[k0:], series.stamp_ns[k0])
    pos = analysis.position_axes(series.m)
    x = series.fields['x'][k0:][:, pos]
    goal = series.fields['x_goal'][k0][pos]
    d = (goal - x[0]) / np.linalg.norm(goal - x[0])
    rel = x - x[0]
    dev = np.linalg.norm(rel - np.outer(rel @ d, d), axis=1)
    speed = np.linalg.norm(series.fields['xdot'][k0:][:, pos], axis=1)
    return t, dev, speed


def draw_adaptation(out: Path, kept: dict, estimates: dict, vmax: float) -> list:
    """adaptation.png (fixed against adapted, per adapted scenario kept) and estimate.png
    (``estimates``: scenario -> decoded /osc/estimate records)."""
    from puma_osc.studies.robustness import plots as P
    figs = []
    panels = {}
    for name in ADAPTED_SCENARIOS:
        if name == 'nominal' or name not in kept:
            continue
        runs = {c: _deviation(kept[name][c]) for c in
                ('sliding', 'velocity_pd', *ADAPTED_VARIANTS) if c in kept[name]}
        if any(c in runs for c in ADAPTED_VARIANTS):
            panels[name] = runs
    if panels:
        figs.append(P.adaptation_panels(panels, out / 'adaptation.png', vmax))
    traces = {n: estimate_trace(e, n) for n, e in estimates.items()
              if e and n in ESTIMATE_TRACES}
    if traces:
        figs.append(P.estimate_traces(traces, out / 'estimate.png'))
    return figs
