<!-- Flat ground for the NAO. Only the eight sole-corner spheres touch the floor (explicit pairs). -->
<mujoco model="nao_flat">
  <include file="nao.xml"/>
  <statistic center="0 0 0.25" extent="0.8"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="150" elevation="-20" offwidth="1280" offheight="720"/>
  </visual>
  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="grid" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
             markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="grid" texture="grid" texrepeat="10 10" texuniform="true"/>
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid"/>
    <camera name="track" mode="trackcom" pos="0.6 -1.2 0.5" xyaxes="0.894 0.447 0 -0.134 0.268 0.954"/>
  </worldbody>
  <contact>
    <!-- friction: sliding 1.0 (rubber sole on a hard floor), torsional 0.005, rolling 1e-4 -->
    <pair geom1="floor" geom2="LFootFrontLeft" condim="3" friction="1 1 0.005 0.0001 0.0001"/>
    <pair geom1="floor" geom2="LFootFrontRight" condim="3" friction="1 1 0.005 0.0001 0.0001"/>
    <pair geom1="floor" geom2="LFootRearLeft" condim="3" friction="1 1 0.005 0.0001 0.0001"/>
    <pair geom1="floor" geom2="LFootRearRight" condim="3" friction="1 1 0.005 0.0001 0.0001"/>
    <pair geom1="floor" geom2="RFootFrontLeft" condim="3" friction="1 1 0.005 0.0001 0.0001"/>
    <pair geom1="floor" geom2="RFootFrontRight" condim="3" friction="1 1 0.005 0.0001 0.0001"/>
    <pair geom1="floor" geom2="RFootRearLeft" condim="3" friction="1 1 0.005 0.0001 0.0001"/>
    <pair geom1="floor" geom2="RFootRearRight" condim="3" friction="1 1 0.005 0.0001 0.0001"/>
  </contact>
</mujoco>
