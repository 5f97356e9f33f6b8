<!-- Unitree G1 29-DoF, written by scripts/make_g1_mjcf.py from g1_29dof.json. -->
<mujoco model="g1_29dof_scene">
  <include file="g1.xml" />
  <statistic center="0 0 0.7" extent="1.6" />
  <visual>
    <global offwidth="1280" offheight="720" />
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3" width="512" height="512" />
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1" />
    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="512" />
  </asset>
  <worldbody>
    <light pos="0 0 3.5" dir="0 0 -1" directional="true" />
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" />
  </worldbody>
</mujoco>
