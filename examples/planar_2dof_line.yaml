# The lecture's worked example (Fig. 2-4): the 2-DOF planar arm (l1 = 1.0 m, l2 = 0.8 m) moves
# its tip on a straight line from j1 to j4 in T = 2 s. The service picks the Cartesian knots
# (j2, j3, ... as many as the tolerance needs), solves the inverse kinematics on one elbow
# branch, interpolates the joints with every method and reports how far the tip strays from
# the line.
#
#   isochron plan examples/planar_2dof_line.yaml --plot line.png
description: lecture Fig. 2-4, 2-DOF planar arm on a straight line j1 -> j4
robot: planar_2dof
cartesian_waypoints:
  knot_placement: adaptive
  points:
    - position: [1.2, 0.4, 0.0]      # j1, m (a planar arm controls x and y only,
      orientation: [0, 0, 0, 1]      #   so the orientation, x y z w, is not tracked)
      time: 0.0                      # s
    - position: [0.4, 1.2, 0.0]      # j4, m
      orientation: [0, 0, 0, 1]
      shape: line
      time: 2.0
cartesian_tolerance:
  position: 1.0e-3                   # m
sample_period: 0.004                 # s, a 250 Hz controller
