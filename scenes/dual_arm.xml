<!-- The two-arm rig of thesis ch. 3 (docs/readings.md §1.2): robot A (Performer MK2, tool) at the global
     origin, robot B (Performer MK3, workpiece) at (X_BO, 0) = (0.6, 0), turned 180 deg about the
     vertical (global Y) axis so that X = X_BO - x^B, Y = y^B (eq. 3.1). MJCF x, y = global X, Y;
     gravity along -Y (the arms move in their vertical plane), compensated through the actuators.
     Sites: A.tip (tool tip) and B.tip (the translation-only workpiece plate's origin: the thesis
     treats the workpiece as translating, so the plate is B's tip point; the rigidly fixed plate's
     locus is computed from B's last-link angle as an extra, see twinrig/rigs/arms.py).
     No contacts: every geom has contype = conaffinity = 0 (the end effectors coincide at t = 0).
     The home keyframe puts both end effectors at the start point (0.30, 0.20). -->
<mujoco model="dual_arm">
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 -9.81 0" integrator="implicitfast" timestep="0.001"/>
  <visual>
    <global offwidth="1280" offheight="720"/>
  </visual>

  <asset>
    <model name="mk2" file="performer/mk2.xml"/>
    <model name="mk3" file="performer/mk3.xml"/>
  </asset>

  <worldbody>
    <light name="key" pos="0.3 0.8 1.2" dir="0 -0.5 -1" directional="true"/>
    <geom name="floor" type="plane" size="1 1 0.01" pos="0.3 -0.06 0" zaxis="0 1 0"
          rgba="0.8 0.8 0.8 1" contype="0" conaffinity="0"/>
    <site name="start" pos="0.3 0.2 0" size="0.004" rgba="1 0 0 0.5" group="3"/>
    <body name="A" pos="0 0 0">
      <attach model="mk2" body="base" prefix="A."/>
    </body>
    <body name="B" pos="0.6 0 0" quat="0 0 1 0">
      <attach model="mk3" body="base" prefix="B."/>
    </body>
  </worldbody>

  <keyframe>
    <key name="home" qpos="0.291492270807 1.53697345322 0.358519767147 1.37157412501"
         ctrl="0.291492270807 1.53697345322 0.358519767147 1.37157412501"/>
  </keyframe>
</mujoco>
