"""The tests' routes around the operational-space model: mu by another way, and x -> pose.

``mu_direct`` computes mu from the joint-space dynamics, mu = J^-T b - Lambda Jdot qdot, with b
by RNEA and Jdot qdot from the frame's classical acceleration (Pinocchio's forward kinematics
on the model without gravity): independent of the Coriolis matrices, Jacobian time variations
and quadratic forms ``OperationalSpaceModel.evaluate`` builds Pi and mu from
(test_opspace.py checks the two agree). ``x_to_pose`` is the inverse of
``puma_osc.core.goals.pose_to_x``: the tool pose of operational coordinates, for goals made
from x (test_goals.py checks the round trip).
"""

import numpy as np
import pinocchio as pin

from puma_osc.core import goals
from puma_osc.core.opspace import (
    OperationalSpaceModel,
    _euler_rate_matrix_dot_times,
    _euler_rate_matrix_inv,
    euler_yxz_to_matrix,
)

_LWA = pin.LOCAL_WORLD_ALIGNED


def _drift(osm: OperationalSpaceModel, q: np.ndarray, qdot_full: np.ndarray,
           x: np.ndarray) -> tuple:
    """(b(q, qdot) on the active joints, (Jdot qdot) of x) by RNEA and forward kinematics."""
    mng = osm.model_no_gravity
    dng = mng.createData()
    zero = np.zeros(6)
    b = pin.rnea(mng, dng, q, qdot_full, zero)[osm.active]
    pin.forwardKinematics(mng, dng, q, qdot_full, zero)
    acc = pin.getFrameClassicalAcceleration(mng, dng, osm.frame_id, _LWA)
    lin, ang = acc.linear, acc.angular
    if osm.coords == 'planar':
        return b, np.array([lin[0], lin[2], ang[1]])
    vel = pin.getFrameVelocity(mng, dng, osm.frame_id, _LWA)
    Einv = _euler_rate_matrix_inv(x[3], x[4])
    rdot = Einv @ vel.angular
    rdd = Einv @ (ang - _euler_rate_matrix_dot_times(x[3], x[4], rdot))
    return b, np.concatenate([lin, rdd])


def mu_direct(osm: OperationalSpaceModel, q, qdot) -> np.ndarray:
    """mu from the joint-space dynamics, J^-T b - Lambda Jdot qdot (independent of Pi)."""
    q = np.asarray(q, dtype=float)
    qdot = np.asarray(qdot, dtype=float)
    dyn = osm.evaluate(q)
    Jinv = np.linalg.inv(dyn.J)
    qdot_full = np.zeros(6)
    qdot_full[osm.active] = qdot[osm.active]
    b, drift = _drift(osm, q, qdot_full, dyn.x)
    return Jinv.T @ b - dyn.Lambda @ drift


def x_to_pose(osm: OperationalSpaceModel, x: np.ndarray, plane_y: float) -> tuple:
    """(position (3,), quaternion (x, y, z, w)) of operational coordinates x."""
    if osm.coords == 'planar':
        return np.array([x[0], plane_y, x[1]]), goals.pitch_quaternion(x[2])
    return (np.asarray(x[:3], float),
            goals.matrix_to_quaternion(euler_yxz_to_matrix(x[3:])))
