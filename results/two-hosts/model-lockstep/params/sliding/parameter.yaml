parameter:
  ros__parameters:
    rate_hz: 50.0
    clock_mode: lockstep
    coords: planar
    estimate_mass_scale: 1.0
    estimate_payload_mass: 0.0
    estimate_rotor_inertia: true
    cond_max: 10000.0
    adaptation: false
    estimator_torque_std: 0.5
    estimator_torque_hold: step
    payload_mass: 0.0
    payload_com:
    - 0.0
    - 0.0
    - 0.0
    payload_inertia:
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
