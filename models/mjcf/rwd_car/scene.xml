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
         (car.xml) against stick creep. solreffriction "-0 -0.3" (direct form: no
         stiffness, damping 0.3/s) replaces the default friction reference damping
         (2/timeconst ~ 100/s): with the default, a sliding tyre's friction residual pushes
         the contact open (the convex-cone artefact) and a drifting wheel hops off the road
         on most steps; with 0.3/s it stays down and the lateral force grows with slip
         (effective axle cornering stiffness ~ 0.3 MN/rad at 20 m/s, see README). -->
    <pair name="fl_road" geom1="fl_tyre" geom2="floor" condim="3" friction="1 1 0.005 0.0001 0.0001"
          solref="0.02 1" solimp="0.9 0.95 0.001 0.5 2" solreffriction="-0 -0.3"/>
    <pair name="fr_road" geom1="fr_tyre" geom2="floor" condim="3" friction="1 1 0.005 0.0001 0.0001"
          solref="0.02 1" solimp="0.9 0.95 0.001 0.5 2" solreffriction="-0 -0.3"/>
    <pair name="rl_road" geom1="rl_tyre" geom2="floor" condim="3" friction="1 1 0.005 0.0001 0.0001"
          solref="0.02 1" solimp="0.9 0.95 0.001 0.5 2" solreffriction="-0 -0.3"/>
    <pair name="rr_road" geom1="rr_tyre" geom2="floor" condim="3" friction="1 1 0.005 0.0001 0.0001"
          solref="0.02 1" solimp="0.9 0.95 0.001 0.5 2" solreffriction="-0 -0.3"/>
  </contact>
</mujoco>
