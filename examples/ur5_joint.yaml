# A joint-space pick-and-place cycle of a UR5-class arm through four waypoints. No times are
# given: each method derives them from the limits (slowest joint per segment). Limits not
# listed come from the robot model (isochron robots).
#
#   isochron plan examples/ur5_joint.yaml --plot ur5.png
#   isochron sample examples/ur5_joint.yaml --method linear --period 0.002 --out ur5.csv
description: UR5 joint-space motion through four waypoints
robot: ur5
joint_waypoints:
  joint_names: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint,
                wrist_1_joint, wrist_2_joint, wrist_3_joint]
  points:                            # rad
    - positions: [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]
    - positions: [0.6, -1.2, 1.3, -1.7, -1.5708, 0.4]
    - positions: [1.2, -1.0, 0.9, -1.5, -1.3, 0.9]
    - positions: [1.5, -1.4, 1.6, -1.8, -1.5708, 1.2]
limits:                              # tighter than the model on the two big joints
  shoulder_pan_joint: {max_velocity: 1.5, max_acceleration: 3.0, max_jerk: 30.0}
  shoulder_lift_joint: {max_velocity: 1.5, max_acceleration: 3.0, max_jerk: 30.0}
motion_type: coordinated
sample_period: 0.002                 # s, UR servoj
