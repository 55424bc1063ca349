<!--
  Arm-claw reach-and-grip scene for hrl_mjx (paper section 5.1).

  A 4-joint arm (base yaw, shoulder, elbow and wrist pitch) with a two-finger parallel claw on a
  table, and a small free box. With shoulder + elbow + wrist = 0 the claw points straight down.

  Kept lean for MJX: primitive geoms only (capsule pads: 2 contacts each with the box, where box pads
  gave 4 and 30% fewer steps/s on CPU), and contype/conaffinity bits so that only the finger
  pads touch the object and the table, and the object touches the table:
    table  contype 0 conaffinity 1
    object contype 1 conaffinity 1
    pads   contype 1 conaffinity 0   (so pad-pad never collides)
    arm    contype 0 conaffinity 0   (arm links touch nothing)
-->
<mujoco model="arm_claw">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.005" iterations="5" ls_iterations="8" integrator="implicitfast" cone="pyramidal">
    <flag eulerdamp="disable"/>
  </option>

  <default>
    <geom contype="0" conaffinity="0" rgba="0.6 0.6 0.65 1"/>
    <joint damping="2" armature="0.05"/>
    <position kp="80" forcerange="-40 40"/>
    <default class="finger">
      <joint type="slide" damping="1" armature="0.01" range="0 0.04"/>
      <position kp="400" forcerange="-20 20" ctrlrange="0 0.04"/>
    </default>
    <default class="pad">
      <geom type="capsule" size="0.006 0.018"  contype="1" conaffinity="0" condim="3"
            friction="1.5 0.02 0.001" solref="0.01 1" rgba="0.2 0.2 0.25 1" mass="0.02"/>
    </default>
  </default>

  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.75 0.7 0.6" rgb2="0.65 0.6 0.5"
             width="300" height="300"/>
    <material name="table" texture="grid" texrepeat="8 8" reflectance="0.1"/>
  </asset>

  <worldbody>
    <light pos="0.3 -0.4 1.2" dir="0 0.3 -1" diffuse="0.8 0.8 0.8"/>
    <camera name="front" pos="1.05 -0.55 0.55" xyaxes="0.46 0.89 0 -0.35 0.18 0.92"/>
    <geom name="table" type="plane" size="1 1 0.05" material="table" contype="0" conaffinity="1"
          friction="1 0.005 0.0001"/>

    <body name="base" pos="0 0 0">
      <geom type="cylinder" size="0.05 0.04" pos="0 0 0.04" mass="1"/>
      <joint name="yaw" axis="0 0 1" range="-1.3 1.3"/>
      <geom type="capsule" fromto="0 0 0.04 0 0 0.15" size="0.03" mass="0.3"/>
      <body name="upper_arm" pos="0 0 0.15">
        <joint name="shoulder" axis="0 1 0" range="-1.9 0.9"/>
        <geom type="capsule" fromto="0 0 0 0.25 0 0" size="0.025" mass="0.3"/>
        <body name="forearm" pos="0.25 0 0">
          <joint name="elbow" axis="0 1 0" range="-0.3 2.9"/>
          <geom type="capsule" fromto="0 0 0 0.25 0 0" size="0.02" mass="0.2"/>
          <body name="hand" pos="0.25 0 0">
            <joint name="wrist" axis="0 1 0" range="-2.6 1.9"/>
            <geom type="capsule" fromto="0 0 0 0 0 -0.04" size="0.015" mass="0.05"/>
            <geom name="palm" type="box" pos="0 0 -0.05" size="0.015 0.06 0.01" mass="0.05"/>
            <site name="hand" pos="0 0 -0.098" size="0.006" rgba="1 0.3 0.3 1"/>
            <body name="finger1" pos="0 0 -0.06">
              <joint name="finger1" class="finger" axis="0 1 0"/>
              <geom name="pad1" class="pad" pos="0 0.011 -0.038"/>
              <site name="fingertip1" pos="0 0.005 -0.038" size="0.004" rgba="0.3 1 0.3 1"/>
            </body>
            <body name="finger2" pos="0 0 -0.06">
              <joint name="finger2" class="finger" axis="0 -1 0"/>
              <geom name="pad2" class="pad" pos="0 -0.011 -0.038"/>
              <site name="fingertip2" pos="0 -0.005 -0.038" size="0.004" rgba="0.3 1 0.3 1"/>
            </body>
          </body>
        </body>
      </body>
    </body>

    <body name="object" pos="0.35 0 0.02">
      <freejoint name="object"/>
      <geom name="object" type="box" size="0.02 0.02 0.02" mass="0.05" contype="1" conaffinity="1"
            condim="3" friction="1.5 0.02 0.001" solref="0.01 1" rgba="0.85 0.3 0.2 1"/>
      <site name="object" pos="0 0 0" size="0.005" rgba="0.2 0.2 1 1"/>
    </body>
  </worldbody>

  <actuator>
    <position name="yaw" joint="yaw" ctrlrange="-1.3 1.3"/>
    <position name="shoulder" joint="shoulder" ctrlrange="-1.9 0.9"/>
    <position name="elbow" joint="elbow" ctrlrange="-0.3 2.9"/>
    <position name="wrist" joint="wrist" ctrlrange="-2.6 1.9"/>
    <position name="finger1" joint="finger1" class="finger"/>
    <position name="finger2" joint="finger2" class="finger"/>
  </actuator>
</mujoco>
