"""Pinocchio models of the PUMA 560: the nominal robot and deliberately wrong estimates of it.

The nominal model is the URDF of ``puma_osc.core.robot`` with the rotor inertia ``Jm G^2`` as
``model.armature``. ``ModelOptions`` describes a model that differs from it on purpose: the
controller's estimate (mass and inertia scale, payload estimate, rotor inertia on or off) or the
simulated plant's truth (payload that the controller does not know about).
"""

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from puma_osc.core import robot
from puma_osc.core.errors import ConfigError


@dataclass(frozen=True)
class ModelOptions:
    """How a model differs from the nominal PUMA 560.

    Attributes:
        rotor_inertia: include Jm G^2 as armature [bool].
        mass_scale: factor on every link mass and rotational inertia [-] (1 = nominal).
        payload_mass: point mass at the tool frame origin [kg].
        payload_com: payload centre of mass in the tool frame [m].
        gravity: magnitude of gravity along -z of the base frame [m/s^2].
    """

    rotor_inertia: bool = True
    mass_scale: float = 1.0
    payload_mass: float = 0.0
    payload_com: tuple = (0.0, 0.0, 0.0)
    gravity: float = 9.81

    def __post_init__(self):
        if not (np.isfinite(self.mass_scale) and self.mass_scale > 0.0):
            raise ConfigError(f'mass_scale: expected a finite number > 0, got {self.mass_scale}')
        if not (np.isfinite(self.payload_mass) and self.payload_mass >= 0.0):
            raise ConfigError(
                f'payload_mass: expected a finite mass >= 0 [kg], got {self.payload_mass}')
        com = np.asarray(self.payload_com, dtype=float)
        if com.shape != (3,) or not np.all(np.isfinite(com)):
            raise ConfigError(
                f'payload_com: expected 3 finite numbers [m], got {self.payload_com}')
        if not (np.isfinite(self.gravity) and self.gravity >= 0.0):
            raise ConfigError(
                f'gravity: expected a finite number >= 0 [m/s^2], got {self.gravity}')


_BASE_MODEL = None


def _base_model() -> pin.Model:
    global _BASE_MODEL
    if _BASE_MODEL is None:
        _BASE_MODEL = pin.buildModelFromUrdf(robot.urdf_path())
    return _BASE_MODEL


def build_model(options: ModelOptions = ModelOptions()) -> pin.Model:
    """A Pinocchio model of the PUMA 560 as described by ``options`` (a fresh copy)."""
    model = _base_model().copy()
    model.gravity.linear = np.array([0.0, 0.0, -options.gravity])
    if options.mass_scale != 1.0:
        for j in range(1, model.njoints):
            inertia = model.inertias[j]
            model.inertias[j] = pin.Inertia(
                options.mass_scale * inertia.mass, inertia.lever.copy(),
                options.mass_scale * inertia.inertia.copy())
    if options.payload_mass > 0.0:
        frame = model.frames[model.getFrameId(robot.TOOL_FRAME)]
        payload = pin.Inertia(options.payload_mass, np.asarray(options.payload_com, float),
                              np.zeros((3, 3)))
        model.inertias[frame.parentJoint] += frame.placement.act(payload)
    model.armature = robot.ROTOR_INERTIA.copy() if options.rotor_inertia else np.zeros(model.nv)
    return model


def mass_matrix(model: pin.Model, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """Joint-space inertia M(q) [kg m^2], symmetric (crba fills only the upper triangle)."""
    upper = pin.crba(model, data, q)
    return np.triu(upper) + np.triu(upper, 1).T
