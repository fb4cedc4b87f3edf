# SPDX-License-Identifier: Apache-2.0
# ujoint_node's parameters for examples/driveline (tools/make_examples.py wrote both).
/**:
  ros__parameters:
    input_joint: prop_shaft_joint
    output_joint: rear_axle_input
    shaft_angle: 0.2
    yoke_phase: 0.0
