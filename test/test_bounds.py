"""The bounds of eqs. (24)-(26) (puma_osc.control.bounds) and the ``bounds`` tool, without ROS."""

import itertools
import json
import os
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

import puma_osc
from puma_osc.control import bounds as B
from puma_osc.control import gains as G
from puma_osc.control import sliding
from puma_osc.core import robot
from puma_osc.core.errors import InvalidInputError
from puma_osc.core.model import ModelOptions, build_model
from puma_osc.core.opspace import OperationalSpaceModel
from puma_osc.studies.robustness import bounds_cli as tool

pytestmark = pytest.mark.pure

SMALL = B.Workspace(nx=3, nz=3)
"""A 3 x 3 grid over the same region: enough for the identities, fast."""


def _bounds(**kw):
    return B.compute_bounds(B.ModelError(**kw), SMALL)


def test_exact_model_has_no_error():
    """Exact model, fresh estimate: G = I, sigma = beta_0 = g_0 = 1, alpha_0 = alpha_1 = 0."""
    b = _bounds()
    assert b.sigma_min == pytest.approx(1.0, abs=1e-9)
    assert b.sigma_max == pytest.approx(1.0, abs=1e-9)
    assert b.beta_0 == pytest.approx(1.0, abs=1e-9) and b.g_0 == pytest.approx(1.0, abs=1e-9)
    assert np.allclose(b.alpha_0_axis, 0.0, atol=1e-9)
    assert np.allclose(b.alpha_1_axis, 0.0, atol=1e-9)
    assert b.alpha_0_eq24 == pytest.approx(0.0, abs=1e-9) and b.coupling < 1e-9
    assert np.all(b.friction_axis == 0.0)


@pytest.mark.parametrize('scale', [0.8, 1.2])
def test_pure_mass_scale_without_rotor_inertia_is_a_scalar_gain(scale):
    """With no rotor inertia anywhere, a mass scale c makes Lambda-hat = c Lambda, Pi~ =
    (c - 1) Pi, p~ = (c - 1) p: G = c I, sigma_min = sigma_max = c, beta_0 = 1, g_0 = c,
    alpha_0 = |c - 1| max |(Lambda^-1 p)_i|, alpha_1 = |c - 1| max ||(Lambda^-1 Pi T)_i|| (T:
    the products of eq. 6 in length units, each divided by L per orientation rate in it)."""
    truth = ModelOptions(rotor_inertia=False)
    b = _bounds(truth=truth, estimate=ModelOptions(rotor_inertia=False, mass_scale=scale))
    assert b.sigma_min == pytest.approx(scale, rel=1e-9)
    assert b.sigma_max == pytest.approx(scale, rel=1e-9)
    assert b.beta_0 == pytest.approx(1.0, abs=1e-9) and b.g_0 == pytest.approx(scale, rel=1e-9)
    models = B.BoundsModels(B.ModelError(truth=truth))
    points, qs = B.grid_configurations(models.truth, SMALL)
    a0 = np.zeros(3)
    a1 = np.zeros(3)
    L = 0.381 / 1.0  # V_max / omega_max [m/rad]
    T = np.diag([1, 1, 1 / L, 1, 1 / L, 1 / L**2])  # pairs (00 01 02 11 12 22), 2 = theta
    for q in qs:
        d = models.truth.evaluate(q)
        a0 = np.maximum(a0, np.abs(np.linalg.solve(d.Lambda, d.p)))
        a1 = np.maximum(a1, np.linalg.norm(np.linalg.solve(d.Lambda, d.Pi) @ T, axis=1))
    assert np.allclose(b.alpha_0_axis, abs(scale - 1) * a0, rtol=1e-7)
    assert np.allclose(b.alpha_1_axis, abs(scale - 1) * a1, rtol=1e-7)


