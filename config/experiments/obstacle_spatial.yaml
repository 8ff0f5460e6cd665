# The paper's move in spatial coordinates, all six joints free, x = (X, Y, Z, a, b, c), with a
# sphere of radius 5 cm exactly on the line (2 cm above its middle: at the middle the forearm
# would end within rho_0 of it at the goal, and the servo refuses such a goal). The arm may
# leave the plane; the goal is the paper's (tool horizontal: rpy [0, pi/2, 0]).
description: Paper move, all joints free, a 5 cm sphere exactly on the line (spatial)
coords: spatial
controllers: [sliding, velocity_pd]
goals:
  - {xyz: [0.6709662599, -0.15005, 0.5790197058], rpy: [0.0, 1.5707963267948966, 0.0]}
tolerance_m: 0.001
goal_timeout_s: 15.0
settle_s: 1.0
analysis_window_s: 6.0
obstacles:
  - {id: 1, type: sphere, position: [0.6709662599, -0.15005, 0.7490197058], radius: 0.05}
sim:
  held_joints: []
  initial_pose_deg: [0.0, 60.0, -170.0, 0.0, 20.0, 0.0]
