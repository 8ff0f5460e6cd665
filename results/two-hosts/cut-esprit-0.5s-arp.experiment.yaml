description: Straight vertical move of 0.30 m at V_max, planar (joints 2, 3, 5)
coords: planar
controllers:
- sliding
- pd
goals:
- xyz:
  - 0.6709662599
  - -0.15005
  - 0.5790197058
  pitch: 1.5707963267948966
tolerance_m: 0.001
goal_timeout_s: 8.5
settle_s: 2.5
analysis_window_s: 3.5
sim:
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
servo_by_controller:
  pd:
    overspeed_monitor: false
