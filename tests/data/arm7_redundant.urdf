<?xml version="1.0"?>
<!-- A redundant 7-joint arm for the tests (KUKA LBR iiwa 7-class layout: axes z y z y z y z
     stacked along z, 0.34 + 0.40 + 0.40 + 0.126 m). Kinematics only. -->
<robot name="arm7_redundant">
  <link name="base_link"/>
  <link name="link1"/><link name="link2"/><link name="link3"/><link name="link4"/>
  <link name="link5"/><link name="link6"/><link name="link7"/><link name="tool0"/>
  <joint name="j1" type="revolute"><parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0.1575"/><axis xyz="0 0 1"/>
    <limit lower="-2.96" upper="2.96" velocity="1.71" effort="176"/></joint>
  <joint name="j2" type="revolute"><parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0.1825"/><axis xyz="0 1 0"/>
    <limit lower="-2.09" upper="2.09" velocity="1.71" effort="176"/></joint>
  <joint name="j3" type="revolute"><parent link="link2"/><child link="link3"/>
    <origin xyz="0 0 0.2045"/><axis xyz="0 0 1"/>
    <limit lower="-2.96" upper="2.96" velocity="1.75" effort="110"/></joint>
  <joint name="j4" type="revolute"><parent link="link3"/><child link="link4"/>
    <origin xyz="0 0 0.1955"/><axis xyz="0 -1 0"/>
    <limit lower="-2.09" upper="2.09" velocity="2.27" effort="110"/></joint>
  <joint name="j5" type="revolute"><parent link="link4"/><child link="link5"/>
    <origin xyz="0 0 0.2045"/><axis xyz="0 0 1"/>
    <limit lower="-2.96" upper="2.96" velocity="2.44" effort="110"/></joint>
  <joint name="j6" type="revolute"><parent link="link5"/><child link="link6"/>
    <origin xyz="0 0 0.1955"/><axis xyz="0 1 0"/>
    <limit lower="-2.09" upper="2.09" velocity="3.14" effort="40"/></joint>
  <joint name="j7" type="revolute"><parent link="link6"/><child link="link7"/>
    <origin xyz="0 0 0.081"/><axis xyz="0 0 1"/>
    <limit lower="-3.05" upper="3.05" velocity="3.14" effort="40"/></joint>
  <joint name="tool0_joint" type="fixed"><parent link="link7"/><child link="tool0"/>
    <origin xyz="0 0 0.045"/></joint>
</robot>
