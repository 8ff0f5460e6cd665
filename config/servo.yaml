# The servo level (the paper's 100 Hz level). Table 1 of the paper in SI units, with the
# paper's value and unit beside each one (1 in = 0.0254 m). Orientation-axis values are not in
# the paper. One principle (puma_osc/control/gains.py): the orientation block is the position
# block through the length scale L = V_max / omega_max = 0.381 m/rad, so each orientation gain
# is the position one divided by L (x 2.625), and eq. (23) takes orientation rates times L.
# The orientation values below are those of the Table 1 constants (puma_osc.control.gains);
# set one to -1 to derive it instead from the position value given here, v_max and omega_max
# (a live change of any of them then carries over); a value >= 0 is taken as given.
servo:
  ros__parameters:
    rate_hz: 100.0                 # [Hz] servo rate (paper: 100 Hz)
    controller: sliding            # sliding | sliding_sgn | pd | velocity_pd
    coords: planar                 # planar | spatial; must match the parameter node
    clock_mode: realtime           # realtime | lockstep (bringup sets it)
    realtime_trigger: joint_state  # joint_state (tick on the sample at each 10 ms) | timer
    parameter_rate_hz: 50.0        # [Hz] rate of the parameter level (lockstep schedule)
    dynamics_timeout_s: 0.06         # [s] hold when the dynamics are older (3 periods at 50 Hz)
    state_timeout_s: 0.05            # [s] hold when no joint state came for this long
    lockstep_dynamics_wait_s: 0.5  # [s] wall: longest wait for a tick's dynamics in lockstep
    cond_slow: 60.0                # [-] cond(J) above which the speed limits shrink
    cond_hold: 150.0               # [-] cond(J) at which the servo holds
    goal_path_samples: 12          # [-] points of a goal's straight path checked by IK
    lockstep_state_timeout_s: 2.0  # [s] wall: lockstep, say so when joint states stop
    lockstep_start_on_goal: false  # lockstep: answer no tick before the first goal (bringup: on)
    dynamics_source: /parameter    # command authority: the node whose /osc/dynamics count (fully
                                   #   qualified); another publisher on the topic = hold
    # --- Table 1 ---
    lam: 35.0                      # lambda [1/s]                      Table 1: 35.0
    v_max: 0.381                   # V_max [m/s]                       Table 1: 15.0 in/s
    omega_max: 1.0                 # [rad/s] orientation speed limit   (not in the paper)
    alpha_0_position: 2.54         # alpha_0 [m/s^2]                   Table 1: 100.0 in/s^2
    alpha_0_orientation: 6.666666666666667   # [rad/s^2]              (2.54 x 2.625)
    # alpha_1: Table 1 prints 2.0 /in (78.74 /m). Read as in docs/paper-notes.md (eq. 23 with the
    # norm of v(xdot)) that makes the boundary layer at cruise wider than V_max, so the arm
    # would start inside it, against the paper's own report. We use ten times less,
    # 0.2 /in = 7.874 /m; `bounds` derives the value the theory asks for from the model error.
    alpha_1_position: 7.874015748031496      # [1/m]                  Table 1: 2.0 /in (see above)
    alpha_1_orientation: 20.66670800008267   # [rad/m^2]             (7.874 x 2.625)
    beta_0: 1.2                    # beta_0, gain margin [-]           Table 1: 1.2
    g_0: 1.0                       # g_0, gain estimate [-]            Table 1: 1.0
    eta_position: 0.1              # eta [m/s^2]                       not in Table 1 (ours)
    eta_orientation: 0.26246719160104987     # [rad/s^2]              (0.1 x 2.625)
    omega_c: 20.0                  # omega_c [rad/s], -3 dB cutoff     Table 1: 20.0 rad/sec
                                   #   (unused while filter_on is none)
    zeta_c: 1.0                    # [-] the filter's damping ratio    not given (ours: critical)
    filter_on: none                # none | sigma | nu_dot: what the switch filter smooths (ours:
                                   #   none, the C^1 profile below removes the step at its source)
    switch_band: 0.5               # [-] C^1 blend of the speed profile around lambda|x~| = V_max
                                   #   (0: the paper's nu = min(1, V_max / (lambda |x~|)))
    k_L_position: 7.62             # k_L [m/s^2]                       Table 1: 300.0 in/s^2
    k_L_orientation: 20.0          # [rad/s^2]                         (7.62 x 2.625)
    alpha_L_position: 0.07366      # alpha_L [m/s]                     Table 1: 2.9 in/s
    alpha_L_orientation: 0.1933333333333333  # [rad/s]                (0.07366 x 2.625)
    # --- PD baselines ---
    kv: 35.0                       # k_v [1/s] of eqs. (13)-(14): lambda, equal bandwidth
    kp: 1225.0                     # k_p [1/s^2] of eq. (13): lambda k_v, so k_p / k_v = lambda
    # --- obstacle avoidance (puma_osc.control.obstacles; Khatib, IJRR 1986) ---
    obstacle_avoidance: true       # act on the obstacles of /osc/obstacles [bool]
    obstacle_eta: 0.0008           # eta of U = eta/2 (1/rho - 1/rho_0)^2 per unit mass [m^4/s^2]
    obstacle_rho_0: 0.05           # rho_0, influence distance [m]; goals nearer are refused
    obstacle_rho_stop: 0.02        # [m] where the approach-speed limit reaches 0
    obstacle_accel_max: 20.0       # [m/s^2] cap of the potential's acceleration (and in contact)
    obstacle_mass_max: 10.0        # [kg] cap of |F_p| / a (the elbow would weigh 30 kg)
    obstacle_scaling: inertia      # inertia (Lambda_p a n, Khatib) | unit (1 kg: F = -grad U)
    obstacle_points: tool,wrist,forearm,elbow,upper_arm   # capsules subject to the potential
    obstacle_approach_speed: 0.381 # [m/s] reference of v_lim = f(rho) max(c, this) (V_max)
    obstacle_scale_min: 0.4        # [-] floor of the approach-speed scale of V_max
    stall_speed: 0.005             # [m/s] a stall: slower than this ...
    stall_distance: 0.01           # [m] ... farther than this from the goal ...
    stall_time_s: 0.3              # [s] ... for this long, with an obstacle within rho_0
    stall_response: hold           # hold | escape (bounded tangential acceleration, once)
    escape_accel: 2.0              # [m/s^2] size of the escape acceleration
    escape_time_s: 3.0             # [s] longest escape, then hold
    obstacle_damping: 40.0         # [1/s] k_d of the approach damper k_d (1 - f(rho)) max(0, -n.v)
    # --- torque outputs (puma_osc.control.effort_command; docs/ros2-control.md) ---
    publish_joint_torques: true    # /joint_torques (JointState, stamped): the sim; lockstep needs it
    effort_command_topic: ''       # Float64MultiArray of a JointGroupEffortController; '' = off
    effort_command_joints: joint_1,joint_2,joint_3,joint_4,joint_5,joint_6  # controller order
    # integral of s (puma_osc.control.integral; docs/adaptation.md), sliding laws only
    integral_gain: 0.0             # k_I [1/s^2] of u_I = -k_I int s dt (0: off, as in the paper)
    integral_limit: 2.0            # [m/s^2] clamp of |u_I| (orientation: x omega_max / V_max)
    # the delay the law tolerates (puma_osc.control.delay; docs/servo-level.md, Delay)
    delay_guard: true              # keep the law within the delay it tolerates (off: as configured)
    delay_margin: 2.0              # [-] allowed delay at full bandwidth = tolerated / this
    delay_min_scale: 0.25          # [-] smallest bandwidth scale; a larger delay holds
    delay_window_s: 0.5            # [s] the measured delay: the largest age over this span
    # the over-speed monitor (puma_osc.control.overspeed)
    overspeed_monitor: true        # hold while the tool > overspeed_factor V_max or a joint > its limit
    overspeed_factor: 1.2          # [-] the tool's limit in units of v_max
