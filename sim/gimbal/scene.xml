<!-- The gimbal on a floor, with coloured landmarks about 2 m away for its camera. -->
<mujoco model="gimbal scene">
  <include file="gimbal.xml"/>

  <statistic center="0 0 0.3" extent="0.6"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <rgba haze="0.15 0.25 0.35 1"/>
    <global azimuth="135" elevation="-25"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
             rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
  </asset>

  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" size="0 0 0.05" type="plane" material="groundplane"/>
    <geom name="red_box" type="box" size="0.25 0.25 0.25" pos="2 0 0.25" rgba="0.85 0.15 0.15 1"/>
    <geom name="green_ball" type="sphere" size="0.3" pos="0 2 0.3" rgba="0.2 0.75 0.25 1"/>
    <geom name="blue_post" type="cylinder" size="0.2 0.5" pos="-2 0 0.5" rgba="0.2 0.35 0.9 1"/>
    <geom name="yellow_box" type="box" size="0.2 0.35 0.2" pos="0 -2 0.2" rgba="0.95 0.85 0.15 1"/>
    <geom name="orange_ball" type="sphere" size="0.2" pos="0 0 2.5" rgba="1 0.55 0.1 1"/>
  </worldbody>
</mujoco>
