<!-- The belt-drive rig scene: the mechanism of belt_drive/ attached with prefix "belt.",
     so joints and actuators are named belt.motor, belt.load (the plan's column names).
     Physics step: 125 us / 2 = 62.5 us with RK4 (see sim/scene.py and the README for why). -->
<mujoco model="belt_drive_scene">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="6.25e-05" integrator="RK4" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>
  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>

  <asset>
    <model name="belt_drive" file="belt_drive/belt_drive.xml"/>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256"
             rgb1="0.9 0.9 0.9" rgb2="0.8 0.8 0.8"/>
    <material name="grid" texture="grid" texrepeat="8 8"/>
  </asset>

  <worldbody>
    <light name="top" pos="0.15 0 1.0" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="1 1 0.01" pos="0 0 -0.05" material="grid"
          contype="0" conaffinity="0"/>
    <camera name="overview" pos="0.15 -0.45 0.45" xyaxes="1 0 0 0 0.7 0.7"/>
    <attach model="belt_drive" prefix="belt."/>
  </worldbody>
</mujoco>
