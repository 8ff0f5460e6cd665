# The parameter-evaluation level (the paper's 50 Hz level): Lambda-hat, Pi-hat, p-hat.
parameter:
  ros__parameters:
    rate_hz: 50.0                  # [Hz] evaluation rate (paper: 50 Hz)
    clock_mode: realtime           # realtime | lockstep (bringup sets it)
    coords: planar                 # planar (X, Z, theta) | spatial (X, Y, Z, a, b, c)
    estimate_mass_scale: 1.0       # [-] factor on link masses and inertias of the estimate
    estimate_payload_mass: 0.0     # [kg] payload the estimate assumes at the tool
    estimate_rotor_inertia: true   # include Jm G^2 in the estimate
    cond_max: 10000.0              # [-] largest cond(J) for which the model is published
