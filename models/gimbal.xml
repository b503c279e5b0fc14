<!--
  Two-axis, two-frame inertially stabilized gimbal ("photoelectric stabilized
  platform") on a moving carrier, for gimbal_sim.

  Kinematic chain (all frames right-handed, world z up):
    world
     └ carrier       6 joints: slides x, y, z, then hinges yaw (z), pitch (y), roll (x),
       │             applied in that order: R = Rz(yaw)·Ry(pitch)·Rx(roll)
       └ outer_frame azimuth hinge about its z axis (yaw)
         └ inner_frame elevation hinge about its y axis (pitch; positive tips the
           │           line of sight down, as in ROS REP-103)
           └ payload   camera, line of sight along its x axis

  The carrier is not a mocap body: on MuJoCo 4.0.1 gyros on a mocap body's
  children read 0. It is a heavy body driven through its six joints by stiff
  position servos; gimbal_sim adds velocity and acceleration feed-forward
  through the control so that it follows any prescribed motion.

  Every value below is SI (kg, m, s, rad, N·m). The sources of the defaults are
  in the comments: they are those of a small (2 kg class) electro-optical
  gimbal with frameless brushless torque motors and a MEMS IMU on the payload.
  gimbal_sim.plant.GimbalParameters overrides the disturbance parameters
  (friction, damping, cable stiffness, imbalance, rotor inertia, torque limit,
  motor lag, accelerometer pair distance) without editing this file.
-->
<mujoco model="gimbal">
  <compiler angle="radian" autolimits="true"/>

  <!-- 1 kHz physics, the control rate of the reference paper (Guo & Hong 2019).
       implicitfast integrates joint damping and the carrier servos' velocity
       gains implicitly, so the stiff carrier servos are stable at this step.
       Contacts are off: nothing in a gimbal touches anything. -->
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.80665">
    <flag contact="disable"/>
  </option>

  <!-- Rendering only (no effect on the physics): a soft headlight and a sky
       gradient so the dark payload reads against the background; the
       line-of-sight ray and the IMU are sites of group 3, which the
       environment's renderer turns on. A 1024² shadow map instead of the
       default 4096² looks the same at video sizes and renders a frame 3.5×
       faster where OpenGL is software (Mesa llvmpipe on a headless machine:
       30 instead of 110 ms at 480 × 360). -->
  <visual>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="1024"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
  </visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.65 0.8" rgb2="0.1 0.12 0.16"
             width="256" height="256"/>
  </asset>

  <default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="2"/>
    </default>
    <default class="carrier_slide">
      <joint type="slide"/>
      <!-- Servo of a carrier translation: natural frequency 60 Hz, damping
           ratio 1, for the 200 kg carrier: kp = m·ωn², kv = 2·m·ωn.
           gimbal_sim feeds the profile's velocity and acceleration forward,
           so the servo only corrects residuals. -->
      <general biastype="affine" gainprm="2.842e7" biasprm="0 -2.842e7 -1.508e5"/>
    </default>
    <default class="carrier_hinge">
      <joint type="hinge"/>
      <!-- Same 60 Hz, critically damped servo for a carrier rotation with
           the carrier's 40 kg·m² inertia. -->
      <general biastype="affine" gainprm="5.685e6" biasprm="0 -5.685e6 -3.016e4"/>
    </default>
    <default class="gimbal_motor">
      <!-- Frameless brushless torque motor with a current-mode driver: the
           control is the torque command (N·m); dynprm is the electrical (current
           loop) time constant, 0.5 ms (a 300 Hz current-loop bandwidth, typical
           of small gimbal drivers). filterexact integrates the lag exactly at
           any time step (plain "filter" is explicit Euler and diverges when
           the time constant is below half the step); actearly applies the
           updated current within the same step. ±1 N·m: the peak torque of a
           50 mm class frameless motor. -->
      <general dyntype="filterexact" dynprm="0.0005" actearly="true" gainprm="1"
               ctrlrange="-1 1" forcerange="-1 1"/>
    </default>
    <default class="azimuth">
      <!-- Bearing pair plus motor: Coulomb friction 0.03 N·m (two preloaded
           deep-groove bearings and seals of a 60 mm shaft, plus brush-less
           motor drag; 0.01-0.05 N·m is the range quoted for small
           gimbals), viscous friction 5e-3 N·m·s/rad (grease and eddy
           current drag), cable (slip-ring-less flex harness) stiffness
           0.05 N·m/rad, rotor inertia (armature) 2e-4 kg·m². -->
      <joint type="hinge" axis="0 0 1" frictionloss="0.03" damping="0.005"
             stiffness="0.05" armature="2e-4"/>
    </default>
    <default class="elevation">
      <!-- Smaller bearings and motor on the elevation axis: Coulomb friction
           0.02 N·m, viscous 3e-3 N·m·s/rad, cable stiffness 0.03 N·m/rad,
           rotor inertia 1e-4 kg·m². Mechanical stops at ±70°. -->
      <joint type="hinge" axis="0 1 0" frictionloss="0.02" damping="0.003"
             stiffness="0.03" armature="1e-4" range="-1.2217 1.2217"/>
    </default>
    <default class="accelerometer">
      <site type="box" size="0.004 0.004 0.002" rgba="0.9 0.6 0.1 1" group="3"/>
    </default>
  </default>

  <worldbody>
    <light name="key" pos="0.6 -0.6 1.2" dir="-0.5 0.5 -1"/>
    <!-- Rendering only: from the right of the line of sight, a little ahead
         of the payload and above, aimed at (0.17, 0, 0.11) between the
         payload and the middle of its line-of-sight ray, at the default 45°
         fovy: the whole deck, both frames, the lens and the full 0.6 m ray fit
         a 4:3 frame, and the payload is as large as that allows. -->
    <camera name="overview" pos="0.3 -0.85 0.52" xyaxes="0.989 0.151 0 -0.0651 0.425 0.903"/>

    <body name="carrier">
      <!-- 200 kg carrier (a vehicle deck section); its inertia dwarfs the
           gimbal's so the gimbal's reaction barely perturbs the prescribed
           motion. Inertia of a 1 m × 1 m × 0.2 m slab, rounded up. -->
      <inertial pos="0 0 -0.1" mass="200" diaginertia="40 40 40"/>
      <joint name="carrier_x" class="carrier_slide" axis="1 0 0"/>
      <joint name="carrier_y" class="carrier_slide" axis="0 1 0"/>
      <joint name="carrier_z" class="carrier_slide" axis="0 0 1"/>
      <joint name="carrier_yaw" class="carrier_hinge" axis="0 0 1"/>
      <joint name="carrier_pitch" class="carrier_hinge" axis="0 1 0"/>
      <joint name="carrier_roll" class="carrier_hinge" axis="1 0 0"/>
      <geom name="carrier_deck" class="visual" type="box" size="0.25 0.25 0.02"
            pos="0 0 -0.02" rgba="0.35 0.38 0.42 1"/>
      <site name="carrier_origin" size="0.01"/>

      <!-- Azimuth base 0.12 m above the carrier's rotation centre, so carrier
           rotation also shakes the gimbal linearly. -->
      <body name="outer_frame" pos="0 0 0.12">
        <!-- U-yoke, 1.2 kg aluminium; inertia of the yoke about its own
             axes (kg·m²). -->
        <inertial pos="0 0 0.06" mass="1.2" diaginertia="6e-3 5e-3 8e-3"/>
        <joint name="azimuth" class="azimuth"/>
        <geom name="yoke_base" class="visual" type="cylinder" size="0.06 0.01"
              rgba="0.2 0.2 0.22 1"/>
        <geom name="yoke_left" class="visual" type="box" size="0.02 0.01 0.06"
              pos="0 0.1 0.06" rgba="0.2 0.2 0.22 1"/>
        <geom name="yoke_right" class="visual" type="box" size="0.02 0.01 0.06"
              pos="0 -0.1 0.06" rgba="0.2 0.2 0.22 1"/>

        <!-- Elevation axis 0.1 m above the azimuth base, between the yoke arms. -->
        <body name="inner_frame" pos="0 0 0.1">
          <!-- Inner gimbal ring, 0.4 kg; its inertia about the elevation axis
               1.5e-3 kg·m² (a ring of 0.09 m radius). -->
          <inertial pos="0 0 0" mass="0.4" diaginertia="1.6e-3 1.5e-3 1.6e-3"/>
          <joint name="elevation" class="elevation"/>
          <geom name="trunnion" class="visual" type="cylinder" size="0.012 0.09"
                quat="0.7071068 0.7071068 0 0" rgba="0.6 0.6 0.62 1"/>

          <!-- The payload: a 0.8 kg camera, 0.12 × 0.07 × 0.07 m, its line of
               sight along x. The centre of mass sits 0.5 mm forward of the
               elevation axis: the residual imbalance after balancing a small
               gimbal, which gravity and carrier acceleration turn into a
               disturbance torque. -->
          <body name="payload">
            <inertial pos="0.0005 0 0" mass="0.8" diaginertia="6.5e-4 1.29e-3 1.29e-3"/>
            <geom name="camera_body" class="visual" type="box" size="0.06 0.035 0.035"
                  rgba="0.1 0.1 0.1 1"/>
            <geom name="lens" class="visual" type="cylinder" size="0.025 0.015"
                  pos="0.075 0 0" quat="0.7071068 0 0.7071068 0" rgba="0.1 0.2 0.4 1"/>
            <!-- IMU: a MEMS gyro + accelerometer aligned with the line of sight
                 (x), the elevation axis (y) and cross-elevation (z). -->
            <site name="imu" size="0.006" rgba="0.1 0.8 0.2 1" group="3"/>
            <site name="line_of_sight" type="capsule" size="0.002"
                  fromto="0.09 0 0 0.6 0 0" rgba="1 0.1 0.1 0.6" group="3"/>
            <!-- Accelerometer pairs, d = 0.05 m from their axis; each site's x
                 axis is its sensitive axis, tangential to the rotation.
                 Elevation pair: ±d along z, sensitive along x. -->
            <site name="accel_elevation_plus" class="accelerometer" pos="0 0 0.05"/>
            <site name="accel_elevation_minus" class="accelerometer" pos="0 0 -0.05"/>
            <!-- Azimuth (cross-elevation) pair: ±d along x, sensitive along y
                 (site frame turned +90° about z). -->
            <site name="accel_azimuth_plus" class="accelerometer" pos="0.05 0 0"
                  quat="0.7071068 0 0 0.7071068"/>
            <site name="accel_azimuth_minus" class="accelerometer" pos="-0.05 0 0"
                  quat="0.7071068 0 0 0.7071068"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <general name="carrier_x" class="carrier_slide" joint="carrier_x"/>
    <general name="carrier_y" class="carrier_slide" joint="carrier_y"/>
    <general name="carrier_z" class="carrier_slide" joint="carrier_z"/>
    <general name="carrier_roll" class="carrier_hinge" joint="carrier_roll"/>
    <general name="carrier_pitch" class="carrier_hinge" joint="carrier_pitch"/>
    <general name="carrier_yaw" class="carrier_hinge" joint="carrier_yaw"/>
    <general name="azimuth_motor" class="gimbal_motor" joint="azimuth"/>
    <general name="elevation_motor" class="gimbal_motor" joint="elevation"/>
  </actuator>

  <!-- The true signals. gimbal_sim reads them after each step, when they all
       describe the state at the start of that step. MuJoCo does not apply a
       sensor's noise attribute; the sensor error models are gimbal_sim's. -->
  <sensor>
    <gyro name="imu_gyro" site="imu"/>
    <accelerometer name="imu_accelerometer" site="imu"/>
    <framequat name="payload_quat" objtype="site" objname="imu"/>
    <frameangacc name="payload_angacc" objtype="site" objname="imu"/>
    <framexaxis name="payload_xaxis" objtype="site" objname="imu"/>
    <frameyaxis name="payload_yaxis" objtype="site" objname="imu"/>
    <framezaxis name="payload_zaxis" objtype="site" objname="imu"/>
    <accelerometer name="accel_azimuth_plus" site="accel_azimuth_plus"/>
    <accelerometer name="accel_azimuth_minus" site="accel_azimuth_minus"/>
    <accelerometer name="accel_elevation_plus" site="accel_elevation_plus"/>
    <accelerometer name="accel_elevation_minus" site="accel_elevation_minus"/>
    <jointpos name="azimuth_angle" joint="azimuth"/>
    <jointpos name="elevation_angle" joint="elevation"/>
    <jointvel name="azimuth_rate" joint="azimuth"/>
    <jointvel name="elevation_rate" joint="elevation"/>
    <actuatorfrc name="azimuth_torque" actuator="azimuth_motor"/>
    <actuatorfrc name="elevation_torque" actuator="elevation_motor"/>
    <jointpos name="carrier_x_pos" joint="carrier_x"/>
    <jointpos name="carrier_y_pos" joint="carrier_y"/>
    <jointpos name="carrier_z_pos" joint="carrier_z"/>
    <jointpos name="carrier_roll_pos" joint="carrier_roll"/>
    <jointpos name="carrier_pitch_pos" joint="carrier_pitch"/>
    <jointpos name="carrier_yaw_pos" joint="carrier_yaw"/>
    <jointvel name="carrier_x_vel" joint="carrier_x"/>
    <jointvel name="carrier_y_vel" joint="carrier_y"/>
    <jointvel name="carrier_z_vel" joint="carrier_z"/>
    <jointvel name="carrier_roll_vel" joint="carrier_roll"/>
    <jointvel name="carrier_pitch_vel" joint="carrier_pitch"/>
    <jointvel name="carrier_yaw_vel" joint="carrier_yaw"/>
  </sensor>
</mujoco>
