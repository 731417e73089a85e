# Bottle pumping (paper Sec. 4.1, appendix B.1): a bottle in a 10 x 10 cm region with a
# spring-loaded pump button (15 mm travel); success when the bottle is lifted at least
# 1 cm and the pump is depressed at least 1 cm, in the same state.
# Source: Wuji (scripted) and the human hand (MANO, kinematic); targets: Barrett, Allegro, Robotiq+Stick.
name: bottle_pump
description: lift a pump bottle and depress its pump
scene: bottle_pump.xml
bodies_dir: ../embodiments
control_period_s: 0.05
max_steps: 120
object:
  body: bottle
  region_center_m: [0.0, 0.0]
  region_size_m: [0.10, 0.10]
  bottle:
    pump_joint: pump
    travel_m: 0.015
    success_lift_m: 0.01
    success_pump_m: 0.01
cameras:
  names: [cam_right, cam_left]
  resolution: [128, 96]
  points: 256
bodies:
  robotiq_2f85: { base_xyz_m: [0.0, 0.0, 0.40], base_rpy_rad: [3.141592653589793, 0.0, 0.0] }
  robotiq_stick: { base_xyz_m: [0.0, 0.0, 0.50], base_rpy_rad: [3.141592653589793, 0.0, 0.0] }
  # Barrett: its zero configuration holds the fingers straight out, across its approach
  # axis; it starts in an open pre-grasp instead, each finger bent 1.2 rad toward the
  # approach axis (fingertips 7 cm apart), as the other hands' fingers lie along it; the
  # best of 0.8, 1.2 and 1.6 rad on the held-out cube episodes (docs/results/ladder.md).
  barrett: { base_xyz_m: [0.0, 0.0, 0.45], base_rpy_rad: [3.141592653589793, 0.0, 0.0], joints: { finger_1_proximal_joint: 1.2, finger_2_proximal_joint: 1.2, finger_3_proximal_joint: 1.2 } }
  # Allegro: an open pre-grasp too: the thumb turned into opposition (joint_12.0 1.2 rad, the
  # scripted Allegro's open posture) and bent 0.4 rad, the three fingers bent 0.4 rad at their
  # first flexion joints; the best of four starts tried on the held-out cube and keyboard
  # episodes (docs/results/ladder.md), the same on every task.
  allegro: { base_xyz_m: [0.0, 0.0, 0.45], base_rpy_rad: [3.141592653589793, 0.0, 0.0], joints: { joint_12.0: 1.2, joint_13.0: 0.4, joint_1.0: 0.4, joint_5.0: 0.4, joint_9.0: 0.4 } }
  wuji: { base_xyz_m: [0.0, 0.0, 0.45], base_rpy_rad: [3.141592653589793, 0.0, 0.0] }
  human: { base_xyz_m: [0.0, -0.15, 0.30], base_rpy_rad: [0.0, 0.0, 1.5707963267948966] }
scripted:
  human:
    # kinematic (appendix C.3): the MANO hand (fingers +x, palm +y, thumb +z in its frame)
    # turned thumb-down (R = Rx(pi)), fingers curled; the thumb tip presses the pump head,
    # then hand and bottle rise together (the grasp is not simulated)
    press_rpy_rad: [3.141592653589793, 0.0, 0.0]
    posture:
      index1_z: 1.2
      index2_z: 1.3
      index3_z: 0.8
      middle1_z: 1.2
      middle2_z: 1.3
      middle3_z: 0.8
      ring1_z: 1.2
      ring2_z: 1.3
      ring3_z: 0.8
      pinky1_z: 1.2
      pinky2_z: 1.3
      pinky3_z: 0.8
    press_joint: thumb3
    pump_head_geom: pump_head
    hover_m: 0.02
    approach_clearance_m: 0.15
    # 13 mm of the pump's 15 mm travel (success needs 10 mm)
    press_depth_m: 0.013
    lift_m: 0.03
    # approach (high), descend, press, lift, hold (seconds)
    phases_s: [1.2, 0.8, 0.6, 0.8, 0.4]
  wuji:
    # palm against the bottle, the fingers wrap it, lift 2 cm, then the thumb presses the
    # pump. The grasp holds while pumping (success), then slips when the pump bottoms out.
    # palm facing the bottle (hand +x to world +x), fingers horizontal along world -y,
    # the thumb on top (hand +y to world +z): R = Rx(pi/2)
    grasp_rpy_rad: [1.5707963267948966, 0.0, 0.0]
    # the palmar face of the palm box of wuji.urdf at its centre
    palm_point_hand_m: [0.0141, -0.00235, 0.0434]
    palm_height_m: 0.04
    bottle_radius_m: 0.03
    approach_gap_m: 0.04
    finger_tips: [right_finger3_tip_link, right_finger4_tip_link, right_finger5_tip_link]
    wrap_angle_rad: 2.2
    squeeze_m: 0.01
    thumb_tip: right_finger1_tip_link
    pump_top_m: 0.112
    thumb_hover_m: 0.015
    # the thumb tip's target 6 mm below the pump top: the thumb meets its joint limits first
    # and presses with its middle links; the pump goes down 13-15 mm (measured)
    thumb_press_m: 0.006
    lift_m: 0.02
    open_posture:
      right_finger1_joint1: 0.0475
    approach_height_m: 0.12
    # turn above, descend, contact, wrap, lift, thumb over the pump, press, hold (seconds)
    phases_s: [1.0, 0.6, 0.5, 0.6, 0.6, 0.6, 0.5, 0.4]
  allegro:
    # the Wuji script's plan on the Allegro (same hand frame: palm normal +x, fingers +z,
    # thumb side +y): palm against the bottle, index/middle/ring wrap it, lift, thumb presses
    grasp_rpy_rad: [1.5707963267948966, 0.0, 0.0]
    # on the palmar face of the palm box of allegro.urdf, 25 mm below the finger bases
    palm_point_hand_m: [0.0105, 0.0, -0.025]
    palm_height_m: 0.02
    bottle_radius_m: 0.03
    approach_gap_m: 0.04
    finger_tips: [link_3.0_tip, link_7.0_tip, link_11.0_tip]
    wrap_angle_rad: 2.2
    squeeze_m: 0.01
    thumb_tip: link_15.0_tip
    pump_top_m: 0.112
    thumb_hover_m: 0.015
    thumb_press_m: 0.006
    lift_m: 0.02
    open_posture:
      joint_12.0: 1.2
    approach_height_m: 0.12
    phases_s: [1.0, 0.6, 0.5, 0.6, 0.6, 0.6, 0.5, 0.4]
