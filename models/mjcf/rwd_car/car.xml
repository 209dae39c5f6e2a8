<!--
  Rear-wheel-drive electric sedan for drift-testbed (see README.md in this folder for
  the derivation of every number). Whole-vehicle mass, yaw inertia and CoG position
  (counting the wheels) follow Table I of Cortese et al.; everything else is a
  documented choice for a mid-size EV sedan. The chassis frame origin IS the
  whole-vehicle centre of gravity at static ride height.
  Needs MuJoCo >= 3.3 (fixed-tendon armature, position-actuator timeconst); tested on 4.0.1.
-->
<mujoco model="rwd_car">
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>

  <!-- 1 kHz as in the paper; implicitfast treats the suspension and steering-servo
       damping implicitly so the stiff corners stay stable at this step. Elliptic cone:
       friction-circle coupling of longitudinal and lateral tyre force. impratio 1 (not
       10): the friction regulariser then lets a driven wheel creep in proportion to its
       force (peak at slip ratio ~0.04) instead of sticking up to mu F_z and then spinning
       away (docs/plants/mujoco.md). -->
  <option timestep="0.001" integrator="implicitfast" cone="elliptic" impratio="1"/>

  <custom>
    <!-- Calibrated tyre (docs/plants/mujoco.md): before every step the plant wrapper
         (drift_testbed/plants/mujoco/tyre.py) sets each tyre pair's friction damping to
         b = K_axle / max(|v_x|, tyre_min_speed, |v_slip| / tyre_max_slip), so the axle
         cornering stiffness is the constant C_axle (Table I) instead of growing with speed.
         K (m/s^2) from `python -m drift_testbed.plants.mujoco.calibrate`. -->
    <numeric name="tyre_k_front" data="400.5"/>
    <numeric name="tyre_k_rear" data="472.7"/>
    <!-- below 2 m/s the damping stops growing (b <= K / 2): a car at rest is not stiffer
         than one rolling at walking pace -->
    <numeric name="tyre_min_speed" data="2.0"/>
    <!-- slip (|v_slip| / |v_x|) above which b falls as 1 / |v_slip|: the tyre is saturated
         there (peak at ~0.07 rad), and capping b |v_slip| keeps a spinning wheel from
         bouncing off the road (docs/plants/mujoco.md, chatter) -->
    <numeric name="tyre_max_slip" data="0.3"/>
  </custom>

  <default>
    <default class="rwd_car">
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <default class="collision">
        <!-- contype 0 / conaffinity 1: car geoms touch the floor (contype 1) but never
             each other, so tyres cannot rub on the body they hang from. -->
        <geom contype="0" conaffinity="1" group="3" density="0" rgba="0.5 0.5 0.5 0.3"/>
        <default class="tyre">
          <!-- A sphere gives exactly one contact on a plane (cylinders give two at the
               edges and ellipsoids several in MuJoCo >= 3), so one force per tyre.
               contype/conaffinity 0: the tyre-road contact is an explicit <pair> (see
               scene.xml), because only pairs accept solreffriction. -->
          <geom type="sphere" size="0.33" contype="0" conaffinity="0"/>
        </default>
      </default>
      <default class="suspension">
        <!-- Vertical slider per corner; springref puts static equilibrium at qpos 0
             (design ride height) so the home keyframe starts settled. Bump stops at
             +/- 0.1 m. -->
        <joint type="slide" axis="0 0 1" range="-0.1 0.1" armature="0.1"/>
        <default class="suspension_front">
          <joint stiffness="45000" springref="-0.0986188" damping="3000"/>
        </default>
        <default class="suspension_rear">
          <joint stiffness="50000" springref="-0.0855668" damping="3200"/>
        </default>
      </default>
      <default class="steer">
        <!-- Vertical kingpin through the wheel centre: zero caster and scrub, so road
             forces put no torque on the steering (steer-by-wire holds the angle).
             A stiff, critically damped servo behind a first-order filter: the filter
             time constant sets the steering bandwidth (10 Hz default). -->
        <joint type="hinge" axis="0 0 1" range="-0.6 0.6" armature="0.05" damping="1"/>
        <position kp="20000" kv="250" timeconst="0.0159155" ctrlrange="-0.6 0.6"/>
      </default>
      <default class="spin">
        <joint type="hinge" axis="0 1 0"/>
      </default>
      <default class="motor">
        <!-- gear = reduction 9.0: ctrl is motor torque (N m), the tendon carries
             9 x that and the open differential splits it equally. -->
        <motor gear="9" ctrlrange="-400 400"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="paint" rgba="0.75 0.1 0.1 1"/>
    <material name="glass" rgba="0.2 0.3 0.4 0.8"/>
    <material name="rubber" rgba="0.1 0.1 0.1 1"/>
    <material name="rim" rgba="0.7 0.7 0.72 1"/>
  </asset>

  <worldbody>
    <body name="chassis" pos="0 0 0.5" childclass="rwd_car">
      <freejoint name="chassis_free"/>
      <!-- sprung mass 1777 kg; CoG offset so that the WHOLE car (with four 40 kg
           unsprung corners) has its CoG at the body origin. -->
      <inertial pos="0.0020709 0 0.0153067" mass="1777" diaginertia="500 1000 880.9037"/>
      <site name="cog" pos="0 0 0" size="0.05" rgba="1 1 0 1" group="1"/>
      <camera name="chase" mode="trackcom" pos="-9 0 3" xyaxes="0 -1 0 0.3 0 1"/>
      <geom name="body_lower" class="visual" type="box" size="2.35 0.9 0.35" pos="0 0 0"
            material="paint"/>
      <geom name="body_cabin" class="visual" type="box" size="1.3 0.75 0.3" pos="-0.3 0 0.64"
            material="glass"/>
      <geom name="body_collision" class="collision" type="box" size="2.35 0.9 0.3"
            pos="0 0 0.05"/>

      <body name="fl_upright" pos="1.347 0.8 -0.17">
        <joint name="fl_suspension" class="suspension_front"/>
        <inertial pos="0 0 0" mass="10" diaginertia="0.1 0.1 0.1"/>
        <body name="fl_knuckle">
          <joint name="fl_steer" class="steer"/>
          <inertial pos="0 0 0" mass="5" diaginertia="0.05 0.05 0.05"/>
          <site name="fl_hub" size="0.03" group="1"/>
          <body name="fl_wheel">
            <joint name="fl_spin" class="spin"/>
            <inertial pos="0 0 0" mass="25" diaginertia="0.7 1.2 0.7"/>
            <geom name="fl_tyre" class="tyre"/>
            <geom name="fl_tyre_visual" class="visual" type="cylinder" size="0.33 0.11"
                  zaxis="0 1 0" material="rubber"/>
            <geom name="fl_rim_visual" class="visual" type="box" size="0.22 0.115 0.03"
                  material="rim"/>
          </body>
        </body>
      </body>

      <body name="fr_upright" pos="1.347 -0.8 -0.17">
        <joint name="fr_suspension" class="suspension_front"/>
        <inertial pos="0 0 0" mass="10" diaginertia="0.1 0.1 0.1"/>
        <body name="fr_knuckle">
          <joint name="fr_steer" class="steer"/>
          <inertial pos="0 0 0" mass="5" diaginertia="0.05 0.05 0.05"/>
          <site name="fr_hub" size="0.03" group="1"/>
          <body name="fr_wheel">
            <joint name="fr_spin" class="spin"/>
            <inertial pos="0 0 0" mass="25" diaginertia="0.7 1.2 0.7"/>
            <geom name="fr_tyre" class="tyre"/>
            <geom name="fr_tyre_visual" class="visual" type="cylinder" size="0.33 0.11"
                  zaxis="0 1 0" material="rubber"/>
            <geom name="fr_rim_visual" class="visual" type="box" size="0.22 0.115 0.03"
                  material="rim"/>
          </body>
        </body>
      </body>

      <body name="rl_upright" pos="-1.393 0.8 -0.17">
        <joint name="rl_suspension" class="suspension_rear"/>
        <inertial pos="0 0 0" mass="15" diaginertia="0.1 0.1 0.1"/>
        <site name="rl_hub" size="0.03" group="1"/>
        <body name="rl_wheel">
          <joint name="rl_spin" class="spin"/>
          <inertial pos="0 0 0" mass="25" diaginertia="0.7 1.2 0.7"/>
          <geom name="rl_tyre" class="tyre"/>
          <geom name="rl_tyre_visual" class="visual" type="cylinder" size="0.33 0.11"
                zaxis="0 1 0" material="rubber"/>
          <geom name="rl_rim_visual" class="visual" type="box" size="0.22 0.115 0.03"
                material="rim"/>
        </body>
      </body>

      <body name="rr_upright" pos="-1.393 -0.8 -0.17">
        <joint name="rr_suspension" class="suspension_rear"/>
        <inertial pos="0 0 0" mass="15" diaginertia="0.1 0.1 0.1"/>
        <site name="rr_hub" size="0.03" group="1"/>
        <body name="rr_wheel">
          <joint name="rr_spin" class="spin"/>
          <inertial pos="0 0 0" mass="25" diaginertia="0.7 1.2 0.7"/>
          <geom name="rr_tyre" class="tyre"/>
          <geom name="rr_tyre_visual" class="visual" type="cylinder" size="0.33 0.11"
                zaxis="0 1 0" material="rubber"/>
          <geom name="rr_rim_visual" class="visual" type="box" size="0.22 0.115 0.03"
                material="rim"/>
        </body>
      </body>
    </body>
  </worldbody>

  <tendon>
    <!-- Open differential: tendon length is the mean rear-wheel angle, so a force F on
         it puts F/2 on each wheel (equal split) and its velocity is the carrier speed.
         armature = motor rotor inertia 0.03 kg m^2 x gear^2 (reflected to the carrier). -->
    <fixed name="rear_diff" armature="2.43">
      <joint joint="rl_spin" coef="0.5"/>
      <joint joint="rr_spin" coef="0.5"/>
    </fixed>
  </tendon>

  <actuator>
    <position name="fl_steer" joint="fl_steer" class="steer"/>
    <position name="fr_steer" joint="fr_steer" class="steer"/>
    <motor name="motor" tendon="rear_diff" class="motor"/>
  </actuator>

  <sensor>
    <velocimeter name="cog_velocity" site="cog"/>
    <gyro name="cog_gyro" site="cog"/>
    <framequat name="cog_orientation" objtype="site" objname="cog"/>
    <framepos name="cog_position" objtype="site" objname="cog"/>
    <accelerometer name="cog_accelerometer" site="cog"/>
    <jointvel name="fl_spin_rate" joint="fl_spin"/>
    <jointvel name="fr_spin_rate" joint="fr_spin"/>
    <jointvel name="rl_spin_rate" joint="rl_spin"/>
    <jointvel name="rr_spin_rate" joint="rr_spin"/>
    <jointpos name="fl_steer_angle" joint="fl_steer"/>
    <jointpos name="fr_steer_angle" joint="fr_steer"/>
    <actuatorfrc name="motor_torque" actuator="motor"/>
    <!-- read by the plant wrapper each step: hub velocity in the wheel frame (the front
         hub sites steer with the knuckle) for the tyre schedule, and whether each tyre
         touched the road (contact coverage) -->
    <velocimeter name="fl_hub_velocity" site="fl_hub"/>
    <velocimeter name="fr_hub_velocity" site="fr_hub"/>
    <velocimeter name="rl_hub_velocity" site="rl_hub"/>
    <velocimeter name="rr_hub_velocity" site="rr_hub"/>
    <contact name="fl_tyre_contact" geom1="fl_tyre" data="found" num="1"/>
    <contact name="fr_tyre_contact" geom1="fr_tyre" data="found" num="1"/>
    <contact name="rl_tyre_contact" geom1="rl_tyre" data="found" num="1"/>
    <contact name="rr_tyre_contact" geom1="rr_tyre" data="found" num="1"/>
  </sensor>

  <keyframe>
    <!-- free joint (x y z qw qx qy qz), then per corner suspension [steer] spin in
         tree order: fl, fr, rl, rr. act: the two steering filters. -->
    <key name="home" qpos="0 0 0.5 1 0 0 0  0 0 0  0 0 0  0 0  0 0" act="0 0"/>
  </keyframe>
</mujoco>
