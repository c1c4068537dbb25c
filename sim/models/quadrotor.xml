<!-- The paper's quadrotor (DESIGN.md, quad_params.hpp): one rigid body on a free
     joint. Rotor thrust kt w^2 and drag torque kd w^2 are applied by QuadPlant as
     xfrc_applied each step, so there are no actuators here. Body frame FLU;
     rotors in the X layout at arm 0.159 m (0.159 / sqrt(2) = 0.112430 per axis).
     The hub and arms collide with the ground plane (and nothing else), so a
     vehicle whose motors stop lands instead of falling through the floor.
     QuadPlant overrides timestep, mass and inertia from its configuration.
     Physics only, what every run loads: no textures (the floor and sky of
     nmpcm-rig render are quadrotor_scene.xml's, which includes this file; the
     ground here is in geom group 3, which the render does not draw), a small
     MuJoCo stack (nstack, in mjtNum): a resting vehicle uses about 300 of it, a
     tumbling crash 374, the default would be 1.28 M (10 MB); and constraint and
     contact buffers for this one vehicle on a plane (njmax rows, nconmax
     contacts): a tumbling crash has at most 8 contacts and 32 rows; MuJoCo's
     defaults (500 and 100) make mjData 3.2 MB, cleared page by page when each run
     loads the model (twice: the compiler's check and the plant's data), 1480 of
     a run's 2100 page faults (docs/campaigns.md "Throughput"). Past these
     bounds MuJoCo warns on stderr and drops contacts. -->
<mujoco model="nmpcm_quadrotor">
  <compiler angle="radian" inertiafromgeom="false"/>
  <size nstack="100000" njmax="100" nconmax="25"/>
  <option timestep="0.001" gravity="0 0 -9.8" integrator="Euler" density="0" viscosity="0"/>
  <worldbody>
    <geom name="ground" type="plane" size="50 50 0.1" rgba="0.3 0.33 0.37 1" group="3" contype="1" conaffinity="1"/>
    <body name="quad" pos="0 0 0.15">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="2.11" diaginertia="0.0785 0.0785 0.105"/>
      <geom name="hub" type="box" size="0.06 0.06 0.025" rgba="0.2 0.2 0.25 1" contype="1" conaffinity="0"/>
      <geom name="arm_a" type="capsule" fromto="-0.11243 0.11243 0 0.11243 -0.11243 0" size="0.01"
            rgba="0.3 0.3 0.3 1" contype="1" conaffinity="0"/>
      <geom name="arm_b" type="capsule" fromto="-0.11243 -0.11243 0 0.11243 0.11243 0" size="0.01"
            rgba="0.3 0.3 0.3 1" contype="1" conaffinity="0"/>
      <!-- Rotor order of quad_params.hpp: 0 front-right, 1 rear-left, 2 front-left, 3 rear-right. -->
      <site name="rotor0" pos="0.11243 -0.11243 0.03" type="cylinder" size="0.07 0.004" rgba="0.9 0.2 0.2 0.6"/>
      <site name="rotor1" pos="-0.11243 0.11243 0.03" type="cylinder" size="0.07 0.004" rgba="0.2 0.2 0.9 0.6"/>
      <site name="rotor2" pos="0.11243 0.11243 0.03" type="cylinder" size="0.07 0.004" rgba="0.9 0.2 0.2 0.6"/>
      <site name="rotor3" pos="-0.11243 -0.11243 0.03" type="cylinder" size="0.07 0.004" rgba="0.2 0.2 0.9 0.6"/>
      <site name="imu" pos="0 0 0" size="0.01"/>
    </body>
  </worldbody>
  <sensor>
    <accelerometer name="imu_accel" site="imu"/>
    <gyro name="imu_gyro" site="imu"/>
  </sensor>
</mujoco>
