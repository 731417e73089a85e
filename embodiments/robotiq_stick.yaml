# Robotiq+Stick (paper Sec. 4.1): the 2F-85 closed on a rigid stick, driven in
# 6D pose only. finger_joint is locked at 0.696 rad, where the pad faces are
# 12 mm apart (`kite fk embodiments/robotiq_2f85.yaml --joint finger_joint=0.696`),
# the stick's diameter. The stick is a tool link fixed to base_link, its axis
# along the approach direction (+z), from z = 0.11 m (between the pads, which
# span z = 0.125..0.163 m) to a rounded tip 0.16 m further out.
name: robotiq_stick
kind: composite
description: Robotiq 2F-85 holding a rigid stick, controlled in 6D pose
base: floating
composite:
  body: robotiq_2f85.yaml
  lock:
    finger_joint: 0.696
  tools:
    - name: stick
      link: base_link
      origin: { xyz: [0.0, 0.0, 0.11], rpy: [0.0, 0.0, 0.0] }
      geometry:
        - shape: { cylinder: { radius: 0.006, length: 0.16 } }
          origin: { xyz: [0.0, 0.0, 0.08] }
        - shape: { sphere: { radius: 0.008 } }
          origin: { xyz: [0.0, 0.0, 0.16] }
contact:
  links: [stick]
# MuJoCo (kite_core::sim; embodiments/README.md, "In MuJoCo"): position actuators on the
# independent joints, the floating base welded to a mocap target (the task scenes use
# elliptic friction cones, impratio 10);
# the stick has no joints: only the contact values and the base weld apply;
# the loop is near critically damped at the 2 ms step (2 sqrt(kp * armature) = 0.13).
sim:
  joint_kp: 2.0              # N m / rad
  joint_kv: 0.1              # N m s / rad
  joint_armature: 0.002      # kg m^2
  friction: [1.0, 0.01, 0.0001]
  density: 1000              # kg / m^3
  condim: 4
  base_timeconst_s: 0.01     # s
