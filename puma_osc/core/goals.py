"""Goals in operational space: pose -> x, inverse kinematics, straight-path feasibility.

Pure (numpy and pinocchio). A goal is accepted only if it can be reached by the straight line
the controller will follow: every sample of the line (position straight, orientation coordinates
interpolated linearly, as nu makes the motion) has an inverse-kinematics solution that is
continuous with the current configuration, inside the joint limits, and with cond(J) below a
limit.
"""

import math

import eigenpy
import numpy as np

from puma_osc.core import robot
from puma_osc.core.errors import InvalidInputError, SingularConfigurationError
from puma_osc.core.opspace import OperationalSpaceModel, euler_yxz, euler_yxz_to_matrix

PLANE_TOLERANCE = 1e-3  # [m] distance of a planar goal from the plane of motion
ORIENTATION_TOLERANCE = 1e-3  # [rad] out-of-plane rotation allowed in a planar goal
QUATERNION_NORM_TOLERANCE = 1e-3


def quaternion_to_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    """Rotation matrix of a unit quaternion (x, y, z, w) (geometry_msgs order)."""
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quaternion(R: np.ndarray) -> tuple:
    """(x, y, z, w) of a rotation matrix (Shepperd's method)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        return ((R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s,
                0.25 * s)
    i = int(np.argmax([R[0, 0], R[1, 1], R[2, 2]]))
    j, k = (i + 1) % 3, (i + 2) % 3
    s = 2.0 * math.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
    q = [0.0, 0.0, 0.0]
    q[i] = 0.25 * s
    q[j] = (R[j, i] + R[i, j]) / s
    q[k] = (R[k, i] + R[i, k]) / s
    return q[0], q[1], q[2], (R[k, j] - R[j, k]) / s


def pitch_quaternion(theta: float) -> tuple:
    """(x, y, z, w) of Ry(theta): the planar tool orientation theta [rad]."""
    return 0.0, math.sin(theta / 2), 0.0, math.cos(theta / 2)


def pose_to_x(osm: OperationalSpaceModel, position, quaternion, plane_y: float) -> np.ndarray:
    """Operational coordinates of a tool pose in the base frame; InvalidInputError if invalid.

    Planar: the position must lie within PLANE_TOLERANCE of the plane y = ``plane_y`` and the
    orientation must be a rotation about the base y axis (within ORIENTATION_TOLERANCE).
    """
    position = np.asarray(position, dtype=float)
    quat = np.asarray(quaternion, dtype=float)
    if position.shape != (3,) or quat.shape != (4,):
        raise InvalidInputError('goal: expected a position (3) and a quaternion (4)')
    if not (np.isfinite(position).all() and np.isfinite(quat).all()):
        raise InvalidInputError(f'goal: expected finite numbers, got position '
                                f'{position.tolist()}, orientation {quat.tolist()}')
    norm = float(np.linalg.norm(quat))
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise InvalidInputError(
            f'goal: the orientation quaternion must have norm 1, has {norm:.6g}')
    R = quaternion_to_matrix(*(quat / norm))
    if osm.coords == 'planar':
        off = position[1] - plane_y
        if abs(off) > PLANE_TOLERANCE:
            raise InvalidInputError(
                f'goal: y = {position[1]:.6g} m is {abs(off) * 1e3:.3g} mm off the plane of '
                f'motion y = {plane_y:.6g} m (planar mode allows {PLANE_TOLERANCE * 1e3:g} mm)')
        theta = math.atan2(R[0, 2], R[2, 2])
        residual = euler_yxz_to_matrix([theta, 0.0, 0.0]).T @ R
        angle = math.acos(max(-1.0, min(1.0, (np.trace(residual) - 1.0) / 2.0)))
        if angle > ORIENTATION_TOLERANCE:
            raise InvalidInputError(
                f'goal: planar mode needs an orientation that is a rotation about the base y '
                f'axis (pitch only); this one is {math.degrees(angle):.3g} deg out of the plane')
        return np.array([position[0], position[2], theta])
    return np.concatenate([position, euler_yxz(R)])


def _newton(osm: OperationalSpaceModel, x_target: np.ndarray, q_seed: np.ndarray, tol: float,
            max_iter: int, max_step: float) -> tuple:
    """(q, cond(J) at q) by Newton's method on the moving joints from ``q_seed``."""
    q = np.array(q_seed, dtype=float)
    a = osm.active
    zeros = np.zeros(6)
    for _ in range(max_iter):
        kin = osm.kinematics(q, zeros)
        err = osm.task_error(x_target, kin.x)
        if math.sqrt(float(err.dot(err))) < tol:
            return q, kin.condition_number
        dq = eigenpy.PartialPivLU(kin.J).solve(err)  # J is square and regular (checked)
        step = float(np.abs(dq).max())
        if step > max_step:
            dq *= max_step / step
        q[a] += dq
    pos, rot = err[osm.position_axes], err[osm.orientation_axes]
    raise InvalidInputError(f'goal: no inverse-kinematics solution near the current '
                            f'configuration (residual {np.linalg.norm(pos) * 1e3:.3g} mm, '
                            f'{math.degrees(np.linalg.norm(rot)):.3g} deg)')


