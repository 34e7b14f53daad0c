<!--
  Pan-tilt camera head: two Dynamixel XM430-W350 servos and a small camera.
  Model card with every number's derivation: README.md in this folder.
  Frames (rigctl.frames): world z up, +x forward; q(pan, tilt) = q_z(pan) q_y(-tilt).
  Lengths m, masses kg, angles rad, torques N m.
-->
<mujoco model="pan_tilt">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast"/>

  <default>
    <default class="pan_tilt">
      <!-- XM430-W350 at 12 V, Position P Gain 800, PWM Limit 885 (rigctl.sim.actuator). -->
      <joint damping="0.851133" armature="0.01" frictionloss="0.06"/>
      <position kp="18.8756" forcerange="-4.1 4.1"/>
      <default class="servo">
        <geom type="box" rgba="0.15 0.15 0.15 1"/>
      </default>
      <default class="bracket">
        <geom type="box" rgba="0.75 0.76 0.78 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="pan_tilt">
      <!-- Explicit inertial (README): plate 0.23328 kg + pan servo 0.082 kg. Welded, so unused by the dynamics. -->
      <inertial pos="0 -0.00299099 0.00820173" mass="0.31528"
                fullinertia="3.35604e-4 3.18355e-4 5.88222e-4 0 0 1.39548e-5"/>
      <geom name="base_plate" class="bracket" size="0.06 0.06 0.003" pos="0 0 0.003"/>
      <geom name="pan_servo" class="servo" size="0.01425 0.02325 0.017" pos="0 -0.0115 0.023"/>
      <geom name="pan_horn" type="cylinder" size="0.011 0.001" pos="0 0 0.041" rgba="0.6 0.6 0.6 1"/>

      <body name="pan_link" pos="0 0 0.042">
        <joint name="pan" type="hinge" axis="0 0 1"/>
        <!-- Tilt servo 0.082 kg + 2 mm aluminium bracket (bottom 0.0297 kg, upright 0.016848 kg). -->
        <inertial pos="0 -0.05327268 0.03973199" mass="0.128548"
                  fullinertia="1.58930e-4 9.74373e-5 8.94613e-5 0 0 4.06464e-5"/>
        <geom name="bracket_bottom" class="bracket" size="0.025 0.055 0.001" pos="0 -0.024 0.001"/>
        <geom name="bracket_upright" class="bracket" size="0.02 0.001 0.039" pos="0 -0.077 0.041"/>
        <geom name="tilt_servo" class="servo" size="0.01425 0.017 0.02325" pos="0 -0.059 0.0535"/>
        <geom name="tilt_horn" type="cylinder" size="0.011 0.001" pos="0 -0.041 0.065" euler="1.5707963 0 0"
              rgba="0.6 0.6 0.6 1"/>

        <body name="tilt_link" pos="0 0 0.065">
          <!-- Axis -y: positive tilt raises the optical axis (+x) towards +z. -->
          <joint name="tilt" type="hinge" axis="0 -1 0" range="-1.3962634 2.9670597"/>
          <!-- Camera + lens + mount as one uniform 0.10 x 0.07 x 0.06 m box of 0.30 kg,
               centre 20 mm in front of and 35 mm above the tilt axis. -->
          <inertial pos="0.02 0 0.035" mass="0.3" diaginertia="2.125e-4 3.4e-4 3.725e-4"/>
          <geom name="camera_mount" class="bracket" size="0.02 0.001 0.012" pos="0 -0.039 -0.007"/>
          <geom name="camera_plate" class="bracket" size="0.03 0.04 0.001" pos="0 0 0.004"/>
          <geom name="camera_body" type="box" size="0.03 0.035 0.03" pos="0 0 0.035" rgba="0.1 0.1 0.12 1"/>
          <geom name="lens" type="cylinder" size="0.025 0.02" pos="0.05 0 0.035" euler="0 1.5707963 0"
                rgba="0.05 0.05 0.05 1"/>
          <!-- rigctl camera frame -> MuJoCo camera: rigctl.frames.MUJOCO_CAMERA_IN_CAMERA_FRAME. -->
          <camera name="camera" pos="0.0705 0 0.035" quat="0.5 0.5 -0.5 -0.5" fovy="60"/>
          <site name="optical_axis" type="cylinder" size="0.002 0.1" pos="0.17 0 0.035" euler="0 1.5707963 0"
                rgba="1 0.2 0.2 0.5" group="4"/>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <exclude body1="base" body2="pan_link"/>
    <exclude body1="pan_link" body2="tilt_link"/>
    <exclude body1="base" body2="tilt_link"/>
  </contact>

  <actuator>
    <!-- Pan has no mechanical stop; ctrlrange is the default rig's cable wrap (+-270 deg, rig.toml). -->
    <position name="pan" class="pan_tilt" joint="pan" ctrlrange="-4.712389 4.712389"/>
    <position name="tilt" class="pan_tilt" joint="tilt" ctrlrange="-1.3962634 2.9670597"/>
  </actuator>
</mujoco>
