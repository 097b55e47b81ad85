<?xml version="1.0"?>
<!-- a link macro, included by rr_elastic.urdf.xacro: a flat body (ixx = iyy = izz / 2) of mass m
     whose centre of mass is at half its length -->
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:macro name="flat_link" params="name m length izz:=${m * length * length / 12 * 2} *visual">
    <link name="${name}">
      <inertial>
        <origin xyz="${length / 2} 0 0" rpy="0 0 0"/>
        <mass value="${m}"/>
        <inertia ixx="${izz / 2}" ixy="0" ixz="0" iyy="${izz / 2}" iyz="0" izz="${izz}"/>
      </inertial>
      <xacro:insert_block name="visual"/>
    </link>
  </xacro:macro>
  <xacro:macro name="revolute" params="name parent child x:=0 limit:=^|3.14">
    <joint name="${name}" type="revolute">
      <parent link="${parent}"/>
      <child link="${child}"/>
      <origin xyz="${x} 0 0" rpy="0 0 0"/>
      <axis xyz="0 0 1"/>
      <limit lower="${-limit}" upper="${limit}" effort="100" velocity="10"/>
    </joint>
  </xacro:macro>
</robot>
