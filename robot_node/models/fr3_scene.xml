<!--
  The FR3 (fr3.xml) and a table for the circle experiment of Jakob et al. (Sec. V): the table top is the
  plane z = 0.20 m; a 10 mm stylus tip touching it has its centre (site "tool") at z = 0.21 m.
  Friction of tip and table: 0.3 (plastic on a wooden board; MuJoCo takes the larger of the two).
  Keyframe "circle_start": the tool touching the table at the circle's start (0.60, 0, 0.21) m with the
  home orientation (stylus pointing down), found by damped least-squares IK on Pinocchio from "home"
  with the home posture in the null space; tests/test_fr3.py checks it.
-->
<mujoco model="fr3 scene">
  <include file="fr3.xml"/>
  <worldbody>
    <geom name="table" type="box" size="0.4 0.5 0.02" pos="0.5 0 0.18" friction="0.3 0.005 0.0001"
          contype="1" conaffinity="1" rgba="0.55 0.4 0.25 1"/>
  </worldbody>
  <keyframe>
    <key name="circle_start" qpos="0 0.29470954686707 0 -2.00553577692941 0 2.30024532379648 -0.785398163397451"/>
  </keyframe>
</mujoco>
