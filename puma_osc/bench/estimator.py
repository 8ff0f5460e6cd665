"""Benchmark of the parameter estimator: the cost of one joint state, and how fast it learns.

    python -m puma_osc.bench.estimator [--n 3000]

Cost: ``DynamicsEstimator.update`` on the joint states of a sum-of-sines motion at 1 kHz (every
parameter excited, the full update), timed per call, beside its parts: the two momentum
regressors alone, and Pinocchio's ``computeJointTorqueRegressor`` (a floor: one Pinocchio call
of the same size from Python). Target: <= 100 us per joint state (median).

Learning (exact rnea data at 1 kHz, the motion of test_estimator.py): the time until a 2 kg
payload's mass stays within 5 % (target 0.2 s), starting from the nominal model; the same when
the payload arrives after 2 s without it, with no reset and with ``reset_payload`` at the
change; the identification error of every group after 3 s on a perturbed robot.
"""

import argparse
import time

import numpy as np
import pinocchio as pin

from puma_osc.core import estimator as E
from puma_osc.core import robot

COST_TARGET_US = 100.0
PAYLOAD_TARGET_S = 0.2
TOLERANCE = 0.05
FREQUENCIES_HZ = np.array([0.3, 0.7, 1.3, 2.1, 3.1])


def trajectory(duration_s: float, seed: int = 0, amplitude: float = 0.3):
    """(t [s], q, qdot, qddot) of a sum of sines about the paper's start pose, sampled at 1 kHz
    (also the identification tests' trajectory)."""
    rng = np.random.default_rng(seed)
    w = 2 * np.pi * FREQUENCIES_HZ
    A = rng.uniform(0.3, 1.0, (6, w.size)) * amplitude / np.arange(1, w.size + 1)
    phase = rng.uniform(0, 2 * np.pi, (6, w.size))
    t = np.arange(int(round(duration_s * 1000)) + 1) * 1e-3
    arg = w * t[:, None, None] + phase
    q = robot.Q_PAPER_START + (A * np.sin(arg)).sum(-1) - (A * np.sin(phase)).sum(-1)
    return t, q, (A * w * np.cos(arg)).sum(-1), (-A * w**2 * np.sin(arg)).sum(-1)


def torques(theta, q, qdot, qddot, eps):
    model = E.model_from_parameters(theta)
    data = model.createData()
    return np.array([pin.rnea(model, data, q[k], qdot[k], qddot[k])
                     + E.friction_torque(theta, qdot[k], eps) for k in range(len(q))])


def _verdict(ok: bool) -> str:
    return 'met' if ok else 'MISSED'


def _stats(t_us: np.ndarray) -> str:
    return (f'median {np.median(t_us):6.1f}  p90 {np.percentile(t_us, 90):6.1f}  '
            f'p99 {np.percentile(t_us, 99):6.1f} us')


