<?xml version="1.0"?>
<!-- configs/plants/rr_elastic.toml written as a URDF (its numbers): two links in the x-y
     plane about z, the tip link where the payload m_p sits. The tests compare both paths.
     ixx = iyy = izz / 2: a flat body (the planar path sees izz only), physically possible. -->
<robot name="rr_elastic">
  <link name="base"/>
  <link name="link1">
    <inertial>
      <origin xyz="0.3 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.03" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.06"/>
    </inertial>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.015625" ixy="0" ixz="0" iyy="0.015625" iyz="0" izz="0.03125"/>
    </inertial>
  </link>
  <link name="payload"/>     <!-- where the unknown tip mass m_p sits (the plant file's payload_m) -->
  <joint name="q_e1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14" upper="3.14" effort="100" velocity="10"/>
  </joint>
  <joint name="q_e2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.6 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14" upper="3.14" effort="100" velocity="10"/>
  </joint>
  <joint name="tip" type="fixed">
    <parent link="link2"/>
    <child link="payload"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
  </joint>
</robot>
