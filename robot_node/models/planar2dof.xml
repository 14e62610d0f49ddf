<!--
  Planar 2-DoF test robot for the paper's simulation example (Fig. 5), in the vertical x-z plane.
  Two uniform rods: length 0.5 m, mass 1.0 kg, COM at mid-length, I_yy = m*l^2/12 = 0.020833 kg*m^2.
  Viscous joint damping 0.5 N*m*s/rad (the robot's D of paper eq. 23), no friction, no joint limits.
  Gravity acts along -z and is compensated by the robot node, as on a real torque-controlled arm.
  Torque motors saturate at +-50 N*m. Site "tool" sits at the tip of link 2.
-->
<mujoco model="planar2dof">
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
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="motor1" joint="joint1" ctrlrange="-50 50"/>
    <motor name="motor2" joint="joint2" ctrlrange="-50 50"/>
  </actuator>
  <keyframe>
    <key name="home" qpos="0.6 -1.2"/>
  </keyframe>
</mujoco>
