# Parameters of the `sim` node (sim_bridge.sim_node), every one with its default.
# `ros2 run puma_osc sim --ros-args --params-file config/sim.yaml`
sim:
  ros__parameters:
    clock_mode: realtime          # 'realtime' (wall-clock paced) or 'lockstep' (publishes /clock)
    gui: false                    # PyBullet GUI instead of headless DIRECT [bool]
    physics_rate_hz: 1000.0       # physics rate 1/dt [Hz]
    publish_rate_hz: 1000.0       # realtime: /joint_states rate [Hz] (divides physics_rate_hz)
    control_period_s: 0.01        # lockstep: t_k = k * control_period_s [s] (whole physics steps)
    lockstep_republish_s: 0.1     # lockstep: re-publish the waiting tick every .. wall [s]
    lockstep_timeout_s: 1.0       # lockstep: advance with the held command after .. wall [s]
    command_timeout_s: 0.05         # watchdog: brakes on after .. without a valid command [s]
                                  #   (wall time in realtime, sim time in lockstep)
    command_max_age_s: 0.05       # brakes on when the command in force answers a state older
                                  #   than this; older commands are refused [s]
    inject_state_delay_s: 0.0     # lockstep: publish the joint state of this long before [s]
    inject_command_delay_s: 0.0   # lockstep: apply each command this long after its tick [s]
    rotor_inertia: true           # reflected rotor inertia A = Jm G^2 [C94] in the plant [bool]
    friction: false               # [C94] viscous B G^2 + asymmetric Coulomb |G| Tc+- [bool]
    friction_velocity_scale: 0.01 # v_s of the smoothed Coulomb term Tc tanh(qdot / v_s) [rad/s]
    payload_mass: 0.0             # point mass at the tool, unknown to the controllers [kg]
    payload_com: [0.0, 0.0, 0.0]  # payload centre of mass in the tool frame [m]
    held_joints: []               # braked at all times, 1-based joint numbers (planar: [1, 4, 6])
    initial_pose_deg: [0.0, 60.0, -170.0, 0.0, 20.0, 0.0]  # q_0 = Q_PAPER_START, DEGREES [deg]
    brake_time_constant_s: 0.02     # T_b: decay time of a braked joint's position drift [s]
    max_catch_up_s: 0.02          # realtime: later than this, drop the lag (overrun) [s]
    stats_rate_hz: 10.0           # /sim/stats: overruns, lag, watchdog trips (wall) [Hz]
    report_period_s: 5.0          # status line (RTF, overruns, counters) every .. wall [s]
    reject_log_period_s: 1.0      # at most one log line per rejection reason per .. [s]
    start_subscribers: 0          # start gate: first publish once /joint_states has .. matched
                                  #   subscriptions (bringup: its recorder and nodes) [-]; 0 = off
    commander: /servo             # command authority: the node whose /joint_torques count (fully
                                  #   qualified); another publisher on the topic = brakes on
    effort_command_topic: ''      # Float64MultiArray torque commands (ros2_control convention,
                                  #   e.g. /effort_controller/commands), data in joints order; '' = off
    joints: [joint_1, joint_2, joint_3, joint_4, joint_5, joint_6]  # order of effort_command_topic data
    payload_attached_mass: 0.0    # LIVE: payload attached during the run [kg]; > 0 attaches, 0 releases
    payload_attached_com: [0.0, 0.0, 0.0]  # LIVE: its centre of mass, tool frame, |com| <= 1 m [m]
    position_noise_std: 0.0       # white noise on the published q [rad]; 0 = none
    velocity_noise_std: 0.0       # white noise on the published qdot [rad/s]; 0 = none
    effort_noise_std: 0.0         # white noise on the published effort [N m]; 0 = none
    noise_seed: 0                 # seed of the noise generator [-]
