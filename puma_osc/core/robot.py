"""Published PUMA 560 parameters and the URDF built from them.

Source: [C94] P. Corke, B. Armstrong-Helouvry, "A search for consensus among model parameters
reported for the PUMA 560 robot", ICRA 1994 (standard DH); peak torques from [AKB86] (B.
Armstrong, O. Khatib, J. Burdick, ICRA 1986), speed limits derived by Corke. docs/puma560.md
says what is taken from where and which two published values are changed.

Frame recipe (reproduces the DH model exactly, ``q_URDF = q_DH``):
  * URDF ``link_i`` frame = DH frame i-1 rotated by q_i.
  * joint i origin: xyz = (a_{i-1}, 0, d_{i-1}), rpy = (alpha_{i-1}, 0, 0), axis z.
  * DH link i's COM and inertia enter URDF link i through Tz(d_i) Tx(a_i) Rx(alpha_i).

Only two published inertia tensors are changed, both minimally and both invisible to the motion
we model (``test/test_robot.py`` proves it):
  * link 1: (Ixx, Iyy, Izz) = (0, 0.35, 0) breaks the triangle inequality. Link 1 only ever
    rotates about joint 1's axis, which is its DH y axis, so only Iyy is ever excited: Ixx and
    Izz are set to Iyy / 2 (the smallest symmetric values that make the tensor valid).
  * link 3: (0.066, 0.086, 0.0125) breaks it too (0.066 + 0.0125 < 0.086). With q1 = q4 = 0
    (the planar experiment) link 3 rotates about its DH y axis only, so Izz is raised to
    Iyy - Ixx = 0.020 (a change of 0.0075 kg m^2 about the forearm axis).
"""

from dataclasses import dataclass
import math

import numpy as np

JOINT_NAMES = tuple(f'joint_{i}' for i in range(1, 7))
LINK_NAMES = ('base_link',) + tuple(f'link_{i}' for i in range(1, 7))
FLANGE_FRAME = 'flange'
TOOL_FRAME = 'tool'

# [C94] standard DH, SI: d [m], a [m], alpha [rad]
DH_D = np.array([0.67183, 0.0, 0.15005, 0.4318, 0.0, 0.0])
DH_A = np.array([0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0])
DH_ALPHA = np.radians([90.0, 0.0, -90.0, 90.0, -90.0, 0.0])

# Flange: the real arm's flange lies d6 = 0.05625 m beyond the wrist centre along z6.
FLANGE_OFFSET = 0.05625  # [m]

LINK_MASS = np.array([0.0, 17.4, 4.8, 0.82, 0.34, 0.09])  # [kg]
LINK_COM = np.array([  # [m], in DH frame i
    [0.0, 0.0, 0.0],
    [-0.3638, 0.006, 0.2275],
    [-0.0203, -0.0141, 0.070],
    [0.0, 0.019, 0.0],
    [0.0, 0.0, 0.0],
    [0.0, 0.0, 0.032],
])
# Diagonal inertia about the COM in DH frame i [kg m^2], as published.
LINK_INERTIA_PUBLISHED = np.array([
    [0.0, 0.35, 0.0],
    [0.13, 0.524, 0.539],
    [0.066, 0.086, 0.0125],
    [1.8e-3, 1.3e-3, 1.8e-3],
    [0.3e-3, 0.4e-3, 0.3e-3],
    [0.15e-3, 0.15e-3, 0.04e-3],
])
# The tensors written to the URDF (see the module docstring for the two changes).
LINK_INERTIA = LINK_INERTIA_PUBLISHED.copy()
LINK_INERTIA[0] = [0.175, 0.35, 0.175]
LINK_INERTIA[2] = [0.066, 0.086, 0.020]

Q_MIN = np.radians([-160.0, -45.0, -225.0, -110.0, -100.0, -266.0])  # [rad]
Q_MAX = np.radians([160.0, 225.0, 45.0, 170.0, 100.0, 266.0])  # [rad]
TAU_MAX = np.array([97.6, 186.4, 89.4, 24.2, 20.1, 21.3])  # [N m], peak, [AKB86]
QDOT_MAX = np.array([1.92, 1.51, 2.40, 5.34, 5.09, 5.74])  # [rad/s], Corke

# Drives, [C94], at the motor.
MOTOR_INERTIA = np.array([200e-6, 200e-6, 200e-6, 33e-6, 33e-6, 33e-6])  # Jm [kg m^2]
GEAR_RATIO = np.array([-62.6111, 107.815, -53.7063, 76.0364, 71.923, 76.686])  # G
MOTOR_VISCOUS = np.array([1.48e-3, 0.817e-3, 1.38e-3, 71.2e-6, 82.6e-6, 36.7e-6])  # [N m s/rad]
MOTOR_COULOMB_POS = np.array([0.395, 0.126, 0.132, 11.2e-3, 9.26e-3, 3.96e-3])  # Tc+ [N m]
MOTOR_COULOMB_NEG = np.array([-0.435, -0.071, -0.105, -16.9e-3, -14.5e-3, -10.5e-3])  # Tc-

