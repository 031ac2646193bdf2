<!-- A single linear axis: a 2 kg carriage on a slide joint, a PD position servo (test rig).
     Everything a rig needs and nothing more: named joint and actuator, default classes, a
     home keyframe. -->
<mujoco model="linear_axis">
  <compiler angle="radian" autolimits="true"/>
  <option integrator="implicitfast" timestep="0.001"/>
  <default>
    <default class="axis">
      <joint type="slide" damping="0" armature="0"/>
      <geom contype="0" conaffinity="0" type="box" rgba="0.6 0.6 0.7 1"/>
      <position kp="4500" kv="300" ctrllimited="false"/>
    </default>
  </default>
  <worldbody>
    <body name="rail" childclass="axis">
      <geom name="rail" size="0.3 0.01 0.01" pos="0.25 0 0"/>
      <body name="carriage">
        <joint name="axis.x" axis="1 0 0" range="0 0.5"/>
        <inertial pos="0 0 0" mass="2" diaginertia="0.01 0.01 0.01"/>
        <geom name="carriage" size="0.03 0.03 0.02" pos="0 0 0.03"/>
        <site name="axis.ee" pos="0 0 0.05"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="axis.x" joint="axis.x" class="axis"/>
  </actuator>
  <keyframe>
    <key name="home" qpos="0.1" ctrl="0.1"/>
  </keyframe>
</mujoco>
