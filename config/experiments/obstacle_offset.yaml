# The paper's move (paper.yaml: 0.30 m straight down at V_max, planar, joints 2, 3, 5) with a
# sphere of radius 5 cm at the middle of the line, offset 2 cm away from the base (+X): the
# straight line passes 3 cm inside it. The arm goes around on the base's side (the only side
# on which its links, which trail behind the tool towards the base, can follow the tool).
# Obstacles: puma_osc.core.obstacle_set.markers_from_config; avoidance: the servo's obstacle_*
# parameters (config/servo.yaml). The analysis window covers the detour.
description: Paper move with a 5 cm sphere on the line, offset 2 cm (planar)
coords: planar
controllers: [sliding, velocity_pd]
goals:
  - {xyz: [0.6709662599, -0.15005, 0.5790197058], pitch: 1.5707963267948966}
tolerance_m: 0.001
goal_timeout_s: 15.0   # [s] of the servo's stamps (sim time in lockstep)
settle_s: 1.0          # [s] sim time recorded after arrival
analysis_window_s: 6.0 # [s] from the goal's first tick
obstacles:
  - {id: 1, type: sphere, position: [0.6909662599, -0.15005, 0.7290197058], radius: 0.05}
sim:
  held_joints: [1, 4, 6]
  initial_pose_deg: [0.0, 60.0, -170.0, 0.0, 20.0, 0.0]