def cost(n: int):
    est = E.DynamicsEstimator()
    theta = est.theta0.copy()
    theta[E.PAYLOAD] = E.inertial_parameters(2.0, [0.0, 0.02, 0.05])
    t, q, qdot, qddot = trajectory(n / 1000.0)
    tau = torques(theta, q, qdot, qddot, est.config.coulomb_velocity_scale)
    clock = time.perf_counter
    upd, reg, floor = np.empty(len(t)), np.empty(len(t)), np.empty(len(t))
    model, data = est.model, est.data
    for k in range(len(t)):
        t0 = clock()
        est.update(q[k], qdot[k], tau[k], k * 1_000_000)
        t1 = clock()
        est.momentum_regressors(q[k], qdot[k])
        t2 = clock()
        pin.computeJointTorqueRegressor(model, data, q[k], qdot[k], qddot[k])
        t3 = clock()
        upd[k], reg[k], floor[k] = t1 - t0, t2 - t1, t3 - t2
    frozen = int(est.state.frozen.sum())
    skip = min(100, len(t) // 10)  # warm-up
    upd, reg, floor = (x[skip:] * 1e6 for x in (upd, reg, floor))
    print(f'cost per joint state, {len(upd)} joint states of sum-of-sines motion at 1 kHz '
          f'({frozen} of {E.N_PARAMETERS} parameters frozen at the end):')
    print(f'  update (all of it)            {_stats(upd)}')
    print(f'  momentum regressors (part)    {_stats(reg)}')
    print(f'  floor: computeJointTorqueRegressor {_stats(floor)}')
    med = float(np.median(upd))
    print(f'  update median {med:.1f} us <= {COST_TARGET_US:g} us per joint state: '
          f'{_verdict(med <= COST_TARGET_US)}')


def time_to_payload(est, q, qdot, tau, start: int, mass: float) -> float:
    """Seconds of motion from sample ``start`` until the mass estimate stays within
    TOLERANCE of ``mass`` (inf if it never does); feeds q, qdot, tau from ``start``."""
    inside = np.empty(len(q) - start, bool)
    for k in range(start, len(q)):
        est.update(q[k], qdot[k], tau[k], k * 1_000_000)
        inside[k - start] = abs(est.estimate().payload_mass - mass) <= TOLERANCE * mass
    if not inside[-1]:
        return float('inf')
    outside = np.flatnonzero(~inside)
    return (outside[-1] + 1 if outside.size else 0) * 1e-3


def learning():
    eps = E.EstimatorConfig().coulomb_velocity_scale
    est = E.DynamicsEstimator()
    nominal = est.theta0.copy()
    loaded = nominal.copy()
    loaded[E.PAYLOAD] = E.inertial_parameters(2.0, [0.0, 0.02, 0.05])
    t, q, qdot, qddot = trajectory(1.0, seed=7)
    tau = torques(loaded, q, qdot, qddot, eps)
    fresh = time_to_payload(est, q, qdot, tau, 0, 2.0)
    print(f'2 kg payload from the nominal model: within {TOLERANCE:.0%} after {fresh:.3f} s of '
          f'motion <= {PAYLOAD_TARGET_S:g} s: {_verdict(fresh <= PAYLOAD_TARGET_S)}')
    t, q, qdot, qddot = trajectory(3.5, seed=7)
    change = 2000
    tau = np.vstack([torques(nominal, q[:change], qdot[:change], qddot[:change], eps),
                     torques(loaded, q[change:], qdot[change:], qddot[change:], eps)])
    for label, reset in (('no reset', False), ('reset_payload() at the change', True)):
        est = E.DynamicsEstimator()
        for k in range(change):
            est.update(q[k], qdot[k], tau[k], k * 1_000_000)
        if reset:
            est.reset_payload()
        after = time_to_payload(est, q, qdot, tau, change, 2.0)
        print(f'2 kg payload picked up after 2 s of motion without it, {label}: within '
              f'{TOLERANCE:.0%} after {after:.3f} s')
    est = E.DynamicsEstimator()
    truth = est.theta0.copy()
    truth[E.PAYLOAD] = E.inertial_parameters(2.0, [0.03, -0.02, 0.08],
                                             np.diag([0.01, 0.012, 0.006]))
    truth[E.SCALE] = [1.1, 1.15, 0.9, 1.1, 1.0, 1.0]
    truth[E.ROTOR] *= [1.0, 0.9, 1.1, 1.15, 0.9, 1.1]
    truth[E.VISCOUS] = robot.JOINT_VISCOUS
    truth[E.COULOMB] = robot.JOINT_COULOMB_POS
    t, q, qdot, qddot = trajectory(3.0)
    tau = torques(truth, q, qdot, qddot, eps)
    rng = np.random.default_rng(4)
    for label, noise in (('exact data', None), ('noisy data (1e-4 rad, 1e-3 rad/s, 0.5 N m)',
                                                 (1e-4, 1e-3, 0.5))):
        est = E.DynamicsEstimator()
        for k in range(len(t)):
            qk, qdk, tk = q[k], qdot[k], tau[k]
            if noise:
                qk = qk + rng.normal(0, noise[0], 6)
                qdk = qdk + rng.normal(0, noise[1], 6)
                tk = tk + rng.normal(0, noise[2], 6)
            est.update(qk, qdk, tk, k * 1_000_000)
        e = est.estimate()

        def rel(sl, e=e):
            return np.abs(e.theta[sl] - truth[sl]) / np.abs(truth[sl])
        com_err = np.linalg.norm(e.payload_com - [0.03, -0.02, 0.08]) * 1e3
        print(f'after 3 s, {label}: payload mass {abs(e.payload_mass - 2.0) / 2.0:.2%} off, '
              f'centre of mass {com_err:.1f} mm off; largest relative error: link scales '
              f'2-4 {rel(slice(11, 14)).max():.1%}, rotor inertia 2-6 '
              f'{rel(slice(17, 22)).max():.1%}, viscous 1-3 {rel(slice(22, 25)).max():.1%}, '
              f'Coulomb 1-3 {rel(slice(28, 31)).max():.1%}')
        tv, qv, qdv, qddv = trajectory(1.0, seed=5)
        ref = torques(truth, qv[::10], qdv[::10], qddv[::10], eps)
        got = torques(e.theta, qv[::10], qdv[::10], qddv[::10], eps)
        rms = np.sqrt(((got - ref) ** 2).mean(0)) / np.sqrt((ref ** 2).mean(0))
        print(f'  torque of another motion: rms error / rms torque per joint '
              f'{np.array2string(rms * 100, precision=2)} %')


def main(args=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--n', type=int, default=3000, help='joint states timed')
    ns = ap.parse_args(args)
    cost(ns.n)
    learning()


if __name__ == '__main__':
    main()
