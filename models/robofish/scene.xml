<!--
  Water scene for robofish: the fish, an underwater look (fog/haze), a sandy floor 4 m down (below
  P1's 3 m and P2's 1.28 m), a light from above and cameras. The fish starts at the world origin
  (depth 0 = reference depth). robofish_mj.model.load() adds the carp skin (robofish_mj/skin.py)
  and fills the sand texture with generated ripples.
  Rendering (robofish_mj.render): fog is a scene flag MuJoCo leaves off, so FrameRenderer turns it
  on; fog distances are in units of statistic/extent (1 m). Costs on CPU llvmpipe, 640x480 (run
  benchmarks/frame_time.py): no shadows or MSAA (quality below). With fog on, FrameRenderer does not
  draw the skybox (a full-frame cube-map pass, ~1/3 of a frame, seen only through the fog) but a
  fog-coloured backdrop above the floor, and minifies the sand without mipmaps; the frame is
  the same within 7/255. The floor reaches 60 m each way so that, beyond the fog's end, it meets the backdrop
  wherever P1 and P2 take the camera (P1 ends 23 m out); its render grid is 2 m (size[2]; the grid
  does not change the frame's time, 0.1 m cost ~2x).
-->
<mujoco model="robofish scene">
  <include file="robofish.xml"/>

  <statistic center="0 0 -0.3" extent="1.0" meansize="0.02"/>

  <visual>
    <headlight diffuse="0.45 0.5 0.55" ambient="0.25 0.3 0.33" specular="0 0 0"/>
    <rgba haze="0.14 0.38 0.48 1" fog="0.11 0.33 0.43 1"/>
    <map fogstart="1" fogend="10" znear="0.005" zfar="30" haze="0.6"/>
    <quality shadowsize="0" offsamples="0"/>
    <global azimuth="120" elevation="-20" offwidth="640" offheight="480"/>
  </visual>

  <asset>
    <texture name="water_sky" type="skybox" builtin="gradient" rgb1="0.2 0.45 0.55" rgb2="0.02 0.08 0.15" width="256" height="256"/>
    <!-- sand: robofish_mj.skin fills this texture with generated ripples and grain at load time
         (no image file); the plain grains below are what robofish.xml alone or skin=False shows -->
    <texture name="sand" type="2d" builtin="flat" mark="random" random="0.3" rgb1="0.62 0.56 0.42"
             markrgb="0.5 0.45 0.34" width="64" height="64"/>
    <material name="seabed" texture="sand" texrepeat="48 48" reflectance="0"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 4" dir="0 0 -1" directional="true" diffuse="0.8 0.85 0.8" specular="0.3 0.3 0.3"
           castshadow="false"/>
    <geom name="floor" type="plane" pos="0 0 -4" size="60 60 2" material="seabed" contype="0" conaffinity="0" group="0"/>
    <camera name="overview" pos="0 -6 1.0" xyaxes="1 0 0 0 0.3 1" fovy="60"/>
    <!-- follows the fish's COM (a world camera's subtree is the whole model) from 1.2 m above -->
    <camera name="top" mode="trackcom" pos="0 0 1.2" xyaxes="1 0 0 0 1 0" fovy="60"/>
    <!-- follows the fish's COM from behind-port-above (0.4 m back, 0.4 m to port, 0.35 m up) -->
    <camera name="chase" mode="trackcom" pos="-0.4 0.4 0.35" xyaxes="-1 -1 0 0.35 -0.35 0.8" fovy="45"/>
    <!-- close three-quarter view of the fish from front-starboard and above (0.4 m away): stills, slides -->
    <camera name="portrait" mode="trackcom" pos="0.16 -0.30 0.14" xyaxes="0.806 0.591 0 -0.215 0.293 0.932" fovy="45"/>
    <!-- for path tracking (P1, P2): follows the fish's COM from 0.95 m back-port and 0.85 m up, so the
         fish (about 80 px long at 640x480) and a few metres of path and trail around it are in view -->
    <camera name="path" mode="trackcom" pos="-0.64 0.675 0.85" xyaxes="-0.726 -0.688 0 0.465 -0.491 0.737" fovy="50"/>
  </worldbody>
</mujoco>
