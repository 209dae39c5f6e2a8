<mujoco model="rwd_car scene">
  <include file="car.xml"/>

  <statistic center="0 0 0.5" extent="6"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="150" elevation="-20" offwidth="1280" offheight="720"/>
  </visual>

  <asset>
    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0"
             width="512" height="3072"/>
    <texture name="grid" type="2d" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
             rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0.1"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 50" dir="0 0 -1" directional="true"/>
    <!-- Infinite flat asphalt (size 0 0 = unbounded); friction 1 matches the tyres, the
         tyre geoms have priority so theirs is the one used anyway. -->
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" friction="1 0.005 0.0001"
          contype="1" conaffinity="1"/>
  </worldbody>

  <contact>
    <!-- Tyre-road contacts. condim 3: sliding friction only (the paper's model has no
         rolling resistance or self-aligning torque either). Elliptic cone + impratio 10
         (car.xml) against stick creep. MuJoCo's friction constraint asks the contact
         slip velocity to decay at rate b (a_ref = -b v_slip): that makes it a tyre with
         relaxation length V / b. solreffriction "-0 -30" (direct form: no stiffness,
         damping b = 30/s) gives 0.67 m at 20 m/s, a passenger-tyre value; the default
         (b = 2/timeconst ~ 105/s, 0.2 m) makes sliding tyres hop more (the convex-cone
         artefact, see README), much lower b makes the car drive on ice. -->
    <pair name="fl_road" geom1="fl_tyre" geom2="floor" condim="3" friction="1 1 0.005 0.0001 0.0001"
          solref="0.02 1" solimp="0.9 0.95 0.001 0.5 2" solreffriction="-0 -30"/>
    <pair name="fr_road" geom1="fr_tyre" geom2="floor" condim="3" friction="1 1 0.005 0.0001 0.0001"
          solref="0.02 1" solimp="0.9 0.95 0.001 0.5 2" solreffriction="-0 -30"/>
    <pair name="rl_road" geom1="rl_tyre" geom2="floor" condim="3" friction="1 1 0.005 0.0001 0.0001"
          solref="0.02 1" solimp="0.9 0.95 0.001 0.5 2" solreffriction="-0 -30"/>
    <pair name="rr_road" geom1="rr_tyre" geom2="floor" condim="3" friction="1 1 0.005 0.0001 0.0001"
          solref="0.02 1" solimp="0.9 0.95 0.001 0.5 2" solreffriction="-0 -30"/>
  </contact>
</mujoco>
