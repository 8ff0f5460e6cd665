"""The fidelity targets of the paper's experiment, checked on a run's metrics (no ROS here).

The targets (docs/paper.md): the sliding run enters its boundary layer within
0.1 s, stays within 0.5 mm of the straight line, cruises within 3 % of V_max, ends within
0.1 mm of the goal, settles to 1 mm within 1.2 s and never saturates a joint; PD of eq. (13)
deviates by at least 10 mm and by at least 20 times the sliding run's deviation (the paper's
"poor coordination").
"""

ENTRY_S = 0.1  # [s] boundary layer entered within
PATH_DEVIATION_M = 0.5e-3  # [m] largest distance from the straight line
CRUISE_TOLERANCE = 0.03  # [-] |cruise / V_max - 1|
FINAL_ERROR_M = 0.1e-3  # [m]
SETTLE_S = 1.2  # [s] to 1 mm
PD_DEVIATION_M = 10e-3  # [m] PD at least
PD_RATIO = 20.0  # [-] PD deviation / sliding deviation at least


def _target(name: str, value, limit: str, met) -> dict:
    return {'target': name, 'value': value, 'limit': limit, 'met': met}


def _le(value, limit) -> 'bool | None':
    return None if value is None else bool(value <= limit)


def check(sliding: dict, pd: 'dict | None' = None) -> list:
    """One dict per target (target, value, limit, met: True, False or None when the metric is
    missing) from the metrics of a sliding run and, if given, a PD run of the same setting."""
    s = sliding
    cruise = s.get('cruise_speed_ratio')
    out = [
        _target('starts outside the boundary layer', s.get('starts_outside_boundary_layer'),
                'true', s.get('starts_outside_boundary_layer')),
        _target('boundary layer entered [s]', s.get('boundary_layer_entry_s'),
                f'<= {ENTRY_S:g}', _le(s.get('boundary_layer_entry_s'), ENTRY_S)),
        _target('path deviation [m]', s.get('path_deviation_max_m'),
                f'<= {PATH_DEVIATION_M:g}', _le(s.get('path_deviation_max_m'),
                                                PATH_DEVIATION_M)),
        _target('cruise speed / V_max', cruise, f'within {CRUISE_TOLERANCE:.0%} of 1',
                None if cruise is None else bool(abs(cruise - 1.0) <= CRUISE_TOLERANCE)),
        _target('final error [m]', s.get('final_error_m'), f'<= {FINAL_ERROR_M:g}',
                _le(s.get('final_error_m'), FINAL_ERROR_M)),
        _target('settled to 1 mm [s]', s.get('settle_time_s'), f'<= {SETTLE_S:g}',
                _le(s.get('settle_time_s'), SETTLE_S)),
        _target('torque saturation (fraction of ticks)', s.get('saturation_fraction'), '0',
                None if s.get('saturation_fraction') is None
                else s['saturation_fraction'] == 0.0),
    ]
    if pd is not None:
        dev, ref = pd.get('path_deviation_max_m'), s.get('path_deviation_max_m')
        out.append(_target('PD path deviation [m]', dev, f'>= {PD_DEVIATION_M:g}',
                           None if dev is None else bool(dev >= PD_DEVIATION_M)))
        ratio = None if dev is None or not ref else dev / ref
        out.append(_target('PD / sliding path deviation', ratio, f'>= {PD_RATIO:g}',
                           None if ratio is None else bool(ratio >= PD_RATIO)))
    return out


def all_met(targets) -> bool:
    """True when every target is met (a missing metric is not met)."""
    return all(t['met'] is True for t in targets)


def report_lines(targets) -> list:
    """One line per target: PASS, MISS (or MISSING when the metric is absent), the target,
    its value and its limit."""
    out = []
    for t in targets:
        verdict = {True: 'PASS', False: 'MISS', None: 'MISSING'}[t['met']]
        value = t['value']
        shown = f'{value:.4g}' if isinstance(value, float) else str(value)
        out.append(f'  {verdict:7} {t["target"]}: {shown} (target {t["limit"]})')
    return out


def disturbance_warning(metrics: dict) -> 'str | None':
    """A warning for a real-time run the machine disturbed (the sim fell behind and dropped
    time, or its watchdog braked), else None. Lockstep runs are never disturbed."""
    if metrics.get('mode') != 'realtime':
        return None
    overruns = metrics.get('sim_overruns') or 0
    dropped = metrics.get('sim_dropped_s') or 0.0
    trips = metrics.get('watchdog_trips') or 0
    if not (overruns or dropped or trips):
        return None
    return (f'WARNING: the machine disturbed this real-time run ({metrics.get("label")}): '
            f'{overruns} sim overrun(s), {dropped:.3g} s of dropped time, {trips} watchdog '
            'trip(s); its figures say more of the machine than of the controller. Run it in '
            'lockstep (--mode lockstep) for figures that do not depend on the machine.')


def run_report(runs) -> 'tuple[list, bool]':
    """(lines, all met) for the runs of one analysis: the targets of each sliding run (with
    the first PD run of eq. (13) beside it, if any), then the disturbance warnings."""
    lines, met = [], True
    pd = next((r for r in runs if r.get('controller') == 'pd'), None)
    for r in runs:
        if r.get('controller') not in ('sliding', 'sliding_sgn'):
            continue
        targets = check(r, pd)
        lines.append(f'fidelity targets of the paper experiment, {r.get("label")}:')
        lines += report_lines(targets)
        met = met and all_met(targets)
    for r in runs:
        warning = disturbance_warning(r)
        if warning:
            lines.append(warning)
    return lines, met
