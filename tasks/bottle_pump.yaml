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
  barrett: { base_xyz_m: [0.0, 0.0, 0.45], base_rpy_rad: [3.141592653589793, 0.0, 0.0] }
  allegro: { base_xyz_m: [0.0, 0.0, 0.45], base_rpy_rad: [3.141592653589793, 0.0, 0.0] }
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
