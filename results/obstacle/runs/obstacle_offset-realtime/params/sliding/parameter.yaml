parameter:
  ros__parameters:
    rate_hz: 50.0
    clock_mode: realtime
    coords: planar
    estimate_mass_scale: 1.0
    estimate_payload_mass: 0.0
    estimate_rotor_inertia: true
    cond_max: 10000.0
