# SPDX-License-Identifier: Apache-2.0
# Defaults of every parameter of ujoint_node. The "/**" key applies to every node that loads
# this file, so namespaced instances (/rear_axle/ujoint) and the offline replay read it as is.
/**:
  ros__parameters:
    # The joint. These three may change at run time (ros2 param set).
    shaft_angle: 0.5235987755982988     # rad (30 deg); 0 <= a < pi/2
    yoke_phase: 0.0                     # rad; pi/2 for the second joint of a double Cardan
    cross_inertia: [2.0e-4, 3.8e-4, 2.0e-4]   # kg*m^2 about input pin, cross normal, output pin
    # Names and frames (read-only).
    input_joint: ""                     # joint name in the input; "" = single-joint messages
    shaft_angle_joint: ""               # joint whose position is a moving bend; "" = fixed
    output_joint: output_shaft
    base_frame: ujoint_base
    cross_frame: ujoint_cross
    # Input speed and acceleration.
    estimator_bandwidth: 20.0           # Hz
    max_stamp_gap: 0.25                 # s; a longer gap restarts the estimator
    assume_constant_speed: false        # true: epsilon1 = 0, the paper's case
    # QoS of the input and of every output (read-only).
    qos_reliability: reliable           # reliable | best_effort
    qos_depth: 1000
    # Threads (read-only): the one CPU core for every thread of the process; -1 = any.
    pin_to_cpu: -1
    # Fast DDS's event thread under SCHED_BATCH: it stops preempting the input thread.
    event_thread_batch: true
    # Diagnostics and 3-D view.
    stale_timeout: 1.0                  # s
    lock_warning_angle: 1.3089969389957472   # rad (75 deg)
    publish_markers: false
    marker_rate: 30.0                   # Hz
    marker_torque_scale: 0.05           # m per N*m
