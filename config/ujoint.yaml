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
    urdf_prefix: ""                     # prefix of the joint names in cross_joint_states
    # Input speed and acceleration.
    estimator_bandwidth: 20.0           # Hz
    max_stamp_gap: 0.25                 # s; a longer gap restarts the estimator
    assume_constant_speed: false        # true: epsilon1 = 0, the paper's case
    # QoS of the input and of every output (read-only).
    qos_reliability: reliable           # reliable | best_effort
    qos_depth: 1000
    # Threads (read-only): pin_to_cpu, the one CPU core for every thread of the process
    # (-1 = any); event_thread_batch, Fast DDS's event thread under SCHED_BATCH, where it stops
    # preempting the input thread (doc/tuning.md).
    pin_to_cpu: -1
    event_thread_batch: true
    # Diagnostics and 3-D view.
    stale_timeout: 1.0                  # s
    lock_warning_angle: 1.3089969389957472   # rad (75 deg)
    publish_markers: false
    marker_rate: 30.0                   # Hz
    marker_torque_scale: 0.05           # m per N*m
    # Identification of a and beta from a second encoder, doc/identify.md (read-only).
    identify_output_joint: ""           # output shaft's joint in the input; "" = off
    identify_window: 4.0                # s of samples fitted
    identify_rate: 2.0                  # Hz; fits on the executor
    # Identification: when it counts as converged, when it warns, whether the model uses it.
    identify_converged_sigma: 0.0017453292519943296   # rad (0.1 deg), 1-sigma of a and beta
    identify_drift_tolerance: 0.008726646259971648    # rad (0.5 deg); diagnostics warn beyond
    use_identified_geometry: false      # true: the model uses the converged estimates
