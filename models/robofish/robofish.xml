<!--
  robofish: the five-link robotic carp of Koca et al., "Three-Dimensional Modeling of a
  Robotic Fish Based on Real Carp Locomotion", Appl. Sci. 2018, 8(2), 180.

  Frames: MuJoCo world z up; fish body frame x forward (nose), y port, z up. The package
  reports in the paper's NED frames (docs/model.md, "Frames and states"). Tail joint angle > 0 bends
  the tail toward starboard (-y here, +y in NED body axes).

  Fluid forces, one source per geom (docs/model.md, "MuJoCo mapping"):
    hull_*          MuJoCo's ellipsoid fluid model (drag, Kutta/Magnus lift, added-mass
                    velocity terms) + buoyancy from robofish_mj.hydro. By default the
                    callback evaluates that law itself (fluid.hull_forces) and MuJoCo's
                    fluid step is off while it is installed.
    fin             fluidshape="none": Lighthill reactive force + lift F_J (Eq. 3) and
                    buoyancy from robofish_mj.hydro.
    fluidhelper_*   tiny zero-coefficient ellipsoids so bodies without a hull geom do not
                    fall back to MuJoCo's inertia-box fluid model.

  Every number below is what robofish_mj.model.load() writes for the default parameters
  (robofish_mj/params.py); README.md beside this file says where each comes from.
-->
<mujoco model="robofish">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.001" integrator="implicitfast" density="1000" viscosity="0.0009" gravity="0 0 -9.81"/>

  <default>
    <default class="robofish">
      <geom contype="0" conaffinity="0" group="2"/>
      <site group="4" size="0.002" rgba="1 0 0 1"/>
      <default class="hull">
        <geom type="ellipsoid" fluidshape="ellipsoid" fluidcoef="0.1 0.25 1.5 0 0" material="scales"/>
      </default>
      <default class="fin">
        <geom type="box" fluidshape="none" material="fin"/>
      </default>
      <default class="fluidhelper">
        <geom type="sphere" size="0.0001" fluidshape="ellipsoid" fluidcoef="0 0 0 0 0" group="5" rgba="0 0 0 0"/>
      </default>
      <default class="tail_joint">
        <joint type="hinge" axis="0 0 1" damping="0.001" armature="1e-05" range="-1.0472 1.0472"/>
      </default>
      <default class="fin_joint">
        <joint type="hinge" axis="0 0 1" stiffness="0.05" damping="0.0001" armature="1e-07" range="-1.0472 1.0472"/>
      </default>
      <default class="ballast">
        <joint type="slide" damping="0"/>
        <geom type="sphere" size="0.006" fluidshape="none" material="ballast"/>
      </default>
      <default class="servo">
        <position kp="2" kv="0.02" forcerange="-0.15 0.15" ctrlrange="-1.0472 1.0472" group="1"/>
      </default>
      <default class="torque_motor">
        <motor ctrlrange="-0.15 0.15" group="2"/>
      </default>
      <default class="ballast_servo">
        <position kp="50" kv="1.26" group="3"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="scales" rgba="0.86 0.55 0.18 1" specular="0.4" shininess="0.5"/>
    <material name="fin" rgba="0.92 0.45 0.15 0.85" specular="0.2"/>
    <material name="ballast" rgba="0.35 0.35 0.4 1"/>
  </asset>

  <worldbody>
    <body name="head" childclass="robofish">
      <freejoint name="root"/>
      <inertial pos="0 0 -0.00266039" mass="0.0110866" diaginertia="3.37375e-06 6.78546e-06 4.13958e-06"/>
      <geom name="hull_head" class="hull" size="0.022 0.0133 0.0221"/>
      <site name="cb" pos="-0.0418265 0 0"/>
      <site name="nose" pos="0.022 0 0"/>
      <camera name="tracking" mode="trackcom" pos="0 -0.6 0.25" xyaxes="1 0 0 0 0.38 0.92"/>
      <body name="ballast_x" pos="0 0 -0.005">
        <joint name="ballast_x" class="ballast" axis="1 0 0" range="-0.015 0.015"/>
        <inertial pos="0 0 0" mass="0.008" diaginertia="1.152e-07 1.152e-07 1.152e-07"/>
        <geom name="ballast_x" class="ballast"/>
        <geom name="fluidhelper_ballast_x" class="fluidhelper"/>
      </body>
      <body name="ballast_y" pos="0 0 -0.005">
        <joint name="ballast_y" class="ballast" axis="0 -1 0" range="-0.012 0.012"/>
        <inertial pos="0 0 0" mass="0.008" diaginertia="1.152e-07 1.152e-07 1.152e-07"/>
        <geom name="ballast_y" class="ballast"/>
        <geom name="fluidhelper_ballast_y" class="fluidhelper"/>
      </body>
      <body name="link2" pos="-0.022 0 0">
        <joint name="joint2" class="tail_joint"/>
        <inertial pos="-0.0215 0 -0.00266039" mass="0.0399286" diaginertia="8.02987e-06 1.20605e-05 6.15232e-06"/>
        <geom name="hull_link2" class="hull" pos="-0.0215 0 0" size="0.0215 0.0163 0.0272"/>
        <body name="link3" pos="-0.043 0 0">
          <joint name="joint3" class="tail_joint"/>
          <inertial pos="-0.02 0 -0.00266039" mass="0.0150042" diaginertia="1.43144e-06 3.18893e-06 2.00057e-06"/>
          <geom name="hull_link3" class="hull" pos="-0.02 0 0" size="0.02 0.009 0.0199"/>
          <body name="link4" pos="-0.04 0 0">
            <joint name="joint4" class="tail_joint"/>
            <inertial pos="-0.005 0 -0.00266039" mass="0.0014933" diaginertia="7.80729e-08 8.41974e-08 1.24442e-08"/>
            <geom name="hull_link4" class="hull" pos="-0.005 0 0" size="0.005 0.0046 0.0155"/>
            <body name="fin" pos="-0.01 0 0">
              <joint name="fin" class="fin_joint"/>
              <inertial pos="-0.0315 0 0" mass="0.003024" diaginertia="9.07361e-07 1.90739e-06 1.00035e-06"/>
              <geom name="fin" class="fin" pos="-0.0315 0 0" size="0.0315 0.0004 0.03"/>
              <geom name="fluidhelper_fin" class="fluidhelper"/>
              <site name="fin_centre" pos="-0.0315 0 0"/>
              <site name="fin_te" pos="-0.063 0 0"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="servo2" class="servo" joint="joint2"/>
    <position name="servo3" class="servo" joint="joint3"/>
    <position name="servo4" class="servo" joint="joint4"/>
    <motor name="motor2" class="torque_motor" joint="joint2"/>
    <motor name="motor3" class="torque_motor" joint="joint3"/>
    <motor name="motor4" class="torque_motor" joint="joint4"/>
    <position name="ballast_x" class="ballast_servo" joint="ballast_x" ctrlrange="-0.015 0.015"/>
    <position name="ballast_y" class="ballast_servo" joint="ballast_y" ctrlrange="-0.012 0.012"/>
  </actuator>

  <sensor>
    <framepos name="cb_pos" objtype="site" objname="cb"/>
    <framequat name="head_quat" objtype="body" objname="head"/>
    <velocimeter name="head_vel" site="cb"/>
    <gyro name="head_gyro" site="cb"/>
    <framepos name="tail_tip" objtype="site" objname="fin_te"/>
  </sensor>

  <keyframe>
    <key name="rest" qpos="0 0 0 1 0 0 0 0 0 0 0 0 0" ctrl="0 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
