<?xml version="1.0"?>
<!-- The lecture's SCARA (Fig. 5): revolute z (shoulder), revolute z (elbow), prismatic z (quill),
     revolute z (wrist). Dimensions of a mid-size public SCARA (class of Epson G6-65x / Adept
     Cobra s600): column height 0.40 m, arm lengths a1 = 0.35 m and a2 = 0.30 m, quill stroke
     0.20 m downwards, flange 0.05 m below the wrist joint. Tool frame "tool0" at the flange.
     Closed form: x = a1 cos q1 + a2 cos(q1+q2), y = a1 sin q1 + a2 sin(q1+q2),
                  z = 0.40 + q3 - 0.05, yaw = q1 + q2 + q4. -->
<robot name="scara">
  <link name="base_link"/>
  <link name="link1"/>
  <link name="link2"/>
  <link name="quill"/>
  <link name="wrist"/>
  <link name="tool0"/>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0.40" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" velocity="3.0" effort="100"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.35 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" velocity="3.0" effort="100"/>
  </joint>
  <joint name="joint3" type="prismatic">
    <parent link="link2"/>
    <child link="quill"/>
    <origin xyz="0.30 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.20" upper="0.0" velocity="1.0" effort="100"/>
  </joint>
  <joint name="joint4" type="revolute">
    <parent link="quill"/>
    <child link="wrist"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="6.0" effort="100"/>
  </joint>
  <joint name="tool0_joint" type="fixed">
    <parent link="wrist"/>
    <child link="tool0"/>
    <origin xyz="0 0 -0.05" rpy="0 0 0"/>
  </joint>
</robot>
