<!--
  GE A4 SCARA (joints R R P R, vertical axes) for the calbench virtual lab.

  Frames follow calib's shape/pair convention (docs/design.md): the world frame is the
  CMA frame; body linkI sits at S_I = Trans(a, b, c) Rz(alpha) Ry(beta) Rx(gamma)
  relative to its parent (eulerseq "zyx" is intrinsic: Rz Ry Rx), with its joint
  jointI at the body origin along local z; qpos_I is the joint variable theta_I.
  Body "ee" is slot n + 1 = 5 (the coordinate reference device, CRD). The values
  below are the nominal geometry of thesis Table 2.2 in metres and radians;
  bench.mjcf.build_spec overwrites body frames and site positions with any
  parameter set. Joint ranges are bench.a4.A4_JOINT_LIMITS (ranges of theta).

  Masses and inertias are plausible, not measured: upper arm (aluminium casting)
  12 kg, lower arm 8 kg, quill 2 kg, wrist/flange 1 kg, CRD 0.35 kg; inertias of
  boxes / cylinders of the drawn size about principal axes along the body axes.
  Geoms are for display only (contype = conaffinity = 0): no contacts.
  Joint armature is the reflected inertia of motor and gearing (100:1 harmonic
  drives: rotor about 5e-5 kg m^2 times 100^2; the quill's screw as 4 kg):
  it sits on the servo side of a drive's windup compliance (bench.compliance).
-->
<mujoco model="GE A4">
  <compiler angle="radian" eulerseq="zyx" autolimits="true"/>
  <option timestep="0.0005" gravity="0 0 -9.81"/>

  <default>
    <geom contype="0" conaffinity="0" rgba="0.70 0.72 0.75 1"/>
    <site size="0.002" rgba="1 0.2 0.2 1"/>
    <default class="ball">
      <geom type="sphere" size="0.00635" rgba="0.85 0.85 0.9 1"/>
    </default>
    <default class="rod">
      <geom type="cylinder" size="0.0015875" rgba="0.3 0.3 0.3 1"/>
    </default>
  </default>

  <worldbody>
    <light name="top" pos="0 0 2" dir="0 0 -1" directional="true"/>

    <!-- static pedestal, its frame at S1 (joint 1 axis, below link 1) -->
    <body name="base" pos="0.383032 -0.2159 0.267716">
      <geom name="pedestal" type="cylinder" fromto="0 0 -0.267716 0 0 -0.03" size="0.1"
            rgba="0.35 0.38 0.42 1"/>
      <geom name="shoulder_housing" type="cylinder" fromto="0 0 -0.03 0 0 -0.005" size="0.07"
            rgba="0.35 0.38 0.42 1"/>
    </body>

    <!-- S1: a1 15.080, b1 -8.500, c1 10.540 in -->
    <body name="link1" pos="0.383032 -0.2159 0.267716" euler="0 0 0">
      <joint name="joint1" armature="0.5" type="hinge" axis="0 0 1" range="-0.5235987755982988 3.839724354387525"/>
      <inertial pos="0 0.18 0" mass="12" diaginertia="0.2125 0.0244 0.2169"/>
      <geom name="upper_arm" type="capsule" fromto="0 0 0 0 0.40005 0" size="0.055"/>
      <geom name="elbow_hub" type="cylinder" fromto="0 0.40005 -0.1 0 0.40005 0.02" size="0.05"/>

      <!-- S2: b2 15.750 in (upper arm) -->
      <body name="link2" pos="0 0.40005 0" euler="0 0 0">
        <joint name="joint2" armature="0.3" type="hinge" axis="0 0 1" range="-2.530727415391778 2.530727415391778"/>
        <inertial pos="0 0.14 -0.1" mass="8" diaginertia="0.0907 0.0109 0.0931"/>
        <geom name="lower_arm" type="capsule" fromto="0 0 -0.1 0 0.299974 -0.1" size="0.045"/>
        <geom name="quill_housing" type="cylinder" fromto="0 0.299974 -0.15 0 0.299974 -0.05"
              size="0.035"/>

        <!-- S3: b3 11.810 in (lower arm); the quill slides along z -->
        <body name="link3" pos="0 0.299974 0" euler="0 0 0">
          <joint name="joint3" armature="4" type="slide" axis="0 0 1" range="0.00635 0.15875"/>
          <inertial pos="0 0 -0.105" mass="2" diaginertia="0.0141 0.0141 0.000161"/>
          <geom name="quill" type="capsule" fromto="0 0 -0.25 0 0 0.0381" size="0.0127"
                rgba="0.8 0.8 0.82 1"/>

          <!-- S4: c4 1.500 in; wrist roll -->
          <body name="link4" pos="0 0 0.0381" euler="0 0 0">
            <joint name="joint4" armature="0.03" type="hinge" axis="0 0 1" range="0.3490658503988659 6.632251157578453"/>
            <inertial pos="0 0 0.03" mass="1" diaginertia="0.0007 0.0007 0.0008"/>
            <geom name="flange" type="cylinder" fromto="0 0 0 0 0 0.06" size="0.04"/>
            <geom name="crd_post" type="capsule" fromto="0 0 0.06 0.022225 -0.003175 0.0762"
                  size="0.01"/>

            <!-- S5: a5 0.875, b5 -0.125, c5 3.000 in, alpha5 171 deg, gamma5 90 deg -->
            <body name="ee" pos="0.022225 -0.003175 0.0762" euler="2.9845130209103035 0 1.5707963267948966">
              <inertial pos="0 0 -0.002" mass="0.35" diaginertia="0.000509 0.000509 0.001016"/>
              <!-- CRD base plate, 3 in radius, 1/4 in thick, top face at z = 0 -->
              <geom name="crd_plate" type="cylinder" pos="0 0 -0.003175" size="0.0762 0.003175"
                    rgba="0.55 0.6 0.65 1"/>
              <!-- three 1/2 in balls, 2.5 in from the axis, 120 deg apart, at 1.0/1.5/2.0 in -->
              <geom name="rod1" class="rod" fromto="0.0635 0 0 0.0635 0 0.01905"/>
              <geom name="ball1" class="ball" pos="0.0635 0 0.0254"/>
              <site name="ball1" pos="0.0635 0 0.0254"/>
              <geom name="rod2" class="rod"
                    fromto="-0.03175 0.05499261314031186 0 -0.03175 0.05499261314031186 0.03175"/>
              <geom name="ball2" class="ball" pos="-0.03175 0.05499261314031186 0.0381"/>
              <site name="ball2" pos="-0.03175 0.05499261314031186 0.0381"/>
              <geom name="rod3" class="rod"
                    fromto="-0.03175 -0.05499261314031186 0 -0.03175 -0.05499261314031186 0.04445"/>
              <geom name="ball3" class="ball" pos="-0.03175 -0.05499261314031186 0.0508"/>
              <site name="ball3" pos="-0.03175 -0.05499261314031186 0.0508"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <keyframe>
    <!-- theta = 90 deg, -90 deg, 3.25 in, 200 deg: inside every joint range -->
    <key name="home" qpos="1.5707963267948966 -1.5707963267948966 0.08255 3.490658503988659"/>
  </keyframe>
</mujoco>
