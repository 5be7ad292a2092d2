<!-- A vertical hopper for xbridge_ros (docs/hopping.md): a mass on a prismatic leg, one
     extensor muscle-tendon unit (MTU) across the leg, a foot on a ground plane.
     SI units (m, kg, s, N). The names below are the interface xbridge_ros.body.hopper reads:
       joint  hop_z   vertical slide of the torso (the body's height)
       joint  leg     leg extension q, m (positive: the foot moves away from the torso)
       tendon mtu     fixed tendon, length = -moment_arm * q (an extensor: extending the
                      leg shortens the MTU); MTU length = mtu_rest_length_m + tendon length
       actuator muscle  motor on the tendon; the muscle's tension F (N) is applied as ctrl = -F
       geom   floor, foot   the ground contact pair (floor on a mocap body: its height moves)
       numeric mtu_rest_length_m   MTU length at q = 0, m (must equal the muscle's rest length)
-->
<mujoco model="xbridge_hopper">
  <option timestep="0.001" gravity="0 0 -9.81" integrator="Euler"/>
  <custom>
    <numeric name="mtu_rest_length_m" data="0.116"/>
  </custom>
  <worldbody>
    <!-- the floor sits on a mocap body so that its height can be stepped at run time -->
    <body name="ground" mocap="true" pos="0 0 0">
      <geom name="floor" type="plane" size="2 2 0.1" rgba="0.8 0.8 0.8 1"/>
    </body>
    <body name="torso" pos="0 0 0.30">
      <joint name="hop_z" type="slide" axis="0 0 1"/>
      <geom name="torso" type="box" size="0.05 0.05 0.03" mass="1.0"
            contype="0" conaffinity="0" rgba="0.2 0.4 0.8 1"/>
      <body name="foot" pos="0 0 -0.25">
        <!-- hard stop at full extension (0.02 m) and at deep flexion; a weak spring returns
             the leg to q = 0 in flight -->
        <joint name="leg" type="slide" axis="0 0 -1" limited="true" range="-0.08 0.02"
               stiffness="20" damping="2"/>
        <geom name="foot" type="sphere" size="0.02" mass="0.1" rgba="0.8 0.3 0.2 1"/>
      </body>
    </body>
  </worldbody>
  <tendon>
    <fixed name="mtu">
      <joint joint="leg" coef="-0.1"/>
    </fixed>
  </tendon>
  <actuator>
    <motor name="muscle" tendon="mtu" gear="1" ctrllimited="false"/>
  </actuator>
</mujoco>
