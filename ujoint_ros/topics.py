# SPDX-License-Identifier: Apache-2.0
"""
The node's topic names, relative to its namespace, in one place.

The node, the offline replay, the fixture recorder and the plot take them from here.
A new output gets a name here and an entry in :data:`OUTPUTS`; the replay writes, and the
fixture recorder records, what :data:`OUTPUTS` lists once their code serves it.
"""

INPUT_JOINT_STATES = 'input_joint_states'
OUTPUT_JOINT_STATES = 'output_joint_states'
CROSS_ORIENTATION = 'cross_orientation'
CROSS_WRENCH = 'cross_wrench'
INPUT_SHAFT_WRENCH = 'input_shaft_wrench'
OUTPUT_SHAFT_WRENCH = 'output_shaft_wrench'
CROSS_JOINT_STATES = 'cross_joint_states'
MARKERS = 'markers'
DIAGNOSTICS = '/diagnostics'

JOINT_STATE = 'sensor_msgs/msg/JointState'
QUATERNION_STAMPED = 'geometry_msgs/msg/QuaternionStamped'
WRENCH_STAMPED = 'geometry_msgs/msg/WrenchStamped'

#: The outputs the model computes for each input (relative name, message type): what the node
#: publishes lazily, the replay writes and a fixture records; not markers nor diagnostics.
OUTPUTS = (
    (OUTPUT_JOINT_STATES, JOINT_STATE),
    (CROSS_ORIENTATION, QUATERNION_STAMPED),
    (CROSS_WRENCH, WRENCH_STAMPED),
    (INPUT_SHAFT_WRENCH, WRENCH_STAMPED),
    (OUTPUT_SHAFT_WRENCH, WRENCH_STAMPED),
    (CROSS_JOINT_STATES, JOINT_STATE),
)
#: The names alone of :data:`OUTPUTS`.
OUTPUT_NAMES = tuple(name for name, _ in OUTPUTS)
