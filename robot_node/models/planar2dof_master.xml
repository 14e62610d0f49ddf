<!--
  The master device for tele-operating the planar 2-DoF arm (planar2dof.xml): the same kinematics (two 0.5 m
  links in the vertical x-z plane, so a joint maps to a joint), but lighter: 0.6 kg rods (at 0.3 kg the hand's
  and the port's damping, both explicit at 1 kHz, made it oscillate), viscous joint damping 0.1 N*m*s/rad,
  motors saturating at +-20 N*m. Gravity is compensated by the operator station. The simulated human holds
  it at site "tool".
-->
<mujoco model="planar2dof_master">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81"/>
  <worldbody>
    <body name="link1">
      <joint name="joint1" type="hinge" axis="0 -1 0" damping="0.1"/>
      <inertial pos="0.25 0 0" mass="0.6" diaginertia="0.0001 0.0125 0.0125"/>
      <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.015" contype="0" conaffinity="0"/>
      <body name="link2" pos="0.5 0 0">
        <joint name="joint2" type="hinge" axis="0 -1 0" damping="0.1"/>
        <inertial pos="0.25 0 0" mass="0.6" diaginertia="0.0001 0.0125 0.0125"/>
        <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.015" contype="0" conaffinity="0"/>
        <site name="tool" pos="0.5 0 0" size="0.01"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="motor1" joint="joint1" ctrlrange="-20 20"/>
    <motor name="motor2" joint="joint2" ctrlrange="-20 20"/>
  </actuator>
  <keyframe>
    <key name="home" qpos="0.6 -1.2"/>
  </keyframe>
</mujoco>
