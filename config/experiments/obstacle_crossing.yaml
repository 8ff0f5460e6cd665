# The paper's move with a sphere of radius 5 cm crossing the path at 0.1 m/s: it starts 10 cm
# out of the plane of motion at the line's middle and moves along +Y, through the plane (t =
# 1 s) and out; bringup publishes its pose on /osc/obstacles at 50 Hz of sim time (each
# message stamped with its time, sent 0.1 s ahead; the sim and the servo apply it then).
description: Paper move with a 5 cm sphere crossing the path at 0.1 m/s (planar)
coords: planar
controllers: [sliding, velocity_pd]
goals:
  - {xyz: [0.6709662599, -0.15005, 0.5790197058], pitch: 1.5707963267948966}
tolerance_m: 0.001
goal_timeout_s: 15.0
settle_s: 1.0
analysis_window_s: 6.0
obstacle_rate_hz: 50.0
obstacles:
  - {id: 1, type: sphere, position: [0.6709662599, -0.25005, 0.7290197058], radius: 0.05,
     velocity: [0.0, 0.1, 0.0]}
sim:
  held_joints: [1, 4, 6]
  initial_pose_deg: [0.0, 60.0, -170.0, 0.0, 20.0, 0.0]
