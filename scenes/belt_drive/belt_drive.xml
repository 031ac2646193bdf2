<!-- Belt-driven machine of thesis ch. 2 (docs/readings.md §1.1): the mechanism only.
     Motor pulley and load pulley are hinges; the elastic belt is a fixed tendon
     (motor - load) with stiffness K_L; D_L is the load joint's damping; the servo of
     eq. 2.6 is a position actuator with kp = K_p*K_vg and kv = K_vg on the motor joint.
     Inertias (about the hinge axes) are J_M and J_L of models.belt.BeltDriveParams;
     tests/test_scenes.py checks every number here against that parameter set. -->
<mujoco model="belt_drive">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="belt_drive">
      <joint type="hinge" axis="0 0 1" limited="false" armature="0" frictionloss="0"/>
      <geom contype="0" conaffinity="0" density="0" group="2"/>
      <default class="pulley">
        <geom type="cylinder" size="0.04 0.01" rgba="0.55 0.57 0.6 1"/>
      </default>
      <default class="marker">
        <geom type="box" size="0.035 0.004 0.0105" rgba="0.85 0.35 0.1 1"/>
      </default>
      <default class="belt_strand">
        <geom type="box" size="0.15 0.002 0.008" rgba="0.1 0.1 0.1 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="frame" childclass="belt_drive">
      <geom class="belt_strand" pos="0.15 0.041 0"/>
      <geom class="belt_strand" pos="0.15 -0.041 0"/>
      <body name="motor_pulley">
        <!-- J_M = 1.0e-5 kg m^2 about z (docs/readings.md default) -->
        <inertial pos="0 0 0" mass="0.02" diaginertia="6e-6 6e-6 1.0e-5"/>
        <joint name="motor"/>
        <geom name="motor_pulley" class="pulley"/>
        <geom name="motor_marker" class="marker" pos="0 0 0.001"/>
        <site name="motor_rim" pos="0.04 0 0.012" size="0.004" rgba="1 0 0 1"/>
      </body>
      <body name="load_pulley" pos="0.3 0 0">
        <!-- J_L = 1.5e-5 kg m^2 about z (docs/readings.md default) -->
        <inertial pos="0 0 0" mass="0.03" diaginertia="9e-6 9e-6 1.5e-5"/>
        <!-- D_L = 5.24e-4 N m s/rad (Table 2.1) -->
        <joint name="load" damping="5.24e-4"/>
        <geom name="load_pulley" class="pulley"/>
        <geom name="load_marker" class="marker" pos="0 0 0.001"/>
        <site name="load_rim" pos="0.04 0 0.012" size="0.004" rgba="0 0.6 1 1"/>
      </body>
    </body>
  </worldbody>

  <tendon>
    <!-- the belt: stretch = theta_M - theta_L, K_L = 51.3 N m/rad (Table 2.1: 0.0513 kN/rad) -->
    <fixed name="belt" stiffness="51.3" springlength="0" damping="0">
      <joint joint="motor" coef="1"/>
      <joint joint="load" coef="-1"/>
    </fixed>
  </tendon>

  <actuator>
    <!-- eq. 2.6: tau_M = K_p K_vg (u - theta_M) - K_vg dtheta_M; K_p = 15 1/s, K_vg = 0.0023 -->
    <position name="motor" joint="motor" kp="0.0345" kv="0.0023"/>
  </actuator>

  <keyframe>
    <key name="home" qpos="0 0" qvel="0 0" ctrl="0"/>
  </keyframe>
</mujoco>