def test_mass_scale_with_rotor_inertia_gives_a_gain_between_one_and_the_scale():
    """With the (unscaled) rotor inertia in both models, G = I + (c - 1) J M^-1 M_links J^-1:
    its eigenvalues lie between 1 and c at every point, and the margin is below c's."""
    err = B.ModelError(estimate=ModelOptions(mass_scale=1.2))
    models = B.BoundsModels(err)
    _, qs = B.grid_configurations(models.truth, SMALL)
    for q in qs:
        ev = np.linalg.eigvals(models.at(models.truth.forward(q), q).G).real
        assert np.all(ev > 1.0 - 1e-9) and np.all(ev < 1.2 + 1e-9)
    b = B.compute_bounds(err, SMALL)
    assert 1.0 < b.beta_0 < 1.2 and 1.0 < b.g_0 < 1.2


def test_unknown_payload_is_a_plant_error_with_a_vertical_gravity_error():
    """A payload at the task point (the tool frame origin) changes the plant's gravity by a pure
    vertical force m g: p~ = (0, -m g, 0), so eps0 = Lambda_true^-1 (0, -m g, 0)."""
    m = 2.0
    err = B.ModelError(truth=ModelOptions(payload_mass=m))
    models = B.BoundsModels(err)
    q = robot.Q_PAPER_START
    pe = models.at(models.truth.forward(q), q)
    Lam = models.truth.evaluate(q).Lambda
    assert np.allclose(pe.eps0, np.linalg.solve(Lam, [0.0, -m * 9.81, 0.0]), atol=1e-9)
    b = B.compute_bounds(err, SMALL)
    assert b.sigma_min < 1.0 < b.beta_0


def test_payload_bounds_grow_with_the_payload():
    """alpha_0 (Z) and beta_0 grow monotonically with the unknown payload."""
    rows = [_bounds(truth=ModelOptions(payload_mass=m)) for m in (0.5, 1.0, 2.0, 2.5)]
    assert all(a.alpha_0_axis[1] < b.alpha_0_axis[1] for a, b in zip(rows, rows[1:], strict=False))
    assert all(a.beta_0 < b.beta_0 for a, b in zip(rows, rows[1:], strict=False))


def test_stale_estimate_error_grows_with_its_age():
    """An estimate evaluated 10, 30, 90 ms earlier along the path: beta_0 and alpha_1 grow."""
    rows = [_bounds(estimate_age_s=age) for age in (0.01, 0.03, 0.09)]
    assert 1.0 < rows[0].beta_0 < rows[1].beta_0 < rows[2].beta_0
    assert rows[0].alpha_1_axis[1] < rows[1].alpha_1_axis[1] < rows[2].alpha_1_axis[1]


def test_friction_bound_is_the_worst_case_over_the_coulomb_signs():
    """The friction disturbance d = J (M + A)^-1 tau_f bound equals the largest |d_i| over all
    sign combinations of the joint friction at the path's speed, and leaves eps alone."""
    err = B.ModelError(friction=True)
    models = B.BoundsModels(err)
    q = robot.Q_PAPER_START
    pe = models.at(models.truth.forward(q), q)
    a = models.truth.active
    d = models.truth.evaluate(q)
    from puma_osc.core.model import mass_matrix
    M = mass_matrix(models.truth.model, models.truth.data, q)[np.ix_(a, a)]
    A = d.J @ np.linalg.inv(M)
    qdot = np.linalg.solve(d.J, [0.0, -err.v_max, 0.0])
    tc = np.maximum(robot.JOINT_COULOMB_POS, -robot.JOINT_COULOMB_NEG)[a]
    mag = robot.JOINT_VISCOUS[a] * np.abs(qdot) + tc
    worst = np.zeros(3)
    for signs in itertools.product((-1.0, 1.0), repeat=3):
        worst = np.maximum(worst, np.abs(A @ (np.array(signs) * mag)))
    assert np.allclose(pe.friction, worst, rtol=1e-9)
    assert np.allclose(pe.eps0, 0.0, atol=1e-9)


def test_ties_on_the_grid_go_to_the_first_point():
    """Values equal up to rounding are a tie that goes to the first grid point, so that on the
    exact model (G = I everywhere) the SVD's rounding does not pick the worst points."""
    assert B.first_extreme([1.0, 1.0 + 1e-15, 1.0 - 1e-16], largest=True) == 0
    assert B.first_extreme([1.0, 1.0 - 1e-15, 1.0 + 1e-16], largest=False) == 0
    assert B.first_extreme([1.0, 1.0 + 1e-6, 1.0], largest=True) == 1
    assert B.first_extreme([3e-17, 1e-16, 0.0], largest=True) == 0
    b = _bounds()
    first = [round(float(v), 4) for v in SMALL.points()[0][:2]]
    assert b.worst == {'sigma_min_at': first, 'sigma_max_at': first, 'alpha_0_z_at': first}
    assert len(b.G_cases) == 1


