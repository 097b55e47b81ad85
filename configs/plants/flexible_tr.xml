<!-- The flexible TR-robot (configs/plants/flexible_tr.toml) for MuJoCo: the carriage (q_s,
     along y), the arm (q_e, from +y towards +x) with its payload, the rotor (q_m) and the
     torsional spring k (q_m - q_e) as a fixed tendon. Its numbers are the plant file's
     [parameters] (m_e1 = 2, m_e2 = 3, m_s = 10, J = 5, l = 0.75, k = 4980, g0 = 0): a run with
     other plant parameters is refused on it. Written by hand; none of this project's
     dynamics is in it. -->
<mujoco model="flexible_tr">
  <option gravity="0 0 0"/>
  <worldbody>
    <body name="carriage">
      <joint name="q_s" type="slide" axis="0 1 0"/>
      <inertial pos="0 0 0" mass="10" diaginertia="1e-9 1e-9 1e-9"/>
      <body name="arm">
        <joint name="q_e" type="hinge" axis="0 0 -1"/>
        <inertial pos="0 0.375 0" mass="3" diaginertia="0.140625 1e-9 0.140625"/>
        <body name="payload" pos="0 0.75 0">
          <inertial pos="0 0 0" mass="2" diaginertia="1e-12 1e-12 1e-12"/>
        </body>
      </body>
    </body>
    <body name="rotor">
      <joint name="q_m" type="hinge" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="1" diaginertia="5 5 5"/>
    </body>
  </worldbody>
  <tendon>
    <fixed name="spring_q_e" stiffness="4980" springlength="0">
      <joint joint="q_m" coef="1"/>
      <joint joint="q_e" coef="-1"/>
    </fixed>
  </tendon>
  <actuator>
    <motor name="act_u_s" joint="q_s" gear="1"/>
    <motor name="act_u_e" joint="q_m" gear="1"/>
  </actuator>
</mujoco>
