# The paper's experiment (section 4): planar motion of joints 2, 3 and 5 (1, 4, 6 held), a
# straight line along the vertical axis x2 at V_max = 15 in/s, sliding control against PD
# (eq. 13). Start pose (docs/paper-notes.md): q = [0, 60, -170, 0, 20, 0] deg, tool horizontal,
# task point at (0.671, 0.879) m; the move goes 0.30 m straight down (s_2 > 0 at the start, as
# in the paper).
description: Straight vertical move of 0.30 m at V_max, planar (joints 2, 3, 5)
coords: planar
controllers: [sliding, pd]
goals:
  - {xyz: [0.6709662599, -0.15005, 0.5790197058], pitch: 1.5707963267948966}
tolerance_m: 0.001
goal_timeout_s: 8.0
settle_s: 2.5          # [s] sim time recorded after arrival
analysis_window_s: 3.0 # [s] metrics, CSV and figures cover the goal's first 3 s (lockstep:
                       # the same numbers on every run, whatever the recording's length)
sim:
  held_joints: [1, 4, 6]
  initial_pose_deg: [0.0, 60.0, -170.0, 0.0, 20.0, 0.0]
# The PD of eq. (13) has no speed limit: it is the paper's example of what goal positioning
# avoids, and flies the tool at 3.2 m/s (8 V_max). The over-speed monitor would hold it, so
# this baseline runs without; every other law and experiment keeps the monitor on.
servo_by_controller:
  pd: {overspeed_monitor: false}