def test_grid_points_are_reached_by_their_configurations():
    """The IK of every grid point reproduces it (the bounds are evaluated where they say)."""
    osm = OperationalSpaceModel(build_model(ModelOptions()), 'planar')
    points, qs = B.grid_configurations(osm, SMALL)
    for x, q in zip(points, qs, strict=True):
        assert np.allclose(osm.forward(q), x, atol=1e-9)


def test_table1_gains_keep_the_unit_mass_in_the_layer_and_the_filter_needs_a_share():
    """On the exact unit mass Table 1's gains keep s in the layer through the nu switch; with
    alpha_0 = alpha_1 = 0 they do not, and the filter's share of alpha_0 restores it."""
    t1 = G.SlidingGains.from_table1(3, (0, 1), (2,))
    assert B.unit_mass_run(t1).excursion <= 0.0
    bare = G.SlidingGains.from_table1(3, (0, 1), (2,), alpha_0=np.zeros(3), alpha_1=np.zeros(3))
    assert B.unit_mass_run(bare).excursion > 0.0
    a = B.filter_allowance(bare, safety=1.0)
    assert a > 0.0
    rot = np.array([1.0, 1.0, G.OMEGA_MAX / G.V_MAX])
    fixed = G.SlidingGains.from_table1(3, (0, 1), (2,), alpha_0=a * rot, alpha_1=np.zeros(3))
    assert B.unit_mass_run(fixed).excursion <= 0.0
    assert B.unit_mass_run(fixed).final_error_m < 1e-6


def _growth_per_tick(gains, plant_gain, dt=B.UNIT_MASS_DT, ticks=200):
    """The per-tick factor of |(x~, xdot)| of the sliding law on xddot = plant_gain u (held over
    dt) from a tiny error, over the ticks where it stays tiny (the law's linear region)."""
    layout = G.axis_layout(3, (0, 1), (2,))
    state = sliding.SlidingState()
    x = np.array([1e-8, -2e-8, 1.5e-8])
    v = np.zeros(3)
    norms = []
    for _ in range(ticks):
        acc = plant_gain @ sliding.sliding_step(gains, state, x, v, dt, layout).u
        x, v = x + v * dt + 0.5 * acc * dt * dt, v + acc * dt
        norms.append(float(np.linalg.norm(np.r_[x, v])))
        if not 1e-15 < norms[-1] < 1e-4:
            break
    half = len(norms) // 2
    return (norms[-1] / norms[half]) ** (1.0 / (len(norms) - 1 - half))


@pytest.mark.parametrize('gain', [1.0, 1.8, 12.0])
def test_sampled_radius_is_the_growth_of_the_law_at_the_goal(gain):
    """The spectral radius of the linearized sampled loop is the per-tick factor by which the
    sliding law's error shrinks (G = g_0 I, 1.8 g_0 I) or grows (12 g_0 I) near the goal (gains
    whose modes are real, so that the norm's factor is the radius)."""
    g = G.SlidingGains.from_table1(3, (0, 1), (2,), beta_0=1.5, g_0=0.8)
    Gm = gain * g.g_0 * np.eye(3)
    rho = B.sampled_radius(g, Gm)
    assert (rho < 1.0) == (gain < 2.0)
    assert _growth_per_tick(g, Gm) == pytest.approx(rho, rel=0.02)


def test_filter_allowance_leaves_out_a_plant_the_law_cannot_settle_on():
    """A worst G on which the sampled law cannot settle (radius >= 1: here 12 g_0 I, which no
    alpha_0 changes) does not enter the filter's share; one it settles on does."""
    g = G.SlidingGains.from_table1(3, (0, 1), (2,), alpha_0=np.zeros(3), alpha_1=np.zeros(3))
    wild, mild = 12.0 * np.eye(3), np.diag([0.8, 1.2, 1.0])
    assert B.settling_plants(g, [wild, mild]) == [mild]
    assert B.filter_allowance(g, plant_gains=[wild]) == B.filter_allowance(g)
    with pytest.raises(InvalidInputError, match='boundary_layer'):
        B.sampled_radius(G.SlidingGains.from_table1(3, (0, 1), (2,), switching='sgn'))


