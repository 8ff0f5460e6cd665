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
    # Adaptation (docs/adaptation.md): off by default, so the paper's experiment runs with the
    # paper's fixed model; on, the level learns the model from every joint state.
    adaptation: false              # learn the model online and evaluate the estimate
    estimator_torque_std: 0.5      # [N m] sigma: std of the measured torque the estimator assumes
    estimator_torque_hold: step    # step: the effort is the torque held over the last step
    # A declared payload (live: `ros2 param set /parameter payload_mass 2.0`); all zero: none.
    payload_mass: 0.0              # [kg]
    payload_com: [0.0, 0.0, 0.0]   # [m] centre of mass in the tool frame
    payload_inertia: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # [kg m^2] Ixx Ixy Ixz Iyy Iyz Izz about it
