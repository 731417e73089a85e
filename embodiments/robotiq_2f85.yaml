# Robotiq 2F-85 parallel gripper: one actuated joint (finger_joint), the other
# five knuckle/finger joints are mimics of it. The paper's cube-picking source.
name: robotiq_2f85
kind: urdf
description: Robotiq 2F-85 adaptive parallel gripper (KITE-authored primitive model)
base: floating
urdf:
  path: models/robotiq_2f85/robotiq_2f85.urdf
contact:
  exclude: [base_link]
# MuJoCo (kite_core::sim; embodiments/README.md, "In MuJoCo"): position actuators on the
# independent joints, the floating base welded to a mocap target (the task scenes use
# elliptic friction cones, impratio 10);
# with these the 2F-85 lifts every cube of cube_pick (800/800 scripted episodes);
# the loop is near critically damped at the 2 ms step (2 sqrt(kp * armature) = 0.13).
sim:
  joint_kp: 2.0              # N m / rad
  joint_kv: 0.1              # N m s / rad
  joint_armature: 0.002      # kg m^2
  friction: [1.0, 0.01, 0.0001]
  density: 1000              # kg / m^3
  condim: 4
  base_timeconst_s: 0.01     # s
