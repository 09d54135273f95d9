# The lecture's SCARA (Fig. 5; a1 = 0.35 m, a2 = 0.30 m, quill stroke 0.20 m): a half circle
# in the horizontal plane z = 0.25 m through a via point, turning the tool by 1 rad about z,
# then a straight descent of 5 cm. A SCARA controls x, y, z and the yaw.
#
#   isochron plan examples/scara_arc.yaml --plot scara.png
description: SCARA half-circle arc, then a vertical line
robot: scara
cartesian_waypoints:
  orientation: slerp
  knot_placement: adaptive
  points:
    - position: [0.50, 0.00, 0.25]   # m
      rpy: [0.0, 0.0, 0.0]           # rad
    - position: [0.20, 0.00, 0.25]
      rpy: [0.0, 0.0, 1.0]
      shape: arc_through
      via: [0.35, 0.15, 0.25]        # a point of the arc, m
    - position: [0.20, 0.00, 0.20]
      rpy: [0.0, 0.0, 1.0]
      shape: line
cartesian_tolerance: {position: 1.0e-3, orientation: 1.0e-2}   # m, rad
sample_period: 0.004
