"""The URDF and the Pinocchio model reproduce the published PUMA 560 parameters."""

import xml.etree.ElementTree as ET

import dh_reference as dh
import numpy as np
import pinocchio as pin
import pytest

from puma_osc.core import model as pm
from puma_osc.core import robot

pytestmark = pytest.mark.pure

RNG = np.random.default_rng(20261213)


def random_q(n=20, planar=False):
    q = RNG.uniform(robot.Q_MIN, robot.Q_MAX, size=(n, 6))
    if planar:
        q[:, 0] = 0.0
        q[:, 3] = 0.0
    return q


def test_committed_urdf_is_the_generated_one():
    """The URDF shipped in the package is exactly what robot.urdf_text() generates."""
    with open(robot.urdf_path()) as f:
        assert f.read() == robot.urdf_text()


def test_urdf_carries_published_limits_and_masses():
    """Joint limits, peak torques, speed limits and link masses in the URDF are the tables'."""
    root = ET.parse(robot.urdf_path()).getroot()
    joints = {j.get('name'): j for j in root.findall('joint')}
    for i, name in enumerate(robot.JOINT_NAMES):
        lim = joints[name].find('limit')
        assert float(lim.get('lower')) == pytest.approx(np.radians(
            [-160, -45, -225, -110, -100, -266][i]))
        assert float(lim.get('upper')) == pytest.approx(np.radians(
            [160, 225, 45, 170, 100, 266][i]))
        assert float(lim.get('effort')) == [97.6, 186.4, 89.4, 24.2, 20.1, 21.3][i]
        assert float(lim.get('velocity')) == [1.92, 1.51, 2.40, 5.34, 5.09, 5.74][i]
    links = {link.get('name'): link for link in root.findall('link')}
    for i in range(6):
        mass = float(links[f'link_{i + 1}'].find('inertial/mass').get('value'))
        assert mass == [0.0, 17.4, 4.8, 0.82, 0.34, 0.09][i]
    for frame in ('flange', 'tool'):
        assert frame in links


def test_rotor_inertia_is_computed_from_jm_and_g():
    """Jm G^2 rounds to the published joint-side rotor inertias."""
    np.testing.assert_allclose(robot.ROTOR_INERTIA, [0.784, 2.325, 0.577, 0.191, 0.171, 0.194],
                               atol=6e-4)
    np.testing.assert_allclose(robot.JOINT_VISCOUS, [5.80, 9.50, 3.98, 0.41, 0.43, 0.22],
                               atol=6e-3)
    np.testing.assert_allclose(robot.JOINT_COULOMB_POS, [24.7, 13.6, 7.1, 0.85, 0.67, 0.30],
                               atol=0.06)


def test_pinocchio_carries_rotor_inertia_by_default():
    """The default Pinocchio model has armature = Jm G^2; the option removes it."""
    np.testing.assert_array_equal(pm.build_model().armature, robot.ROTOR_INERTIA)
    np.testing.assert_array_equal(pm.build_model(pm.ModelOptions(rotor_inertia=False)).armature,
                                  np.zeros(6))


def test_mass_matrix_and_gravity_match_the_dh_tables():
    """Pinocchio's M(q) and g(q) from the URDF equal the DH-table model to 1e-12."""
    model = pm.build_model()
    data = model.createData()
    for q in random_q():
        M = pm.mass_matrix(model, data, q)
        # link 1's changed Ixx, Izz are never excited: compare with the published tensor.
        Mdh = dh.mass_matrix(q, inertia=np.vstack([robot.LINK_INERTIA_PUBLISHED[:2],
                                                   robot.LINK_INERTIA[2:3],
                                                   robot.LINK_INERTIA_PUBLISHED[3:]]))
        np.testing.assert_allclose(M, Mdh, atol=1e-12)
        np.testing.assert_allclose(pin.computeGeneralizedGravity(model, data, q),
                                   dh.gravity(q), atol=1e-11)


def test_tool_frame_matches_the_dh_chain():
    """The URDF's tool frame sits 0.05625 m along z6 of the DH chain, for any q."""
    model = pm.build_model()
    data = model.createData()
    fid = model.getFrameId(robot.TOOL_FRAME)
    for q in random_q():
        pin.framesForwardKinematics(model, data, q)
        np.testing.assert_allclose(data.oMf[fid].translation, dh.tool_point(q), atol=1e-13)
        np.testing.assert_allclose(data.oMf[fid].rotation, dh.frames(q)[6][:3, :3], atol=1e-13)