def solve_ik(osm: OperationalSpaceModel, x_target: np.ndarray, q_seed: np.ndarray,
             tol: float = 1e-10, max_iter: int = 30, max_step: float = 0.2) -> np.ndarray:
    """Newton's method on the moving joints from ``q_seed``; InvalidInputError if it fails."""
    return _newton(osm, x_target, q_seed, tol, max_iter, max_step)[0]


def check_straight_path(osm: OperationalSpaceModel, q_start: np.ndarray, x_goal: np.ndarray,
                        cond_limit: float, samples: int = 25) -> np.ndarray:
    """q at the goal, after checking every sample of the straight path; else InvalidInputError.

    The path is followed by continuation from ``q_start``; each sample must be inside the joint
    limits and have cond(J) <= ``cond_limit``.
    """
    x_start = osm.forward(q_start)
    step = osm.task_error(x_goal, x_start)
    q = np.array(q_start, dtype=float)
    q_prev = q
    for i in range(1, samples + 1):
        x_i = x_start + step * (i / samples)
        # seed: the previous samples extrapolated linearly (equal steps along the line), so
        # Newton needs one or two iterations; its final Jacobian gives cond(J) at the sample.
        seed = q if i == 1 else q + (q - q_prev)
        try:
            q_prev, (q, cond) = q, _newton(osm, x_i, seed, 1e-10, 30, 0.2)
        except SingularConfigurationError as e:
            raise InvalidInputError(
                f'goal: the straight path passes through a singular configuration at '
                f'{100 * i / samples:.0f} % of the way (cond(J) = '
                f'{e.condition_number:.3g})') from None
        except InvalidInputError as e:
            raise InvalidInputError(f'{e} at {100 * i / samples:.0f} % of the straight path '
                                    '(outside the reachable workspace)') from None
        if cond > cond_limit:
            raise InvalidInputError(
                f'goal: the straight path comes too close to a singularity at '
                f'{100 * i / samples:.0f} % of the way (cond(J) = {cond:.3g} > {cond_limit:g})')
        out = [(j + 1, q[j]) for j in osm.active
               if not robot.Q_MIN[j] <= q[j] <= robot.Q_MAX[j]]
        if out:
            j, v = out[0]
            raise InvalidInputError(
                f'goal: joint {j} would leave its limits ({math.degrees(v):.1f} deg not in '
                f'[{math.degrees(robot.Q_MIN[j - 1]):.0f}, {math.degrees(robot.Q_MAX[j - 1]):.0f}]'
                f' deg) at {100 * i / samples:.0f} % of the straight path')
    return q
