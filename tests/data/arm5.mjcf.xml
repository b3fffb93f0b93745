<!-- A 5-joint arm written for the tests in MuJoCo MJCF: hinges on z, y, y, x (one body turned by
     euler, one by quat), a slide, inertials, geoms for collision, and a site as the tool. -->
<mujoco model="optarm_test_arm">
  <compiler angle="radian"/>
  <worldbody>
    <body name="base" pos="0 0 0.1">
      <geom type="cylinder" size="0.05 0.05"/>
      <body name="link1" pos="0 0 0.1">
        <joint name="j1" type="hinge" axis="0 0 1" range="-2.9 2.9" limited="true"/>
        <inertial pos="0 0 0.1" mass="2.0" diaginertia="0.02 0.02 0.005"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.2" size="0.04"/>
        <body name="link2" pos="0 0 0.2" euler="0 0.3 0">
          <joint name="j2" type="hinge" axis="0 1 0" range="-1.8 1.8" limited="true"/>
          <inertial pos="0.15 0 0" mass="1.5" diaginertia="0.004 0.02 0.02"/>
          <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.035"/>
          <body name="link3" pos="0.3 0 0">
            <joint name="j3" type="hinge" axis="0 1 0" range="-2.5 2.5" limited="true"/>
            <inertial pos="0.1 0 0" mass="1.0" diaginertia="0.002 0.01 0.01"/>
            <geom type="capsule" fromto="0 0 0 0.25 0 0" size="0.03"/>
            <body name="link4" pos="0.25 0 0" quat="0.9238795 0 0 0.3826834">
              <joint name="j4" type="hinge" axis="1 0 0" range="-3 3" limited="true"/>
              <inertial pos="0.03 0 0" mass="0.5" diaginertia="0.001 0.001 0.001"/>
              <geom type="box" size="0.03 0.03 0.03"/>
              <body name="slider" pos="0.05 0 0">
                <joint name="j5" type="slide" axis="1 0 0" range="0 0.1" limited="true"/>
                <inertial pos="0.02 0 0" mass="0.2" diaginertia="0.0001 0.0001 0.0001"/>
                <site name="tool" pos="0.08 0.01 0"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
