<!-- The scene nmpcm-rig render draws (sim/src/render.cpp): the physics model
     quadrotor.xml (included, unchanged) with a textured floor at its ground plane,
     a sky and a light. The floor only shows (contype 0): the physics' own ground
     is in geom group 3, which the render does not draw. -->
<mujoco model="nmpcm_quadrotor_scene">
  <include file="quadrotor.xml"/>
  <visual>
    <global offwidth="1920" offheight="1080"/>
    <quality shadowsize="2048"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.25 0.28 0.32" rgb2="0.35 0.38 0.42"
             width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="20 20" reflectance="0.1"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.7 0.9" rgb2="0.95 0.95 1.0"
             width="256" height="256"/>
  </asset>
  <worldbody>
    <light name="sun" pos="0 0 30" dir="0 0 -1" directional="true" diffuse="0.8 0.8 0.8"/>
    <geom name="floor" type="plane" size="50 50 0.1" material="grid" contype="0" conaffinity="0"/>
  </worldbody>
</mujoco>
