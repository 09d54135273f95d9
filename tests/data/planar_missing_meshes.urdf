<?xml version="1.0"?>
<!-- The 2-DOF planar arm (l1 = 1.0 m, l2 = 0.8 m) whose links name mesh files that do not exist,
     through every kind of reference a URDF can hold. The kinematics must load anyway. -->
<robot name="planar_missing_meshes">
  <material name="grey"><texture filename="/nonexistent/isochron/texture.png"/></material>
  <link name="base_link">
    <visual><geometry><mesh filename="package://no_such_package/meshes/base.dae"/></geometry></visual>
    <collision><geometry><mesh filename="file:///nonexistent/isochron/base.stl"/></geometry></collision>
    <inertial><mass value="1.0"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
  </link>
  <link name="link1">
    <visual><geometry><mesh filename="/nonexistent/isochron/link1.obj" scale="1 1 1"/></geometry>
      <material name="grey"/></visual>
    <collision><geometry><mesh filename="meshes/relative/link1.stl"/></geometry></collision>
  </link>
  <link name="link2">
    <visual><geometry><mesh filename="https://example.invalid/link2.dae"/></geometry></visual>
  </link>
  <link name="tool0"/>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" velocity="2.0" effort="100"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="1.0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" velocity="2.0" effort="100"/>
  </joint>
  <joint name="tool0_joint" type="fixed">
    <parent link="link2"/><child link="tool0"/><origin xyz="0.8 0 0"/>
  </joint>
  <gazebo reference="link1"><material>Gazebo/Grey</material></gazebo>
  <transmission name="t1"><type>transmission_interface/SimpleTransmission</type></transmission>
</robot>
