"""The laws of the servo level and their design rules, pure: sliding (eqs. 14-35), PD,
bounds (eqs. 24-26), obstacles, the servo rule, its schedules and configuration.

May import: the standard library, numpy, Pinocchio and puma_osc.core (test/test_purity.py,
test/test_layering.py).

    gains.py    SlidingGains, PDGains, VelocityPDGains, AxisLayout (Table 1 in SI)
    filters.py  second-order low-pass, exact zero-order-hold discretisation
    sliding.py  the sliding law of section 3: SlidingState, sliding_step -> SlidingOutput
    pd.py       the PD laws of eq. (13) and eqs. (14)-(16)
"""

from puma_osc.control.filters import LowPassDesign, LowPassState, design_lowpass, lowpass_step
from puma_osc.control.gains import (
    AxisLayout,
    PDGains,
    SlidingGains,
    VelocityPDGains,
    axis_layout,
)
from puma_osc.control.pd import PDOutput, VelocityPDOutput, pd_law, velocity_pd_law
from puma_osc.control.sliding import (
    SlidingOutput,
    SlidingState,
    desired_velocity,
    sliding_step,
)

__all__ = [
    'AxisLayout', 'LowPassDesign', 'LowPassState', 'PDGains', 'PDOutput', 'SlidingGains',
    'SlidingOutput', 'SlidingState', 'VelocityPDGains', 'VelocityPDOutput', 'axis_layout',
    'design_lowpass', 'desired_velocity', 'lowpass_step', 'pd_law', 'sliding_step',
    'velocity_pd_law',
]