# Joint-side equivalents, computed (not the rounded table).
ROTOR_INERTIA = MOTOR_INERTIA * GEAR_RATIO**2  # Jm G^2 [kg m^2]
JOINT_VISCOUS = MOTOR_VISCOUS * GEAR_RATIO**2  # B G^2 [N m s/rad]
JOINT_COULOMB_POS = MOTOR_COULOMB_POS * np.abs(GEAR_RATIO)  # |G| Tc+ [N m]
JOINT_COULOMB_NEG = MOTOR_COULOMB_NEG * np.abs(GEAR_RATIO)  # |G| Tc- [N m]

# Named poses [rad] ([C94] / Robotics Toolbox).
QR = np.radians([0.0, 90.0, -90.0, 0.0, 0.0, 0.0])
QS = np.radians([0.0, 0.0, -90.0, 0.0, 0.0, 0.0])
QN = np.radians([0.0, 45.0, -180.0, 0.0, 45.0, 0.0])
# Start pose of the paper experiment (docs/paper-notes.md): tool horizontal, far from
# singularities.
Q_PAPER_START = np.radians([0.0, 60.0, -170.0, 0.0, 20.0, 0.0])

# The planar experiment moves joints 2, 3 and 5 (indices 1, 2, 4) and holds 1, 4 and 6.
PLANAR_ACTIVE = (1, 2, 4)
PLANAR_HELD = (0, 3, 5)


# Visual and collision shapes: cylinders from p0 to p1 [m] in URDF link i's frame (= the frame
# of joint i, DH frame i-1 rotated by q_i) with a radius [m]. The forearm (link 3's second
# cylinder) runs from joint 4's origin (a_3, 0, d_3) towards the wrist centre, which lies at
# (a_3, d_4, d_3) in that frame (joint 4's rpy is alpha_3 = -90 deg), and stops 0.06 m short
# of it, where link 5's cylinder covers the wrist. The controller's obstacle geometry
# (puma_osc.control.obstacles) is made of the same segments.
LINK_SHAPES = {
    1: (((0, 0, DH_D[0] - 0.05), (0, 0, DH_D[0] + 0.05), 0.10),),
    2: (((0, 0, 0), (0, 0, -0.2), 0.09), ((0, 0, 0), (DH_A[1], 0, 0), 0.07)),
    3: (((0, 0, 0), (0, 0, DH_D[2]), 0.06),
        ((DH_A[2], 0, DH_D[2]), (DH_A[2], DH_D[3] - 0.06, DH_D[2]), 0.05)),
    4: (((0, 0, -0.06), (0, 0, 0.0), 0.045),),
    5: (((0, 0, -0.03), (0, 0, 0.03), 0.04),),
    6: (((0, 0, 0), (0, 0, FLANGE_OFFSET), 0.03),),
}
BASE_SHAPE = ((0, 0, 0), (0, 0, DH_D[0] - 0.05), 0.12)
"""The pedestal: a cylinder in base_link from the floor to just below link 1's."""


@dataclass(frozen=True)
class UrdfOptions:
    """Options of the generated URDF."""

    name: str = 'puma560'
    tool_offset: tuple = (0.0, 0.0, 0.0)  # tool frame origin in the flange frame [m]


def dh_transform(d: float, a: float, alpha: float, theta: float) -> np.ndarray:
    """Standard DH link transform Rz(theta) Tz(d) Tx(a) Rx(alpha) as a 4x4 matrix."""
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    return np.array([
        [ct, -st * ca, st * sa, a * ct],
        [st, ct * ca, -ct * sa, a * st],
        [0.0, sa, ca, d],
        [0.0, 0.0, 0.0, 1.0],
    ])


def inertial_origin_in_urdf_link(i: int) -> np.ndarray:
    """COM of DH link i (0-based) expressed in URDF link i (the recipe's formula) [m]."""
    rx, ry, rz = LINK_COM[i]
    ca, sa = math.cos(DH_ALPHA[i]), math.sin(DH_ALPHA[i])
    return np.array([DH_A[i] + rx, ry * ca - rz * sa, DH_D[i] + ry * sa + rz * ca])


def _f(v: float) -> str:
    return repr(float(v))


def _xyz(v) -> str:
    return ' '.join(_f(c) for c in v)


def _inertial(mass: float, xyz, rpy, diag) -> str:
    ixx, iyy, izz = diag
    return (
        '    <inertial>\n'
        f'      <origin xyz="{_xyz(xyz)}" rpy="{_xyz(rpy)}"/>\n'
        f'      <mass value="{_f(mass)}"/>\n'
        f'      <inertia ixx="{_f(ixx)}" ixy="0.0" ixz="0.0" iyy="{_f(iyy)}" iyz="0.0"'
        f' izz="{_f(izz)}"/>\n'
        '    </inertial>\n'
    )


def _zero_inertial() -> str:
    # A frame-only link needs an explicit zero inertial: PyBullet makes 1 kg of a missing one.
    return _inertial(0.0, (0, 0, 0), (0, 0, 0), (0.0, 0.0, 0.0))


