<!--
  KITE bottle pumping scene (paper Sec. 4.1, appendix B.1), authored by the KITE project.
  World frame: z up, the table top at z = 0. A free bottle (radius 30 mm, 120 mm tall, with
  a neck) whose pump head is a slide joint along z with range [-0.015, 0] m and a preloaded
  spring (springref 2 mm above the upper stop, stiffness 80 N/m); like the keys of
  keyboard_press.xml it carries armature and stiff limit/contact references so that it is
  pushed rather than penetrated. The bottle position is set per episode from bottle_pump.yaml. Collision bits and geom groups as in cube_pick.xml.
-->
<mujoco model="bottle_pump">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <worldbody>
    <light name="sun" pos="0 0 1.5" dir="0 0 -1" directional="true"/>
    <geom name="table" type="box" pos="0 0 -0.025" size="0.6 0.6 0.025" contype="1" conaffinity="1" group="0" rgba="0.55 0.45 0.35 1"/>
    <camera name="cam_right" pos="0.45 -0.40 0.45" xyaxes="0.664364 0.747409 0 -0.391324 0.347843 0.851981" fovy="30"/>
    <camera name="cam_left" pos="-0.45 -0.40 0.45" xyaxes="0.664364 -0.747409 0 0.391324 0.347843 0.851981" fovy="30"/>
    <body name="bottle" pos="0 0 0.06">
      <freejoint name="bottle"/>
      <geom name="bottle_body" type="cylinder" size="0.03 0.06" density="300" friction="1 0.01 0.0001" condim="4" contype="1" conaffinity="3" group="2" rgba="0.3 0.6 0.9 1"/>
      <geom name="bottle_neck" type="cylinder" pos="0 0 0.07" size="0.012 0.01" density="300" contype="1" conaffinity="3" group="2" rgba="0.9 0.9 0.9 1"/>
      <body name="pump" pos="0 0 0.095">
        <joint name="pump" type="slide" axis="0 0 1" range="-0.015 0" stiffness="80" springref="0.002" damping="3" armature="0.05" solreflimit="0.004 1"/>
        <geom name="pump_stem" type="cylinder" pos="0 0 -0.005" size="0.005 0.012" density="300" contype="1" conaffinity="3" group="2" rgba="0.95 0.95 0.95 1"/>
        <geom name="pump_head" type="box" pos="0 0 0.011" size="0.015 0.012 0.006" density="300" friction="1 0.01 0.0001" condim="4" contype="1" conaffinity="3" group="2" priority="1" solref="0.004 1" rgba="0.95 0.95 0.95 1"/>
      </body>
    </body>
  </worldbody>
</mujoco>
