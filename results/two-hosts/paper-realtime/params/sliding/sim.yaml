sim:
  ros__parameters:
    clock_mode: realtime
    gui: false
    physics_rate_hz: 1000.0
    publish_rate_hz: 1000.0
    control_period_s: 0.01
    lockstep_republish_s: 0.1
    lockstep_timeout_s: 1.0
    command_timeout_s: 0.05
    command_max_age_s: 0.05
    inject_state_delay_s: 0.0
    inject_command_delay_s: 0.0
    rotor_inertia: true
    friction: false
    friction_velocity_scale: 0.01
    payload_mass: 0.0
    payload_com:
    - 0.0
    - 0.0
    - 0.0
    held_joints:
    - 1
    - 4
    - 6
    initial_pose_deg:
    - 0.0
    - 60.0
    - -170.0
    - 0.0
    - 20.0
    - 0.0
    brake_time_constant_s: 0.02
    max_catch_up_s: 0.02
    stats_rate_hz: 10.0
    report_period_s: 5.0
    reject_log_period_s: 1.0
    start_subscribers: 4
    commander: /servo
    effort_command_topic: ''
    joints:
    - joint_1
    - joint_2
    - joint_3
    - joint_4
    - joint_5
    - joint_6
    payload_attached_mass: 0.0
    payload_attached_com:
    - 0.0
    - 0.0
    - 0.0
    position_noise_std: 0.0
    velocity_noise_std: 0.0
    effort_noise_std: 0.0
    noise_seed: 0
