"""An independent implementation of the [C94] DH model in numpy, straight from the tables.

It shares nothing with the URDF or Pinocchio: frames from the DH transforms, the published
(unmodified) inertia tensors, M = sum m Jv^T Jv + Jw^T I Jw + rotor inertia, g from the COM
Jacobians. Used to check the URDF and the Pinocchio model.
"""

import numpy as np

from puma_osc.core import robot


def frames(q):
    """World transforms T_0 .. T_6 of the DH frames."""
    T = [np.eye(4)]
    for i in range(6):
        T.append(T[-1] @ robot.dh_transform(robot.DH_D[i], robot.DH_A[i], robot.DH_ALPHA[i],
                                            q[i]))
    return T


def _jacobian(T, point, upto):
    """6x6 geometric Jacobian (linear rows, angular rows) of a point on DH link ``upto``."""
    J = np.zeros((6, 6))
    for j in range(upto):
        z, o = T[j][:3, 2], T[j][:3, 3]
        J[:3, j] = np.cross(z, point - o)
        J[3:, j] = z
    return J


def mass_matrix(q, inertia=robot.LINK_INERTIA_PUBLISHED, rotor=True):
    """M(q) [kg m^2] from the DH tables."""
    T = frames(q)
    M = np.zeros((6, 6))
    for i in range(6):
        R = T[i + 1][:3, :3]
        com = T[i + 1][:3, :3] @ robot.LINK_COM[i] + T[i + 1][:3, 3]
        J = _jacobian(T, com, i + 1)
        Iw = R @ np.diag(inertia[i]) @ R.T
        M += robot.LINK_MASS[i] * J[:3].T @ J[:3] + J[3:].T @ Iw @ J[3:]
    if rotor:
        M += np.diag(robot.ROTOR_INERTIA)
    return M


def gravity(q, g0=9.81):
    """g(q) [N m], the torque that holds the arm against gravity."""
    T = frames(q)
    g = np.zeros(6)
    for i in range(6):
        com = T[i + 1][:3, :3] @ robot.LINK_COM[i] + T[i + 1][:3, 3]
        J = _jacobian(T, com, i + 1)
        g += robot.LINK_MASS[i] * g0 * J[2]
    return g


def tool_point(q):
    """Task point (the flange, 0.05625 m along z6 from the wrist centre) in the base frame."""
    T = frames(q)
    return T[6][:3, :3] @ np.array([0.0, 0.0, robot.FLANGE_OFFSET]) + T[6][:3, 3]


def planar_jacobian(q):
    """3x3 Jacobian of (X, Z, theta) with respect to (q2, q3, q5)."""
    T = frames(q)
    J = _jacobian(T, tool_point(q), 6)
    return J[np.ix_((0, 2, 4), robot.PLANAR_ACTIVE)]


def planar_lambda_p(q):
    """Lambda and p of the planar coordinates from the DH model."""
    a = robot.PLANAR_ACTIVE
    M = mass_matrix(q)[np.ix_(a, a)]
    J = planar_jacobian(q)
    Jinv = np.linalg.inv(J)
    return Jinv.T @ M @ Jinv, Jinv.T @ gravity(q)[list(a)]
