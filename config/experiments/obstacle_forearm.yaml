# The paper's move with the same sphere (radius 5 cm) near the path of the forearm's root, not
# the tool's: above the elbow, between the upper arm's plane (y = 0) and the forearm's
# (y = -0.150). Without avoidance the elbow passes 16.7 mm below it (< 0.5 rho_0); the tool's
# path stays 0.27 m away; the arm starts 29.5 mm from it, inside rho_0 (in the paper's move no
# sphere comes nearer the forearm's path than 0.5 rho_0 while the start and the goal stay
# outside rho_0: the forearm sweeps a thin wedge between its start and goal poses). In planar
# coordinates the arm is not redundant (3 joints, 3 coordinates): where the tool is, the elbow
# is, so the link points can keep the elbow clear only by stopping the arm before it (a local
# minimum, reported) or by pushing the tool off its line, which the goal-positioned law resists.
description: Paper move with a 5 cm sphere near the forearm's root (elbow), not the tool (planar)
coords: planar
controllers: [sliding, velocity_pd]
goals:
  - {xyz: [0.6709662599, -0.15005, 0.5790197058], pitch: 1.5707963267948966}
tolerance_m: 0.001
goal_timeout_s: 6.0    # [s] of sim time in lockstep (a stall does not end)
settle_s: 1.0
analysis_window_s: 6.0
obstacles:
  - {id: 1, type: sphere, position: [0.36, -0.10, 1.10], radius: 0.05}
sim:
  held_joints: [1, 4, 6]
  initial_pose_deg: [0.0, 60.0, -170.0, 0.0, 20.0, 0.0]
