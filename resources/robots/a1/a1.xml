<!--
  Unitree A1 for legged_jump. Written from shared/a1_facts.md ("the set to use"):
  geometry of the current Unitree URDF, mass properties of legged_gym's A1, limits of the A1 motor.
  This file is the single source of truth for robot parameters: the planner and the simulator read
  mass, inertia, geometry and limits from the compiled model.

  Actuators are PD controllers inside MuJoCo (general actuator, gain kp, bias (0, -kp, -kd)):
      tau = clip(kp * (ctrl - q) - kd * qdot, -33.5, 33.5)
  kp/kd written here are legged_gym's defaults; the task config overrides them when the model loads.
  Ground / terrain is NOT part of this file: legged_jump.sim.model attaches it with MjSpec.
-->
<mujoco model="a1">
  <compiler angle="radian" autolimits="true"/>
  <!-- Contact model chosen by measurement (docs/benchmarks.md "Contact model"): the elliptic friction cone with
       impratio 10 holds a loaded foot where the soft pyramidal cone let it creep 21-50 mm during the push and
       landed the open-loop replay's feet up to 10 cm off; same speed on flat ground. -->
  <option timestep="0.005" integrator="implicitfast" cone="elliptic" impratio="10"/>

  <default>
    <joint armature="0.01" damping="0.01" frictionloss="0.2"/>
    <geom contype="1" conaffinity="0" condim="3" friction="1.0 0.005 0.0001" rgba="0.25 0.25 0.3 1"/>
    <general gaintype="fixed" biastype="affine" gainprm="20" biasprm="0 -20 -0.5"
             forcerange="-33.5 33.5" forcelimited="true"/>
    <default class="hip">
      <joint axis="1 0 0" range="-0.802851 0.802851"/>
    </default>
    <default class="thigh">
      <joint axis="0 1 0" range="-1.047198 4.188790"/>
      <geom type="box" size="0.017 0.01225 0.1" pos="0 0 -0.1"/>
    </default>
    <default class="calf">
      <joint axis="0 1 0" range="-2.696534 -0.916298"/>
      <geom type="box" size="0.008 0.008 0.1" pos="0 0 -0.1"/>
    </default>
    <default class="foot">
      <geom type="sphere" size="0.02" rgba="0.1 0.1 0.1 1"/>
    </default>
  </default>

  <worldbody>
    <body name="trunk" pos="0 0 0.27">
      <freejoint name="root"/>
      <inertial pos="0.012731 0.002186 0.000515" mass="4.713"
                fullinertia="0.01683993 0.056579028 0.064713601 8.3902e-5 5.97679e-4 2.5134e-5"/>
      <geom name="trunk" type="box" size="0.1335 0.097 0.057" rgba="0.6 0.6 0.65 1"/>
      <site name="imu" pos="0 0 0" size="0.01"/>
      <body name="imu_link" pos="0 0 0">
        <inertial pos="0 0 0" mass="0.001" diaginertia="1e-4 1e-4 1e-4"/>
      </body>

      <!-- FR -->
      <body name="FR_hip" pos="0.1805 -0.047 0">
        <inertial pos="-0.003311 -0.000635 3.1e-5" mass="0.696"
                  fullinertia="4.69246e-4 8.0749e-4 5.52929e-4 9.409e-6 -3.42e-7 4.66e-7"/>
        <joint name="FR_hip_joint" class="hip"/>
        <body name="FR_thigh" pos="0 -0.0838 0">
          <inertial pos="-0.003237 0.022327 -0.027326" mass="1.013"
                    fullinertia="5.529065e-3 5.139339e-3 1.367788e-3 -4.825e-6 3.43869e-4 -2.2448e-5"/>
          <joint name="FR_thigh_joint" class="thigh"/>
          <geom name="FR_thigh" class="thigh"/>
          <body name="FR_calf" pos="0 0 -0.2">
            <inertial pos="0.006435 0 -0.107388" mass="0.166"
                      fullinertia="2.997972e-3 3.014022e-3 3.2426e-5 0 -1.41163e-4 0"/>
            <joint name="FR_calf_joint" class="calf"/>
            <geom name="FR_calf" class="calf"/>
            <body name="FR_foot" pos="0 0 -0.2">
              <inertial pos="0 0 0" mass="0.06" diaginertia="9.6e-6 9.6e-6 9.6e-6"/>
              <geom name="FR_foot" class="foot"/>
              <site name="FR_foot" size="0.021"/>
            </body>
          </body>
        </body>
      </body>

      <!-- FL -->
      <body name="FL_hip" pos="0.1805 0.047 0">
        <inertial pos="-0.003311 0.000635 3.1e-5" mass="0.696"
                  fullinertia="4.69246e-4 8.0749e-4 5.52929e-4 -9.409e-6 -3.42e-7 -4.66e-7"/>
        <joint name="FL_hip_joint" class="hip"/>
        <body name="FL_thigh" pos="0 0.0838 0">
          <inertial pos="-0.003237 -0.022327 -0.027326" mass="1.013"
                    fullinertia="5.529065e-3 5.139339e-3 1.367788e-3 4.825e-6 3.43869e-4 2.2448e-5"/>
          <joint name="FL_thigh_joint" class="thigh"/>
          <geom name="FL_thigh" class="thigh"/>
          <body name="FL_calf" pos="0 0 -0.2">
            <inertial pos="0.006435 0 -0.107388" mass="0.166"
                      fullinertia="2.997972e-3 3.014022e-3 3.2426e-5 0 -1.41163e-4 0"/>
            <joint name="FL_calf_joint" class="calf"/>
            <geom name="FL_calf" class="calf"/>
            <body name="FL_foot" pos="0 0 -0.2">
              <inertial pos="0 0 0" mass="0.06" diaginertia="9.6e-6 9.6e-6 9.6e-6"/>
              <geom name="FL_foot" class="foot"/>
              <site name="FL_foot" size="0.021"/>
            </body>
          </body>
        </body>
      </body>

      <!-- RR -->
      <body name="RR_hip" pos="-0.1805 -0.047 0">
        <inertial pos="0.003311 -0.000635 3.1e-5" mass="0.696"
                  fullinertia="4.69246e-4 8.0749e-4 5.52929e-4 -9.409e-6 3.42e-7 4.66e-7"/>
        <joint name="RR_hip_joint" class="hip"/>
        <body name="RR_thigh" pos="0 -0.0838 0">
          <inertial pos="-0.003237 0.022327 -0.027326" mass="1.013"
                    fullinertia="5.529065e-3 5.139339e-3 1.367788e-3 -4.825e-6 3.43869e-4 -2.2448e-5"/>
          <joint name="RR_thigh_joint" class="thigh"/>
          <geom name="RR_thigh" class="thigh"/>
          <body name="RR_calf" pos="0 0 -0.2">
            <inertial pos="0.006435 0 -0.107388" mass="0.166"
                      fullinertia="2.997972e-3 3.014022e-3 3.2426e-5 0 -1.41163e-4 0"/>
            <joint name="RR_calf_joint" class="calf"/>
            <geom name="RR_calf" class="calf"/>
            <body name="RR_foot" pos="0 0 -0.2">
              <inertial pos="0 0 0" mass="0.06" diaginertia="9.6e-6 9.6e-6 9.6e-6"/>
              <geom name="RR_foot" class="foot"/>
              <site name="RR_foot" size="0.021"/>
            </body>
          </body>
        </body>
      </body>

      <!-- RL -->
      <body name="RL_hip" pos="-0.1805 0.047 0">
        <inertial pos="0.003311 0.000635 3.1e-5" mass="0.696"
                  fullinertia="4.69246e-4 8.0749e-4 5.52929e-4 9.409e-6 3.42e-7 -4.66e-7"/>
        <joint name="RL_hip_joint" class="hip"/>
        <body name="RL_thigh" pos="0 0.0838 0">
          <inertial pos="-0.003237 -0.022327 -0.027326" mass="1.013"
                    fullinertia="5.529065e-3 5.139339e-3 1.367788e-3 4.825e-6 3.43869e-4 2.2448e-5"/>
          <joint name="RL_thigh_joint" class="thigh"/>
          <geom name="RL_thigh" class="thigh"/>
          <body name="RL_calf" pos="0 0 -0.2">
            <inertial pos="0.006435 0 -0.107388" mass="0.166"
                      fullinertia="2.997972e-3 3.014022e-3 3.2426e-5 0 -1.41163e-4 0"/>
            <joint name="RL_calf_joint" class="calf"/>
            <geom name="RL_calf" class="calf"/>
            <body name="RL_foot" pos="0 0 -0.2">
              <inertial pos="0 0 0" mass="0.06" diaginertia="9.6e-6 9.6e-6 9.6e-6"/>
              <geom name="RL_foot" class="foot"/>
              <site name="RL_foot" size="0.021"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <general name="FR_hip" joint="FR_hip_joint"/>
    <general name="FR_thigh" joint="FR_thigh_joint"/>
    <general name="FR_calf" joint="FR_calf_joint"/>
    <general name="FL_hip" joint="FL_hip_joint"/>
    <general name="FL_thigh" joint="FL_thigh_joint"/>
    <general name="FL_calf" joint="FL_calf_joint"/>
    <general name="RR_hip" joint="RR_hip_joint"/>
    <general name="RR_thigh" joint="RR_thigh_joint"/>
    <general name="RR_calf" joint="RR_calf_joint"/>
    <general name="RL_hip" joint="RL_hip_joint"/>
    <general name="RL_thigh" joint="RL_thigh_joint"/>
    <general name="RL_calf" joint="RL_calf_joint"/>
  </actuator>

  <sensor>
    <framequat name="imu_quat" objtype="site" objname="imu"/>
    <gyro name="imu_gyro" site="imu"/>
    <velocimeter name="imu_vel" site="imu"/>
    <accelerometer name="imu_acc" site="imu"/>
    <contact name="FR_foot_contact" geom1="FR_foot" data="found force" reduce="netforce"/>
    <contact name="FL_foot_contact" geom1="FL_foot" data="found force" reduce="netforce"/>
    <contact name="RR_foot_contact" geom1="RR_foot" data="found force" reduce="netforce"/>
    <contact name="RL_foot_contact" geom1="RL_foot" data="found force" reduce="netforce"/>
    <contact name="trunk_contact" geom1="trunk" data="found"/>
    <contact name="FR_thigh_contact" geom1="FR_thigh" data="found"/>
    <contact name="FL_thigh_contact" geom1="FL_thigh" data="found"/>
    <contact name="RR_thigh_contact" geom1="RR_thigh" data="found"/>
    <contact name="RL_thigh_contact" geom1="RL_thigh" data="found"/>
    <contact name="FR_calf_contact" geom1="FR_calf" data="found"/>
    <contact name="FL_calf_contact" geom1="FL_calf" data="found"/>
    <contact name="RR_calf_contact" geom1="RR_calf" data="found"/>
    <contact name="RL_calf_contact" geom1="RL_calf" data="found"/>
  </sensor>

  <keyframe>
    <key name="home" qpos="0 0 0.27 1 0 0 0  0 0.896 -1.791  0 0.896 -1.791  0 0.896 -1.791  0 0.896 -1.791"
         ctrl="0 0.896 -1.791  0 0.896 -1.791  0 0.896 -1.791  0 0.896 -1.791"/>
  </keyframe>
</mujoco>
