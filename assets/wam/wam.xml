<mujoco model="wam">
  <compiler angle="radian" autolimits="true"/>
  <default>
    <joint damping="2" armature="0.05"/>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="2" density="1000"/>
    </default>
  </default>
  <asset>
    <texture name="board" type="2d" file="board.png"/>
    <material name="board" texture="board" specular="0" shininess="0" reflectance="0" emission="0.1"/>
    <material name="link" rgba="0.82 0.82 0.85 1" specular="0.1" shininess="0.2"/>
    <material name="joint" rgba="0.18 0.18 0.2 1" specular="0.1" shininess="0.2"/>
  </asset>
  <worldbody>
    <geom name="base" class="visual" type="cylinder" size="0.144 0.054" pos="0 0 0.054" material="joint"/>
    <body name="link1" pos="0 0 0.6507692307692308" quat="1.0 0 0 0">
      <joint name="j1" type="hinge" axis="0 0 1" range="-2.6 2.6"/>
      <inertial pos="-0.00443 -0.00066 -0.426659230769" mass="10.7677" fullinertia="0.13488033 0.0904633 0.11328369 -0.00012485 0.00213041 -0.00068555"/>
      <geom name="link1_d" class="visual" type="capsule" size="0.09" fromto="0 0 -0.6507692307692308 0 0 -0.3047692307692308" material="link"/>
      <body name="link2" pos="0 0 -0.3047692307692308" quat="0.7071067811865476 -0.7071067811865475 0 0">
        <joint name="j2" type="hinge" axis="0 0 1" range="-2.0 2.0"/>
        <inertial pos="-0.00237 -0.01542 0.03106" mass="3.8749" fullinertia="0.02140958 0.01558906 0.01377875 -2.461e-05 0.00027172 0.0018192"/>
        <geom name="housing2" class="visual" type="cylinder" size="0.096 0.08" material="joint"/>
        <body name="link3" pos="0 0 0" quat="0.7071067811865476 0.7071067811865475 0 0">
          <joint name="j3" type="hinge" axis="0 0 1" range="-2.8 2.8"/>
          <inertial pos="0.00674 3e-05 0.34249" mass="1.8023" fullinertia="0.05911077 0.05927043 0.0032455 7.38e-06 0.00249612 1.767e-05"/>
          <geom name="housing3" class="visual" type="cylinder" size="0.072 0.06" material="joint"/>
          <geom name="link3_d" class="visual" type="capsule" size="0.06" fromto="0 0 0 0 0 0.55" material="link"/>
          <geom name="link3_a" class="visual" type="capsule" size="0.06" fromto="0 0 0.55 0.045 0 0.55" material="link"/>
          <body name="link4" pos="0.045 0 0.55" quat="0.7071067811865476 -0.7071067811865475 0 0">
            <joint name="j4" type="hinge" axis="0 0 1" range="-0.9 3.1"/>
            <inertial pos="-0.03946592 -0.11927695 6.822e-05" mass="2.17266212" fullinertia="0.01067491 0.00282036 0.01058659 0.00135557 4.503e-05 0.00011002"/>
            <geom name="housing4" class="visual" type="cylinder" size="0.066 0.055" material="joint"/>
            <geom name="link4_a" class="visual" type="capsule" size="0.055" fromto="0 0 0 -0.045 0 0" material="link"/>
            <body name="link5" pos="-0.045 0 0" quat="0.7071067811865476 0.7071067811865475 0 0">
              <joint name="j5" type="hinge" axis="0 0 1" range="-4.76 1.24"/>
              <inertial pos="5.483e-05 0.00148493 0.27113714" mass="0.35655692" fullinertia="0.00037112 0.00038209 0.00019434 -3e-08 8e-08 1.613e-05"/>
              <geom name="housing5" class="visual" type="cylinder" size="0.054 0.045" material="joint"/>
              <geom name="link5_d" class="visual" type="capsule" size="0.045" fromto="0 0 0 0 0 0.3" material="link"/>
              <body name="link6" pos="0 0 0.3" quat="0.7071067811865476 -0.7071067811865475 0 0">
                <joint name="j6" type="hinge" axis="0 0 1" range="-1.6 1.6"/>
                <inertial pos="-5.923e-05 -0.02419052 -0.01686123" mass="0.40915886" fullinertia="0.00054889 0.00045133 0.00023846 1e-07 1.9e-07 4.43e-05"/>
                <geom name="housing6" class="visual" type="cylinder" size="0.048 0.04" material="joint"/>
                <body name="link7" pos="0 0 0" quat="0.7071067811865476 0.7071067811865475 0 0">
                  <joint name="j7" type="hinge" axis="0 0 1" range="-3.0 3.0"/>
                  <inertial pos="0.00014836 7.252e-05 0.05664815" mass="0.0754827" fullinertia="3.911e-05 3.877e-05 7.614e-05 1.9e-07 0 0"/>
                  <geom name="housing7" class="visual" type="cylinder" size="0.042 0.035" material="joint"/>
                  <geom name="link7_d" class="visual" type="cylinder" size="0.035" fromto="0 0 0 0 0 0.06" material="link"/>
                  <geom name="flange" class="visual" type="cylinder" pos="0 0 0.06" quat="1.0 0 0 0" size="0.045500000000000006 0.00525" material="joint"/>
                  <body name="board" pos="0 -0.14 0.095" quat="0 0.7071067811865476 0.7071067811865475 0">
                    <site name="board_frame" size="0.005" group="4"/>
                    <geom name="plate" class="visual" type="box" pos="0.14 0.0875 0.003" size="0.19687500000000002 0.144375 0.003" material="board"/>
                    <geom name="mount" class="visual" type="cylinder" size="0.021" fromto="0.14 0 0.035 0.14 0 0.005999999999999998" material="joint"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <keyframe>
    <key name="home" qpos="0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