def test_inertia_changes_do_not_alter_the_planar_motion():
    """The two changed tensors give the same planar M as the published ones (q1 = q4 = 0)."""
    model = pm.build_model()
    data = model.createData()
    a = np.ix_(robot.PLANAR_ACTIVE, robot.PLANAR_ACTIVE)
    for q in random_q(planar=True):
        np.testing.assert_allclose(pm.mass_matrix(model, data, q)[a], dh.mass_matrix(q)[a],
                                   atol=1e-12)
    # and link 1's change is invisible everywhere: M with the published link-1 tensor
    for q in random_q():
        inertia = robot.LINK_INERTIA.copy()
        inertia[0] = robot.LINK_INERTIA_PUBLISHED[0]
        np.testing.assert_allclose(dh.mass_matrix(q, inertia), pm.mass_matrix(model, data, q),
                                   atol=1e-12)


def test_urdf_tensors_are_physically_valid():
    """Every inertia tensor in the URDF satisfies the triangle inequality."""
    for ixx, iyy, izz in robot.LINK_INERTIA:
        assert ixx + iyy >= izz and iyy + izz >= ixx and ixx + izz >= iyy


def test_pybullet_agrees_with_pinocchio():
    """PyBullet and Pinocchio give the same M(q) and g(q) for the URDF (rotor inertia off)."""
    import pybullet as p

    client = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(robot.urdf_path(), useFixedBase=True,
                          flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)
        p.setGravity(0, 0, -9.81, physicsClientId=client)
        model = pm.build_model(pm.ModelOptions(rotor_inertia=False))
        data = model.createData()
        for q in random_q():
            Mpb = np.array(p.calculateMassMatrix(body, q.tolist(), physicsClientId=client))
            gpb = np.array(p.calculateInverseDynamics(body, q.tolist(), [0.0] * 6, [0.0] * 6,
                                                      physicsClientId=client))
            np.testing.assert_allclose(Mpb, pm.mass_matrix(model, data, q), atol=1e-10)
            np.testing.assert_allclose(gpb, pin.computeGeneralizedGravity(model, data, q),
                                       atol=1e-9)
    finally:
        p.disconnect(client)


def test_payload_adds_its_weight_at_the_tool():
    """A 2 kg payload adds J_tool^T (0, 0, 2 g) to the gravity torques."""
    nominal = pm.build_model()
    loaded = pm.build_model(pm.ModelOptions(payload_mass=2.0))
    dn, dl = nominal.createData(), loaded.createData()
    fid = nominal.getFrameId(robot.TOOL_FRAME)
    for q in random_q(5):
        J = pin.computeFrameJacobian(nominal, dn, q, fid, pin.LOCAL_WORLD_ALIGNED)
        expected = pin.computeGeneralizedGravity(nominal, dn, q) + J[:3].T @ [0, 0, 2 * 9.81]
        np.testing.assert_allclose(pin.computeGeneralizedGravity(loaded, dl, q), expected,
                                   atol=1e-10)


def test_mass_scale_scales_link_inertia_not_rotors():
    """mass_scale multiplies the link part of M and g but leaves Jm G^2 alone."""
    q = robot.Q_PAPER_START
    m1, m2 = pm.build_model(), pm.build_model(pm.ModelOptions(mass_scale=1.2))
    d1, d2 = m1.createData(), m2.createData()
    A = np.diag(robot.ROTOR_INERTIA)
    np.testing.assert_allclose(pm.mass_matrix(m2, d2, q) - A,
                               1.2 * (pm.mass_matrix(m1, d1, q) - A), atol=1e-12)
    np.testing.assert_allclose(pin.computeGeneralizedGravity(m2, d2, q),
                               1.2 * pin.computeGeneralizedGravity(m1, d1, q), atol=1e-12)


@pytest.mark.parametrize('kwargs', [{'mass_scale': 0.0}, {'mass_scale': float('nan')},
                                    {'payload_mass': -1.0}, {'payload_com': (0, 0)}])
def test_model_options_reject_invalid_values(kwargs):
    """Invalid model options raise ConfigError with the expected range."""
    from puma_osc.core.errors import ConfigError
    with pytest.raises(ConfigError):
        pm.ModelOptions(**kwargs)
