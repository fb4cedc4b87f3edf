# SPDX-License-Identifier: Apache-2.0
# A three-joint propshaft with a centre bearing, bent in two planes (seen from the side and from
# above): gearbox output, front shaft, rear shaft, axle pinion. ujoint_driveline_node,
# `ujoint_driveline check`, `ujoint_driveline replay` and urdf/driveline.urdf.xacro read it.
driveline:
  # Frame the points are in (m): x forward... here the vehicle's rear, y left, z up.
  frame: base_link
  # Start of the input shaft, each joint's centre, end of the output shaft (m).
  points:
    - [0.0, 0.0, 0.50]      # gearbox output flange
    - [0.25, 0.0, 0.49]     # joint 1
    - [1.55, 0.04, 0.42]    # joint 2 (centre bearing)
    - [2.85, 0.04, 0.44]    # joint 3
    - [3.10, 0.05, 0.455]   # axle pinion
  # Direction of the input yoke's pin at input angle 0, across the input shaft.
  input_yoke: [0.0, 0.0, 1.0]
  # One per intermediate shaft (rad): from its first yoke's pin to its second's, about the
  # shaft's direction away from the input; 0 = in phase.
  phasing: [0.0, 0.0]
