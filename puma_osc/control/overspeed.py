"""The over-speed monitor: the arm's measured speeds against their limits (no ROS).

Independent of the law: it reads the joint state alone (q, qdot -> the tool's speed through the
servo's own kinematics), so a law that misbehaves for any reason (a delay it was not told of, a
model far off, a bug) cannot drive the arm faster than the limits. The servo holds (no torque:
the sim's watchdog and its command-age bound brake the arm) with the reason "over-speed" while

    |v_tool| > factor V_max   or   |qdot_i| > qdot_max_i for any joint i,

and resumes once both are below ``resume`` times their limits (hysteresis: the braked arm slows
through the band without flapping). V_max is the law's own limit (``v_max``), the joint limits
the robot's (``puma_osc.core.robot.QDOT_MAX``).

Symbols: v_tool, the task point's velocity [m/s]; V_max [m/s]; qdot [rad/s].
"""

from dataclasses import dataclass
import math

import numpy as np

from puma_osc.core.errors import ConfigError

RESUME_FRACTION = 0.5
"""[-] the monitor releases once every speed is below this fraction of its limit."""


@dataclass(frozen=True)
class SpeedLimits:
    """v_max [m/s] of the task point, factor [-] (> 1) on it, qdot_max (n,) [rad/s]."""

    v_max: float
    factor: float
    qdot_max: np.ndarray

    def __post_init__(self):
        if not self.factor > 1.0:
            raise ConfigError(f'overspeed_factor: expected a number > 1, got {self.factor!r}')
        if not (self.v_max > 0.0 and np.all(self.qdot_max > 0.0)):
            raise ConfigError('speed limits: expected v_max > 0 and every qdot_max > 0')


class OverspeedMonitor:
    """Latched over-speed detection with hysteresis (module docstring)."""

    def __init__(self, limits: SpeedLimits):
        self.limits = limits
        self.tripped = False

    def check(self, tool_speed: float, qdot) -> 'str | None':
        """The reason to hold at this joint state, or None. ``tool_speed`` [m/s],
        ``qdot`` (n,) [rad/s]."""
        lim = self.limits
        speed = np.abs(np.asarray(qdot, dtype=float))
        ratio = speed / lim.qdot_max
        j = int(np.argmax(ratio))
        v_ratio = tool_speed / lim.v_max
        if self.tripped:
            if v_ratio < RESUME_FRACTION * lim.factor and ratio[j] < RESUME_FRACTION:
                self.tripped = False
                return None
            return (f'over-speed: tool {tool_speed:.3f} m/s, joint {j + 1} '
                    f'{speed[j]:.2f} rad/s (holding until below '
                    f'{RESUME_FRACTION:g} of the limits)')
        if v_ratio > lim.factor or not math.isfinite(v_ratio):
            self.tripped = True
            return (f'over-speed: tool {tool_speed:.3f} m/s > {lim.factor:g} V_max '
                    f'({lim.factor * lim.v_max:.3f} m/s)')
        if ratio[j] > 1.0:
            self.tripped = True
            return (f'over-speed: joint {j + 1} at {speed[j]:.2f} '
                    f'rad/s > its limit {lim.qdot_max[j]:.2f} rad/s')
        return None