def test_servo_gains_add_model_friction_and_filter_shares():
    """alpha_0_position = model + friction + filter; beta_0, g_0 are eq. (25)'s."""
    b = B.compute_bounds(B.ModelError(friction=True, truth=ModelOptions(payload_mass=1.0)),
                         SMALL)
    g = B.servo_gains(b)
    parts = g.parts
    assert g.params['alpha_0_position'] == pytest.approx(
        parts['alpha_0_model'][0] + parts['alpha_0_friction'][0] + parts['alpha_0_filter'][0])
    assert g.params['beta_0'] == b.beta_0 and g.params['g_0'] == b.g_0
    assert parts['alpha_0_friction'][0] > 0.0 and parts['alpha_0_model'][0] > 0.0


def test_bad_inputs_are_rejected_with_a_message():
    """A non-unit direction, a negative age, an empty grid are refused."""
    with pytest.raises(InvalidInputError, match='direction'):
        B.ModelError(direction=(0.0, -2.0))
    with pytest.raises(InvalidInputError, match='estimate_age_s'):
        B.ModelError(estimate_age_s=-0.01)
    with pytest.raises(InvalidInputError, match='nx, nz'):
        B.Workspace(nx=0)
    with pytest.raises(InvalidInputError, match='at least one'):
        B.bounds_from_points([])


# -- the tool -------------------------------------------------------------------------------

def test_tool_prints_the_bounds_beside_table1(capsys):
    """``bounds payload_2kg`` prints beta_0, g_0, alpha_0, alpha_1 and Table 1's values."""
    assert tool.main(['payload_2kg', '--nx', '3', '--nz', '3']) == 0
    out = capsys.readouterr().out
    for text in ('beta_0 = sqrt(smax/smin) (25)', 'g_0 = sqrt(smin smax) (25)',
                 'alpha_0 per axis', 'alpha_1 per axis', '100 in/s^2', '2.0 /in',
                 'friction |d_i|', 'alpha_0_position'):
        assert text in out, text


def test_tool_json_has_the_bounds_and_the_gains(capsys):
    """``bounds --json nominal friction``: one record per scenario with bounds and gains."""
    assert tool.main(['--json', 'nominal', 'friction', '--nx', '3', '--nz', '3']) == 0
    doc = json.loads(capsys.readouterr().out)
    names = [s['scenario'] for s in doc['scenarios']]
    assert names == ['nominal', 'friction']
    for s in doc['scenarios']:
        assert set(tool.GAIN_KEYS) <= set(s['gains'])
        assert s['bounds']['beta_0'] >= 1.0
    assert doc['scenarios'][1]['bounds']['friction_axis'][1] > 0.0
    assert doc['table1']['beta_0'] == 1.2


def test_tool_says_which_worst_g_the_filter_share_leaves_out():
    """Without the rotor inertia in the estimate the sampled law cannot settle on the worst G:
    the report and the generated block say the filter's share left them out (and it is 0)."""
    r = tool.evaluate('no_rotor_inertia', B.Workspace(nx=2, nz=2), 1.2)
    parts = r['gain_parts']
    assert parts['G_cases_left_out'] == len(parts['G_cases_radius']) > 0
    assert min(parts['G_cases_radius']) > B.SETTLING_RADIUS
    assert parts['alpha_0_filter'] == [0.0, 0.0]
    assert 'the filter share leaves out' in tool.text_report(r)
    block = tool.generated_block(r, 'no_rotor_inertia')
    assert '# the filter share leaves out' in block
    assert max(len(line) for line in block.splitlines()[2:]) <= 99
    assert tool.left_out_note(tool.evaluate('nominal', SMALL, 1.2)['gain_parts']) == ''


