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
    <!-- Tyre-road contacts (docs/plants/mujoco.md derives every number). condim 3: sliding
         friction only (the paper's model has no rolling resistance or self-aligning torque
         either). MuJoCo's friction constraint asks the contact slip velocity to decay at a
         rate b / dmax (direct-form solreffriction "-0 -b"), which makes the cornering
         stiffness grow in proportion to speed for a fixed b. The plant wrapper therefore
         rewrites b before every step as K / max(|v_x|, 2 m/s, |v_slip| / 0.3) (K per axle
         and the two limits in car.xml <custom>); the value written here is that schedule
         at 2 m/s and below, i.e. what a viewer without the wrapper gets.
         solimp dmin 0.01 (default 0.9): a sliding contact gets a separating acceleration
         of about mu b v_slip / dmax from the friction cone, and with the default dmin it
         left the road on most steps of a drift; with a soft start of the impedance it stays
         in contact (100 % of steps through paper-drift). solref 0.005 s: static penetration
         0.63 mm, where the impedance is on the rising part of the solimp curve (d ~ 0.7),
         so the friction regulariser lets a driven wheel creep (peak at slip ratio 0.05;
         with 0.02 s, d = 0.95 and the peak is at 0.017). -->
    <pair name="fl_road" geom1="fl_tyre" geom2="floor" condim="3" friction="1 1 0.005 0.0001 0.0001"
          solref="0.005 1" solimp="0.01 0.95 0.001 0.5 2" solreffriction="-0 -200"/>
    <pair name="fr_road" geom1="fr_tyre" geom2="floor" condim="3" friction="1 1 0.005 0.0001 0.0001"
          solref="0.005 1" solimp="0.01 0.95 0.001 0.5 2" solreffriction="-0 -200"/>
    <pair name="rl_road" geom1="rl_tyre" geom2="floor" condim="3" friction="1 1 0.005 0.0001 0.0001"
          solref="0.005 1" solimp="0.01 0.95 0.001 0.5 2" solreffriction="-0 -236"/>
    <pair name="rr_road" geom1="rr_tyre" geom2="floor" condim="3" friction="1 1 0.005 0.0001 0.0001"
          solref="0.005 1" solimp="0.01 0.95 0.001 0.5 2" solreffriction="-0 -236"/>
  </contact>
</mujoco>