def _cylinder(length: float, radius: float, xyz, rpy, rgba: str, name: str) -> str:
    geom = f'<cylinder length="{_f(length)}" radius="{_f(radius)}"/>'
    return (
        '    <visual>\n'
        f'      <origin xyz="{_xyz(xyz)}" rpy="{_xyz(rpy)}"/>\n'
        f'      <geometry>{geom}</geometry>\n'
        f'      <material name="{name}"><color rgba="{rgba}"/></material>\n'
        '    </visual>\n'
        '    <collision>\n'
        f'      <origin xyz="{_xyz(xyz)}" rpy="{_xyz(rpy)}"/>\n'
        f'      <geometry>{geom}</geometry>\n'
        '    </collision>\n'
    )


def _segment(p0, p1, radius: float, rgba: str, name: str) -> str:
    """A cylinder from p0 to p1 (in the link frame), for the simple visual/collision shapes."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    d = p1 - p0
    length = float(np.linalg.norm(d))
    if length < 1e-9:
        return ''
    z = d / length
    # rpy that maps the cylinder's z axis onto z: pitch about y then yaw about z.
    pitch = math.atan2(math.hypot(z[0], z[1]), z[2])
    yaw = math.atan2(z[1], z[0])
    return _cylinder(length, radius, (p0 + p1) / 2, (0.0, pitch, yaw), rgba, name)


def urdf_text(options: UrdfOptions = UrdfOptions()) -> str:
    """Generate the PUMA 560 URDF from the [C94] tables (see the module docstring)."""
    grey, dark = '0.75 0.75 0.78 1', '0.25 0.25 0.3 1'
    out = [
        '<?xml version="1.0"?>\n',
        '<!-- Generated by puma_osc.core.robot.urdf_text() from the [C94] standard-DH '
        'parameters.\n',
        '     Do not edit by hand: run '
        '`python -m puma_osc.core.robot > puma_osc/urdf/puma560.urdf`.',
        ' -->\n',
        f'<robot name="{options.name}">\n',
        '  <link name="base_link">\n',
        _zero_inertial(),
        _segment(*BASE_SHAPE, dark, 'pedestal'),
        '  </link>\n',
    ]
    shapes = LINK_SHAPES
    for i in range(6):
        parent = LINK_NAMES[i]
        child = LINK_NAMES[i + 1]
        if i == 0:
            xyz, rpy = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        else:
            xyz, rpy = (DH_A[i - 1], 0.0, DH_D[i - 1]), (DH_ALPHA[i - 1], 0.0, 0.0)
        out.append(
            f'  <joint name="{JOINT_NAMES[i]}" type="revolute">\n'
            f'    <parent link="{parent}"/>\n'
            f'    <child link="{child}"/>\n'
            f'    <origin xyz="{_xyz(xyz)}" rpy="{_xyz(rpy)}"/>\n'
            '    <axis xyz="0 0 1"/>\n'
            f'    <limit lower="{_f(Q_MIN[i])}" upper="{_f(Q_MAX[i])}"'
            f' effort="{_f(TAU_MAX[i])}" velocity="{_f(QDOT_MAX[i])}"/>\n'
            '    <dynamics damping="0.0" friction="0.0"/>\n'
            '  </joint>\n'
        )
        out.append(f'  <link name="{child}">\n')
        out.append(_inertial(LINK_MASS[i], inertial_origin_in_urdf_link(i),
                             (DH_ALPHA[i], 0.0, 0.0), LINK_INERTIA[i]))
        color = grey if i in (1, 2) else dark
        for p0, p1, r in shapes[i + 1]:
            out.append(_segment(p0, p1, r, color, f'{child}_color'))
        out.append('  </link>\n')
    out.append(
        f'  <joint name="{FLANGE_FRAME}_joint" type="fixed">\n'
        '    <parent link="link_6"/>\n'
        f'    <child link="{FLANGE_FRAME}"/>\n'
        f'    <origin xyz="0.0 0.0 {_f(FLANGE_OFFSET)}" rpy="0.0 0.0 0.0"/>\n'
        '  </joint>\n'
        f'  <link name="{FLANGE_FRAME}">\n' + _zero_inertial() + '  </link>\n'
        f'  <joint name="{TOOL_FRAME}_joint" type="fixed">\n'
        f'    <parent link="{FLANGE_FRAME}"/>\n'
        f'    <child link="{TOOL_FRAME}"/>\n'
        f'    <origin xyz="{_xyz(options.tool_offset)}" rpy="0.0 0.0 0.0"/>\n'
        '  </joint>\n'
        f'  <link name="{TOOL_FRAME}">\n' + _zero_inertial() + '  </link>\n'
        '</robot>\n'
    )
    return ''.join(out)


def urdf_path() -> str:
    """Path of the URDF shipped inside the package."""
    from pathlib import Path
    return str(Path(__file__).resolve().parents[1] / 'urdf' / 'puma560.urdf')


if __name__ == '__main__':
    print(urdf_text(), end='')