def test_unknown_scenario_is_an_error(capsys):
    """A scenario name that does not exist: exit 1 and the known names in the message."""
    assert tool.main(['no_such_scenario']) == 1
    assert 'no scenario' in capsys.readouterr().err


def test_write_keeps_the_hand_written_part(tmp_path, capsys):
    """--write replaces only the generated block, and a second write changes nothing."""
    f = tmp_path / 'mine.yaml'
    f.write_text('# my scenario\ndescription: test\nsim:\n  payload_mass: 1.0\n')
    assert tool.main([str(f), '--write', '--nx', '3', '--nz', '3']) == 0
    first = f.read_text()
    assert first.startswith('# my scenario\ndescription: test\n') and tool.MARKER in first
    assert tool.main([str(f), '--write', '--nx', '3', '--nz', '3']) == 0
    assert f.read_text() == first


def test_scenario_files_hold_current_gains():
    """Every config/scenarios file's generated block holds the gains ``bounds`` computes now
    (else: ``bounds --all --write``)."""
    names = tool.all_scenarios()
    assert len(names) == 13
    for name in names:
        r = tool.evaluate(name, B.Workspace(), 1.2)
        _, doc = tool.load_scenario(name)
        assert tool.stale_gains(doc, r['gains']) == [], name


# -- the same gains on every CPU ------------------------------------------------------------

KERNELS = ('Haswell', 'SkylakeX')
"""OpenBLAS kernels (OPENBLAS_CORETYPE) whose rounding differs: FMA on AVX2, AVX-512."""

KERNEL_SCENARIOS = ('no_rotor_inertia', 'all_errors')
"""The scenarios whose worst G the sampled law cannot settle on (their filter's share moved by
up to 1e-4 relative between these kernels on a 2 x 2 grid while it bisected over those G)."""

KERNEL_PROBE = """
import ctypes, json, sys
import numpy
from puma_osc.control import bounds as B
from puma_osc.studies.robustness import bounds_cli as tool
core = None
for path in sorted({w for w in open('/proc/self/maps').read().split() if 'openblas' in w}):
    for name in ('scipy_openblas_get_corename64_', 'openblas_get_corename64_',
                 'openblas_get_corename'):
        f = getattr(ctypes.CDLL(path), name, None)
        if f is not None:
            f.restype = ctypes.c_char_p
            core = f().decode()
ws = B.Workspace(nx=2, nz=2)
print(json.dumps({'core': core, 'gains': {n: tool.evaluate(n, ws, 1.2)['gains']
                                          for n in sys.argv[1:]}}))
"""
"""Prints the OpenBLAS kernel in use (None if it cannot tell) and the gains of its arguments."""


def test_gains_do_not_depend_on_the_blas_kernel():
    """The bounds tool's gains agree to 1e-9 relative under OpenBLAS's Haswell and SkylakeX
    kernels (each in a process of its own) on the scenarios whose worst G the sampled law cannot
    settle on; skipped where the CPU cannot run one of them."""
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(
        [str(Path(puma_osc.__file__).resolve().parents[1]), env.get('PYTHONPATH', '')])
    procs = {}
    for kernel in KERNELS:
        env['OPENBLAS_CORETYPE'] = kernel
        procs[kernel] = subprocess.Popen(
            [sys.executable, '-c', KERNEL_PROBE, *KERNEL_SCENARIOS], env=dict(env),
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    out = {}
    for kernel, proc in procs.items():
        stdout, stderr = proc.communicate(timeout=120)
        if proc.returncode < 0:  # e.g. SIGILL: the CPU lacks the kernel's instructions
            pytest.skip(f'OPENBLAS_CORETYPE={kernel} does not run here: {stderr[-200:]}')
        assert proc.returncode == 0, stderr
        out[kernel] = json.loads(stdout)
        core = out[kernel]['core']
        if core is not None and core.lower() != kernel.lower():
            pytest.skip(f'OPENBLAS_CORETYPE={kernel} ran the {core} kernel here')
    ref, other = (out[k]['gains'] for k in KERNELS)
    for name in KERNEL_SCENARIOS:
        for key in tool.GAIN_KEYS:
            assert other[name][key] == pytest.approx(ref[name][key], rel=1e-9, abs=1e-12), \
                f'{name}.{key}'
