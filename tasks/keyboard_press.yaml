# Keyboard pressing (paper Sec. 4.1, appendix B.1): a keyboard in a 10 x 10 cm region,
# keys with spring-loaded travel (4 mm), a fixed three-key target sequence; success when
# every target key has been depressed past 50% of its travel.
# Source: Wuji (scripted) and the human hand (MANO, kinematic); targets: Barrett, Allegro, Robotiq+Stick.
name: keyboard_press
description: press three keys of a keyboard in sequence
scene: keyboard_press.xml
bodies_dir: ../embodiments
control_period_s: 0.05
max_steps: 120
object:
  body: keyboard
  region_center_m: [0.0, 0.0]
  region_size_m: [0.10, 0.10]
  keyboard:
    keys: [key_0, key_1, key_2, key_3, key_4, key_5, key_6, key_7]
    targets: [key_2, key_5, key_3]
    travel_m: 0.004
    success_fraction: 0.5
cameras:
  names: [cam_right, cam_left]
  resolution: [128, 96]
  points: 256
bodies:
  robotiq_2f85: { base_xyz_m: [0.0, 0.0, 0.30], base_rpy_rad: [3.141592653589793, 0.0, 0.0] }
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
  human: { base_xyz_m: [0.0, -0.15, 0.25], base_rpy_rad: [0.0, 0.0, 1.5707963267948966] }
scripted:
  wuji:
    # fingers point down (initial base rotation); index (finger2) straight, the others curled
    # towards the palm so that the index fingertip is the lowest point of the hand
    posture:
      right_finger1_joint1: 0.6
      right_finger1_joint3: 1.0
      right_finger1_joint4: 1.0
      right_finger3_joint1: 1.3
      right_finger3_joint3: 1.4
      right_finger3_joint4: 1.0
      right_finger4_joint1: 1.3
      right_finger4_joint3: 1.4
      right_finger4_joint4: 1.0
      right_finger5_joint1: 1.3
      right_finger5_joint3: 1.4
      right_finger5_joint4: 1.0
    press_link: right_finger2_tip_link
    hover_m: 0.02
    # the fingertip sphere reaches 1.5 mm past the tip link frame (wuji.urdf), so the key
    # goes down about 3.3 mm (measured; contact compliance takes the rest): past 50% of its
    # 4 mm travel with margin, short of the bottom stop
    press_depth_m: 0.0022
    key_top_m: 0.029
    approach_s: 1.0
    move_s: 0.6
    press_s: 0.4
    hold_s: 0.2
    release_s: 0.3
  human:
    # kinematic (appendix C.3): the MANO hand (fingers +x, palm +y, thumb +z in its frame)
    # turned so that the fingers point down (R = Ry(pi/2)); index straight, the others curled
    press_rpy_rad: [0.0, 1.5707963267948966, 0.0]
    posture:
      middle1_z: 1.4
      middle2_z: 1.5
      middle3_z: 1.0
      ring1_z: 1.4
      ring2_z: 1.5
      ring3_z: 1.0
      pinky1_z: 1.4
      pinky2_z: 1.5
      pinky3_z: 1.0
    press_joint: index3
    hover_m: 0.02
    # the key follows the skin: 3 mm of its 4 mm travel
    press_depth_m: 0.003
    approach_s: 1.0
    move_s: 0.6
    press_s: 0.4
    hold_s: 0.2
    release_s: 0.3
