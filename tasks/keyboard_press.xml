<!--
  KITE keyboard pressing scene (paper Sec. 4.1, appendix B.1), authored by the KITE project.
  World frame: z up, the table top at z = 0. A static keyboard (base plate + one row of
  eight keys, 19 mm pitch) whose position is set per episode from keyboard_press.yaml.
  Each key is a slide joint along z with range [-travel, 0] (travel 4 mm) and a preloaded
  spring (springref 1 mm above the upper stop, stiffness 60 N/m): it rests against its
  upper stop and returns when released. A key cap weighs under a gram, and MuJoCo scales
  constraint stiffness with the effective mass, so the keys carry 0.05 kg of armature and
  stiff limit and contact references (time constant 4 ms = 2 x the time step; the key geoms
  have priority so their solref applies to finger contacts): without that a fingertip sinks
  into a key instead of pushing it, and the spring preload pushes the key past its stop.
  Collision bits and geom groups as in cube_pick.xml.
-->
<mujoco model="keyboard_press">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <default>
    <default class="key">
      <joint type="slide" axis="0 0 1" range="-0.004 0" stiffness="60" springref="0.001" damping="2" armature="0.05" solreflimit="0.004 1"/>
      <geom type="box" size="0.0085 0.0085 0.004" density="300" friction="1 0.01 0.0001" condim="4" contype="1" conaffinity="3" group="2" priority="1" solref="0.004 1" rgba="0.9 0.9 0.9 1"/>
    </default>
  </default>
  <worldbody>
    <light name="sun" pos="0 0 1.5" dir="0 0 -1" directional="true"/>
    <geom name="table" type="box" pos="0 0 -0.025" size="0.6 0.6 0.025" contype="1" conaffinity="1" group="0" rgba="0.55 0.45 0.35 1"/>
    <camera name="cam_right" pos="0.45 -0.40 0.40" xyaxes="0.664364 0.747409 0 -0.391324 0.347843 0.851981" fovy="25"/>
    <camera name="cam_left" pos="-0.45 -0.40 0.40" xyaxes="0.664364 -0.747409 0 0.391324 0.347843 0.851981" fovy="25"/>
    <body name="keyboard" pos="0 0 0">
      <geom name="keyboard_base" type="box" pos="0 0 0.008" size="0.085 0.025 0.008" contype="1" conaffinity="3" group="2" rgba="0.2 0.2 0.22 1"/>
      <!-- key tops at z = 0.025 + 0.004 = 0.029; 5 mm above the base plate (travel 4 mm) -->
      <body name="key_0" pos="-0.0665 0 0.025" childclass="key"><joint name="key_0"/><geom name="key_0"/></body>
      <body name="key_1" pos="-0.0475 0 0.025" childclass="key"><joint name="key_1"/><geom name="key_1"/></body>
      <body name="key_2" pos="-0.0285 0 0.025" childclass="key"><joint name="key_2"/><geom name="key_2"/></body>
      <body name="key_3" pos="-0.0095 0 0.025" childclass="key"><joint name="key_3"/><geom name="key_3"/></body>
      <body name="key_4" pos="0.0095 0 0.025" childclass="key"><joint name="key_4"/><geom name="key_4"/></body>
      <body name="key_5" pos="0.0285 0 0.025" childclass="key"><joint name="key_5"/><geom name="key_5"/></body>
      <body name="key_6" pos="0.0475 0 0.025" childclass="key"><joint name="key_6"/><geom name="key_6"/></body>
      <body name="key_7" pos="0.0665 0 0.025" childclass="key"><joint name="key_7"/><geom name="key_7"/></body>
    </body>
  </worldbody>
</mujoco>
