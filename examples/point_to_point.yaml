# Point to point, rest to rest, two joints and no robot model: every limit is given. The
# lecture's three-segment (trapezoidal) profile (eq. 13) beside the others; joint b's move is
# too short to reach its top speed, so its profile is triangular (peak speed sqrt(a |dq|)).
# Coordinated motion stretches joint b to end with joint a (lecture section 2).
#
#   isochron plan examples/point_to_point.yaml
description: rest-to-rest point to point, two joints, all limits given
joint_waypoints:
  joint_names: [a, b]
  points:
    - positions: [0.0, 0.0]          # rad
    - positions: [2.0, 0.1]
limits:
  a: {max_velocity: 1.0, max_acceleration: 2.0, max_jerk: 20.0}     # rad/s, rad/s^2, rad/s^3
  b: {max_velocity: 1.0, max_acceleration: 2.0, max_jerk: 20.0}
motion_type: coordinated
