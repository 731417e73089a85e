# Cube picking (paper Sec. 4.1, appendix B.1): a cube of side 3.5-5.0 cm, yaw over the
# full range, placed in a 10 x 10 cm region; success when it is lifted at least 5 cm.
# Source: the Robotiq 2F-85 (scripted); targets: Barrett, Allegro, Wuji.
name: cube_pick
description: pick up a randomized cube
scene: cube_pick.xml
bodies_dir: ../embodiments
control_period_s: 0.05      # one decision step = 25 physics steps of 2 ms
max_steps: 120              # appendix B.1: up to 120 decision steps
object:
  body: cube
  region_center_m: [0.0, 0.0]
  region_size_m: [0.10, 0.10]
  cube:
    geom: cube
    side_m: [0.035, 0.050]
    yaw_rad: [-3.141592653589793, 3.141592653589793]
    success_lift_m: 0.05
cameras:
  names: [cam_right, cam_left]
  resolution: [128, 96]
  points: 256
# Initial configurations: every body above the region, approach axis pointing down
# (base rotation Rx(pi): the bodies' +z approach axes point to world -z).
bodies:
  robotiq_2f85: { base_xyz_m: [0.0, 0.0, 0.30], base_rpy_rad: [3.141592653589793, 0.0, 0.0], joints: { finger_joint: 0.0 } }
  robotiq_stick: { base_xyz_m: [0.0, 0.0, 0.40], base_rpy_rad: [3.141592653589793, 0.0, 0.0] }
  # Barrett: its zero configuration holds the fingers straight out, across its approach
  # axis; it starts in an open pre-grasp instead, each finger bent 1.2 rad toward the
  # approach axis (fingertips 7 cm apart), as the other hands' fingers lie along it; the
  # best of 0.8, 1.2 and 1.6 rad on the held-out cube episodes (docs/results/ladder.md).
  barrett: { base_xyz_m: [0.0, 0.0, 0.40], base_rpy_rad: [3.141592653589793, 0.0, 0.0], joints: { finger_1_proximal_joint: 1.2, finger_2_proximal_joint: 1.2, finger_3_proximal_joint: 1.2 } }
  # Allegro: an open pre-grasp too: the thumb turned into opposition (joint_12.0 1.2 rad, the
  # scripted Allegro's open posture) and bent 0.4 rad, the three fingers bent 0.4 rad at their
  # first flexion joints; the best of four starts tried on the held-out cube and keyboard
  # episodes (docs/results/ladder.md), the same on every task.
  allegro: { base_xyz_m: [0.0, 0.0, 0.40], base_rpy_rad: [3.141592653589793, 0.0, 0.0], joints: { joint_12.0: 1.2, joint_13.0: 0.4, joint_1.0: 0.4, joint_5.0: 0.4, joint_9.0: 0.4 } }
  wuji: { base_xyz_m: [0.0, 0.0, 0.40], base_rpy_rad: [3.141592653589793, 0.0, 0.0] }
scripted:
  robotiq_2f85:
    # at the grasp height the fingertips (0.166 m from the coupling face along the approach
    # axis, robotiq_2f85.urdf) clear the table by 4 mm; the pads (0.125-0.163 m) then span
    # 7-45 mm above the table, the side of every cube
    tip_clearance_m: 0.004
    tip_reach_m: 0.166
    pregrasp_height_m: 0.10
    lift_height_m: 0.12
    open_rad: 0.0
    close_rad: 0.8
    # phase durations (seconds): approach, descend, close, hold, lift, hold
    phases_s: [1.0, 0.8, 0.6, 0.3, 1.0, 0.5]
