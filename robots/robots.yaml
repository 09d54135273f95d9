# Metadata of the built-in robots that a URDF cannot hold.
#
# Per robot (key = robot name = <name>.urdf in this directory):
#   description      one line, shown by ListRobots
#   tool_frame       default tool frame (a URDF link name)
#   max_acceleration per joint, rad/s^2 (m/s^2 for prismatic), URDF joint order
#   max_jerk         per joint, rad/s^3 (m/s^3 for prismatic)
#   task             the task-space components the IK controls, a subset of
#                    [x, y, z, rx, ry, rz] (world axes; rx/ry/rz = rotation-vector components).
#                    A 2-DOF planar arm can only place its tip in the plane; a SCARA controls
#                    position and yaw. URDFs sent in a request get it from the Jacobian rank.
#   branches         the IK branch indicators: each gives a sign, the branch label is the list of
#                    signs ("elbow+,wrist-"). kind "sin": sign of sin(q_joint); kind "position":
#                    sign of coordinate `axis` of the origin of link `frame` expressed in link `in`.
#                    Each indicator vanishes on one singular surface, so a continuous motion
#                    cannot change a sign without passing through a singularity.
#   home             a comfortable configuration (default IK seed), rad / m
# Acceleration and jerk values are plausible figures for robots of this class, not vendor data.
planar_2dof:
  description: "The lecture's 2-DOF planar arm (Fig. 2-4): revolute z, revolute z, l1 = 1.0 m, l2 = 0.8 m"
  tool_frame: tool0
  max_acceleration: [5.0, 5.0]
  max_jerk: [50.0, 50.0]
  task: [x, y]
  branches:
    - {name: elbow, kind: sin, joint: joint2}
  home: [0.0, 1.0]
scara:
  description: "The lecture's SCARA (Fig. 5): RRPR, a1 = 0.35 m, a2 = 0.30 m, quill stroke 0.20 m"
  tool_frame: tool0
  max_acceleration: [10.0, 10.0, 4.0, 20.0]
  max_jerk: [100.0, 100.0, 40.0, 200.0]
  task: [x, y, z, rz]
  branches:
    - {name: elbow, kind: sin, joint: joint2}
  home: [0.0, 1.0, -0.1, 0.0]
ur5:
  description: "UR5-class 6-DOF arm from the public UR5 DH parameters (reach 0.85 m), tool0 = DH flange"
  tool_frame: tool0
  max_acceleration: [5.0, 5.0, 5.0, 8.0, 8.0, 8.0]
  max_jerk: [50.0, 50.0, 50.0, 80.0, 80.0, 80.0]
  task: [x, y, z, rx, ry, rz]
  branches:
    - {name: shoulder, kind: position, frame: wrist_3_link, in: shoulder_link, axis: x}
    - {name: elbow, kind: sin, joint: elbow_joint}
    - {name: wrist, kind: sin, joint: wrist_2_joint}
  home: [0.0, -1.5707963267948966, 1.5707963267948966, -1.5707963267948966, -1.5707963267948966, 0.0]
