<?xml version="1.0"?>
<!-- tests/data/rr_elastic.urdf written with xacro's properties, macros, an include through
     $(find ...), conditionals and blocks: its expansion is that URDF (the tests compare) -->
<robot name="rr_elastic" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:arg name="with_payload" default="true"/>
  <xacro:property name="l1" value="0.6"/>
  <xacro:property name="l2" value="${l1 - 0.1}"/>
  <xacro:property name="limit" value="3.14"/>
  <xacro:property name="box">
    <visual><geometry><box size="0.1 0.1 0.1"/></geometry></visual>
  </xacro:property>
  <xacro:include filename="$(find rr_description)/urdf/link.xacro"/>
  <link name="base"/>
  <xacro:flat_link name="link1" m="2.0" length="${l1}" izz="0.06">
    <xacro:insert_block name="box"/>
  </xacro:flat_link>
  <xacro:flat_link name="link2" m="1.5" length="${l2}" izz="${1.5 * l2**2 / 12}">
    <visual><geometry><mesh filename="meshes/link2.stl"/></geometry></visual>
  </xacro:flat_link>
  <xacro:if value="$(arg with_payload)">
    <link name="payload"/>
  </xacro:if>
  <xacro:revolute name="q_e1" parent="base" child="link1"/>
  <xacro:revolute name="q_e2" parent="link1" child="link2" x="${l1}"/>
  <xacro:unless value="${limit &lt; 3}">
    <joint name="tip" type="fixed">
      <parent link="link2"/>
      <child link="payload"/>
      <origin xyz="${l2} 0 0" rpy="0 0 0"/>
    </joint>
  </xacro:unless>
</robot>
