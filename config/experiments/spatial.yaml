# A 6-DOF move: all six joints free, spatial coordinates x = (X, Y, Z, a, b, c) with
# R = Ry(a) Rx(b) Rz(c) (docs/interfaces.md, Frames and coordinates). From the paper's start
# pose (tool horizontal, task point at (0.671, -0.150, 0.879) m,
# x = (0.671, -0.150, 0.879, pi/2, 0, 0)) the task point goes
# 0.30 m diagonally, +0.212 m along Y and -0.212 m along Z (two position axes, so each axis
# keeps a large share of s), while the tool turns 30 deg about its own axis z:
# R_goal = Ry(90 deg) Rz(30 deg), x_goal = (0.671, 0.062, 0.667, pi/2, 0, pi/6). The goal is
# given as rpy of R = Rz(yaw) Ry(pitch) Rx(roll), the convention of `goal --rpy`: the same
# rotation is (90, 60, 90) deg there. The servo checks that the straight path (position
# straight, a, b, c linear) stays inside the joint limits and away from singularities, and
# would reject the goal otherwise: along this one cond(J) is at most 15.1, the start's.
description: Straight 0.30 m diagonal move (Y and Z) with the tool turned 30 deg, spatial, all joints
coords: spatial
controllers: [sliding, velocity_pd]
goals:
  - {xyz: [0.6709662647, 0.0620821320, 0.6668877113],
     rpy: [1.5707963267948966, 1.0471975511965976, 1.5707963267948966]}
tolerance_m: 0.001
goal_timeout_s: 8.0
settle_s: 2.5          # [s] sim time recorded after arrival
analysis_window_s: 3.0 # [s] metrics, CSV and figures cover the goal's first 3 s
sim:
  held_joints: []
  initial_pose_deg: [0.0, 60.0, -170.0, 0.0, 20.0, 0.0]
