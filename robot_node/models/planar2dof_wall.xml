<!--
  The planar 2-DoF arm (planar2dof.xml, the same links, damping and motors) with a 20 mm tip sphere that
  collides, and a rigid wall: the vertical plane x = 0.90 m facing the arm (solref 0.005 s, critically
  damped). At "home" the tip is 55 mm from it. For the tele-operation contact experiments.
-->
<mujoco model="planar2dof_wall">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81"/>
  <worldbody>
    <body name="link0">
      <inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
      <geom type="cylinder" size="0.05 0.02" quat="0.7071068 0.7071068 0 0" contype="0" conaffinity="0"/>
      <body name="link1">
        <joint name="joint1" type="hinge" axis="0 -1 0" damping="0.5"/>
        <inertial pos="0.25 0 0" mass="1" diaginertia="0.0001 0.020833 0.020833"/>
        <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.02" contype="0" conaffinity="0"/>
        <body name="link2" pos="0.5 0 0">
          <joint name="joint2" type="hinge" axis="0 -1 0" damping="0.5"/>
          <inertial pos="0.25 0 0" mass="1" diaginertia="0.0001 0.020833 0.020833"/>
          <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.02" contype="0" conaffinity="0"/>
          <site name="tool" pos="0.5 0 0" size="0.01"/>
          <geom name="tip" type="sphere" pos="0.5 0 0" size="0.02" contype="1" conaffinity="1" mass="0"/>
        </body>
      </body>
    </body>
    <geom name="wall" type="box" size="0.05 0.3 0.6" pos="0.95 0 0" solref="0.005 1" contype="1"
          conaffinity="1" rgba="0.6 0.6 0.65 1"/>
  </worldbody>
  <actuator>
    <motor name="motor1" joint="joint1" ctrlrange="-50 50"/>
    <motor name="motor2" joint="joint2" ctrlrange="-50 50"/>
  </actuator>
  <keyframe>
    <key name="home" qpos="0.6 -1.2"/>
  </keyframe>
</mujoco>
