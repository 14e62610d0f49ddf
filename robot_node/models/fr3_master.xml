<!--
  The FR3 twin as a master device (fr3.xml with the same kinematics, inertials, limits, damping and armature)
  whose controller compensates its joints' dry friction locally, as a haptic master does: no frictionloss.
  Dragged by a passive channel, a master can only take the energy the slave sends; the FR3's friction
  (1.137 N*m on joints 1-4) would hold it up to 0.1 rad away from a slave it follows. Generated from fr3.xml;
  keep the two in step.
-->
<mujoco model="fr3_master">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast"/>
  <default>
    <joint type="hinge" axis="0 0 1" damping="0.21"/>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="1" rgba="0.9 0.9 0.92 1"/>
    </default>
    <default class="contact">
      <geom contype="1" conaffinity="1" group="3" rgba="0.2 0.2 0.2 1"/>
    </default>
  </default>
  <worldbody>
        <body name="link0">
            <inertial pos="-0.0172 0.0004 0.0745" mass="2.3966" fullinertia="0.009 0.0115 0.0085 0 0.002 0"/>
            <geom class="visual" type="cylinder" size="0.06 0.07" pos="0 0 0.07"/>
            <geom class="visual" type="capsule" size="0.05" fromto="0 0 0 0 0 0.333"/>
            <body name="link1" pos="0 0 0.333" quat="1 0 0 0">
                <joint name="joint1" range="-2.7437 2.7437" armature="0.195"/>
                <inertial pos="0 -0.018125 -0.038604" mass="2.92747" fullinertia="0.023927 0.022482 0.00635 1.33e-05 -0.000114 -0.001995"/>
                <body name="link2" pos="0 0 0" quat="0.70710678118654752 -0.70710678118654752 0 0">
                    <joint name="joint2" range="-1.7837 1.7837" armature="0.195"/>
                    <inertial pos="0.003183 -0.074322 0.008815" mass="2.93554" fullinertia="0.041939 0.025145 0.061702 0.000203 0.004078 -0.004225"/>
                    <geom class="visual" type="capsule" size="0.05" fromto="0 0 0 0 -0.316 0"/>
                    <body name="link3" pos="0 -0.316 0" quat="0.70710678118654752 0.70710678118654752 0 0">
                        <joint name="joint3" range="-2.9007 2.9007" armature="0.195"/>
                        <inertial pos="0.040702 -0.00482 -0.028973" mass="2.2449" fullinertia="0.024101 0.019741 0.019044 0.002405 -0.002856 -0.002104"/>
                        <geom class="visual" type="capsule" size="0.05" fromto="0 0 0 0.0825 0 0"/>
                        <body name="link4" pos="0.0825 0 0" quat="0.70710678118654752 0.70710678118654752 0 0">
                            <joint name="joint4" range="-3.0421 -0.1518" armature="0.195"/>
                            <inertial pos="-0.04591 0.063049 -0.008519" mass="2.6156" fullinertia="0.03453 0.028882 0.041255 0.013226 0.010151 -0.000976"/>
                            <geom class="visual" type="capsule" size="0.05" fromto="0 0 0 -0.0825 0.384 0"/>
                            <body name="link5" pos="-0.0825 0.384 0" quat="0.70710678118654752 -0.70710678118654752 0 0">
                                <joint name="joint5" range="-2.8065 2.8065" armature="0.074"/>
                                <inertial pos="-0.001604 0.029254 -0.097297" mass="2.32712" fullinertia="0.05161 0.047877 0.016424 -0.005715 -0.003567 0.010674"/>
                                <body name="link6" pos="0 0 0" quat="0.70710678118654752 0.70710678118654752 0 0">
                                    <joint name="joint6" range="0.5445 4.5169" armature="0.074"/>
                                    <inertial pos="0.059713 -0.041029 -0.010169" mass="1.81704" fullinertia="0.005412 0.014058 0.016081 0.006193 0.001422 -0.001314"/>
                                    <geom class="visual" type="capsule" size="0.05" fromto="0 0 0 0.088 0 0"/>
                                    <body name="link7" pos="0.088 0 0" quat="0.70710678118654752 0.70710678118654752 0 0">
                                        <joint name="joint7" range="-3.0159 3.0159" armature="0.074"/>
                                        <inertial pos="0.004523 0.008626 -0.016163" mass="0.62714" fullinertia="0.000211 0.000177 5.99e-05 -2.43e-05 4.56e-05 8.74e-05"/>
                                        <geom class="visual" type="cylinder" size="0.045 0.0535" pos="0 0 0.0535"/>
                                        <site name="flange" pos="0 0 0.107" size="0.01"/>
                                        <geom class="visual" type="capsule" size="0.008" fromto="0 0 0.107 0 0 0.197"/>
                                        <geom name="tool_tip" class="contact" type="sphere" size="0.01" pos="0 0 0.207" friction="0.3 0.005 0.0001"/>
                                        <site name="tool" pos="0 0 0.207" size="0.005"/>
                                    </body>
                                </body>
                            </body>
                        </body>
                    </body>
                </body>
            </body>
        </body>
  </worldbody>
  <actuator>
    <motor name="motor1" joint="joint1" ctrlrange="-87 87"/>
    <motor name="motor2" joint="joint2" ctrlrange="-87 87"/>
    <motor name="motor3" joint="joint3" ctrlrange="-87 87"/>
    <motor name="motor4" joint="joint4" ctrlrange="-87 87"/>
    <motor name="motor5" joint="joint5" ctrlrange="-12 12"/>
    <motor name="motor6" joint="joint6" ctrlrange="-12 12"/>
    <motor name="motor7" joint="joint7" ctrlrange="-12 12"/>
  </actuator>
  <keyframe>
    <key name="home" qpos="0 0 0 -1.5707963267948966 0 1.5707963267948966 -0.7853981633974483"/>
  </keyframe>
</mujoco>
