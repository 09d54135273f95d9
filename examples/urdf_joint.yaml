# Any robot: send its URDF inline. Here the SCARA's own file stands in for "your robot"; the
# client reads `urdf_file` (relative to this file) and sends its text in RobotSpec.urdf. Only
# the kinematic model is built from it (no mesh is ever opened). A URDF has velocity limits
# but no acceleration or jerk limits: give those here (unset jerk = not limited).
#
#   isochron plan examples/urdf_joint.yaml
description: joint-space motion of a robot sent as URDF text
robot:
  urdf_file: ../robots/scara.urdf
joint_waypoints:
  joint_names: [joint1, joint2, joint3, joint4]
  points:                              # rad, rad, m (the quill), rad
    - positions: [0.0, 1.0, -0.10, 0.0]
    - positions: [0.8, 0.4, -0.15, 1.0]
    - positions: [1.2, -0.5, -0.05, 0.5]
limits:
  joint1: {max_acceleration: 8.0}      # rad/s^2
  joint2: {max_acceleration: 8.0}
  joint3: {max_acceleration: 3.0}      # m/s^2
  joint4: {max_acceleration: 15.0}
