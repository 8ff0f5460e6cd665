# The pick-up experiment: the paper's move down (config/experiments/paper.yaml: start pose
# q = [0, 60, -170, 0, 20, 0] deg, task point (0.671, 0.879) m, tool horizontal), then at the
# bottom the sim attaches a 2 kg point mass at the tool frame's origin (the payload of
# config/scenarios/payload_2kg.yaml, attached live: the controllers are not told), the move back
# up to the start point and down again. Sliding control; the parameter level adapts when a
# scenario sets `adaptation: true` (python -m puma_osc.studies.payload run runs the variants).
description: The paper move down, a 2 kg payload attached at the bottom, up and down again
coords: planar
controllers: [sliding]
goals:
  - {xyz: [0.6709662599, -0.15005, 0.5790197058], pitch: 1.5707963267948966}
  - before: {sim: {payload_attached_com: [0.0, 0.0, 0.0], payload_attached_mass: 2.0}}
    xyz: [0.6709662599, -0.15005, 0.8790197058]
    pitch: 1.5707963267948966
  - {xyz: [0.6709662599, -0.15005, 0.5790197058], pitch: 1.5707963267948966}
tolerance_m: 0.001
goal_timeout_s: 8.0
settle_s: 2.5          # [s] sim time recorded after the last arrival
sim:
  held_joints: [1, 4, 6]
  initial_pose_deg: [0.0, 60.0, -170.0, 0.0, 20.0, 0.0]
