<!--
  KITE cube picking scene (paper Sec. 4.1, appendix B.1), authored by the KITE project.
  World frame: z up, the table top at z = 0, the object region centred on the origin.
  The cube's size, position and yaw are set per episode from cube_pick.yaml; the body
  under test is inserted by kite-core (sim::scene) from its embodiment YAML.
  Collision bits: table and objects contype 1; objects conaffinity 3 (table + bodies);
  body geoms contype 2 / conaffinity 1 (they touch table and objects, not each other).
  Geom groups: 0 table, 1 bodies, 2 objects.
-->
<mujoco model="cube_pick">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <worldbody>
    <light name="sun" pos="0 0 1.5" dir="0 0 -1" directional="true"/>
    <geom name="table" type="box" pos="0 0 -0.025" size="0.6 0.6 0.025" contype="1" conaffinity="1" group="0" rgba="0.55 0.45 0.35 1"/>
    <!-- two fixed depth cameras 0.7 m from the region centre, 30 deg elevation, left and right -->
    <camera name="cam_right" pos="0.45 -0.40 0.40" xyaxes="0.664364 0.747409 0 -0.391324 0.347843 0.851981" fovy="25"/>
    <camera name="cam_left" pos="-0.45 -0.40 0.40" xyaxes="0.664364 -0.747409 0 0.391324 0.347843 0.851981" fovy="25"/>
    <body name="cube" pos="0 0 0.02">
      <freejoint name="cube"/>
      <geom name="cube" type="box" size="0.02 0.02 0.02" density="500" friction="1 0.01 0.0001" condim="4" contype="1" conaffinity="3" group="2" rgba="0.8 0.2 0.2 1"/>
    </body>
  </worldbody>
</mujoco>
