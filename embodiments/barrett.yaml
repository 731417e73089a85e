# Barrett BH8-280-like hand: three fingers, fingers 1 and 2 spread together,
# distal joints coupled to their proximal joints (TorqueSwitch, x0.344).
name: barrett
kind: urdf
description: Barrett BH8-280-like three-finger hand (KITE-authored primitive model)
base: floating
urdf:
  path: models/barrett/barrett.urdf
# MuJoCo (kite_core::sim; embodiments/README.md, "In MuJoCo"): position actuators on the
# independent joints, the floating base welded to a mocap target (the task scenes use
# elliptic friction cones, impratio 10);
# (a target body: no scripted grasps yet; these are the project defaults);
# the loop is near critically damped at the 2 ms step (2 sqrt(kp * armature) = 0.13).
sim:
  joint_kp: 2.0              # N m / rad
  joint_kv: 0.1              # N m s / rad
  joint_armature: 0.002      # kg m^2
  friction: [1.0, 0.01, 0.0001]
  density: 1000              # kg / m^3
  condim: 4
  base_timeconst_s: 0.01     # s
