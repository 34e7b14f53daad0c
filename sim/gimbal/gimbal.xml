<!--
  Three-ring gimbal for demonstrating gimbal lock: outer ring `yaw` about z, middle
  ring `pitch` about y, inner ring `roll` about x, in series, so the pointer's
  orientation is rigctl.quat.from_euler((yaw, pitch, roll), "ZYX").  At pitch = +-pi/2
  the roll axis lines up with the yaw axis and one degree of freedom is lost.
  Model card: README.md in this folder.  Lengths m, angles rad, torques N m.
-->
<mujoco model="gimbal">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast"/>

  <default>
    <default class="gimbal">
      <!-- Driven like the pan-tilt head: XM430-W350 values (sim/pan_tilt/README.md). -->
      <joint type="hinge" damping="0.851133" armature="0.01" frictionloss="0.06"/>
      <position kp="18.8756" forcerange="-4.1 4.1" ctrlrange="-3.1415927 3.1415927"/>
      <!-- Rings: 6 mm radius aluminium tube, 16 straight segments each. -->
      <geom type="capsule" size="0.006" density="2700"/>
      <default class="pin">
        <geom type="cylinder" size="0.005 0.008" rgba="0.7 0.7 0.7 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <!-- Overview: three-quarter view from the front right, above, aimed at the centre (0, 0, 0.32). -->
    <camera name="overview" pos="0.6 -0.6 0.62" xyaxes="0.707107 0.707107 0 -0.235702 0.235702 0.942809"
            fovy="45"/>

    <body name="stand" childclass="gimbal">
      <geom name="stand_foot" type="cylinder" size="0.1 0.01" pos="0 0 0.01" rgba="0.3 0.3 0.3 1"/>
      <geom name="stand_post" type="cylinder" size="0.01 0.07" pos="0 0 0.09" rgba="0.5 0.5 0.5 1"/>

      <body name="outer" pos="0 0 0.32">
        <joint name="yaw" axis="0 0 1"/>
        <!-- In the yz-plane, radius 0.16: carries the pitch pins at (0, +-0.16, 0). -->
        <replicate count="16" euler="0.39269908 0 0">
          <geom fromto="0 0.15692564 -0.03121445 0 0.15692564 0.03121445" rgba="0.85 0.2 0.2 1"/>
        </replicate>
        <geom name="yaw_pin" class="pin" pos="0 0 -0.16"/>
        <geom name="pitch_pin_left" class="pin" pos="0 0.1475 0" euler="1.5707963 0 0"/>
        <geom name="pitch_pin_right" class="pin" pos="0 -0.1475 0" euler="1.5707963 0 0"/>

        <body name="middle">
          <joint name="pitch" axis="0 1 0"/>
          <!-- In the xy-plane, radius 0.135: carries the roll pins at (+-0.135, 0, 0). -->
          <replicate count="16" euler="0 0 0.39269908">
            <geom fromto="0.13240601 -0.02633719 0 0.13240601 0.02633719 0" rgba="0.2 0.7 0.25 1"/>
          </replicate>
          <geom name="roll_pin_front" class="pin" pos="0.1225 0 0" euler="0 1.5707963 0"/>
          <geom name="roll_pin_back" class="pin" pos="-0.1225 0 0" euler="0 1.5707963 0"/>

          <body name="inner">
            <joint name="roll" axis="1 0 0"/>
            <!-- In the xz-plane, radius 0.11. -->
            <replicate count="16" euler="0 0.39269908 0">
              <geom fromto="0.10788638 0 -0.02145994 0.10788638 0 0.02145994" rgba="0.2 0.35 0.9 1"/>
            </replicate>
            <geom name="inner_spoke_top" type="cylinder" size="0.004 0.045" pos="0 0 0.06" rgba="0.2 0.35 0.9 1"
                  density="2700"/>
            <geom name="inner_spoke_bottom" type="cylinder" size="0.004 0.045" pos="0 0 -0.06"
                  rgba="0.2 0.35 0.9 1" density="2700"/>

            <!-- The payload: a small camera looking along +x (the roll axis), image up +z. -->
            <body name="pointer">
              <geom name="pointer_body" type="box" size="0.03 0.02 0.015" rgba="0.1 0.1 0.12 1" density="1200"/>
              <geom name="pointer_nose" type="cylinder" size="0.012 0.025" pos="0.055 0 0" euler="0 1.5707963 0"
                    rgba="0.95 0.85 0.15 1" density="1200"/>
              <geom name="pointer_fin" type="box" size="0.015 0.002 0.01" pos="-0.015 0 0.025"
                    rgba="0.95 0.85 0.15 1" density="1200"/>
              <!-- Mounted like the pan-tilt camera (rigctl.frames.MUJOCO_CAMERA_IN_CAMERA_FRAME), but
                   placed on the boresight 0.18 m out, beyond every ring (outer ring reaches 0.166 m):
                   the roll pivots sit on the optical axis and would otherwise fill the picture. -->
              <camera name="camera" pos="0.18 0 0" quat="0.5 0.5 -0.5 -0.5" fovy="60"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <exclude body1="stand" body2="outer"/>
    <exclude body1="stand" body2="middle"/>
    <exclude body1="stand" body2="inner"/>
    <exclude body1="stand" body2="pointer"/>
    <exclude body1="outer" body2="middle"/>
    <exclude body1="outer" body2="inner"/>
    <exclude body1="outer" body2="pointer"/>
    <exclude body1="middle" body2="inner"/>
    <exclude body1="middle" body2="pointer"/>
    <exclude body1="inner" body2="pointer"/>
  </contact>

  <actuator>
    <position name="yaw" class="gimbal" joint="yaw"/>
    <position name="pitch" class="gimbal" joint="pitch"/>
    <position name="roll" class="gimbal" joint="roll"/>
  </actuator>
</mujoco>
