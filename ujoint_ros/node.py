# SPDX-License-Identifier: Apache-2.0
"""
``ujoint_node``: the Cardan joint on live ROS 2 topics.

A thin adapter: raw CDR in, :class:`ujoint_ros.pipeline.JointPipeline` (input rules, estimator,
model), CDR out. Topics (all relative, so namespaces and remaps work):

- subscribes ``input_joint_states`` (sensor_msgs/JointState)
- publishes ``output_joint_states`` (sensor_msgs/JointState), ``cross_orientation``
  (geometry_msgs/QuaternionStamped: the transform base_frame -> cross_frame),
  ``cross_wrench`` (geometry_msgs/WrenchStamped, cross frame: the Euler moment on the cross),
  ``input_shaft_wrench`` and ``output_shaft_wrench`` (WrenchStamped, base frame, only when the
  input carries an effort), ``cross_joint_states`` (sensor_msgs/JointState: the joints
  ``urdf_prefix`` + cross_joint and output_pin_joint of ``urdf/cardan_joint.urdf.xacro``, see
  :mod:`ujoint_ros.urdf_joints`), ``markers`` (visualization_msgs/MarkerArray, when enabled)
  and ``/diagnostics`` at 1 Hz. The six outputs are the rows of :data:`ujoint_ros.topics.OUTPUTS`
  (topic, type, frame, encoder, the solution's fields, when); each is encoded and published only
  while a subscription matches it (lazy publishing, looked at every 0.1 s). Inputs that are
  ``cross_joint_states`` (of this node or another, on a shared ``/joint_states``) are ignored.

The hot path takes raw bytes and publishes bytes that :mod:`ujoint_ros.cdr` encodes: building
rclpy message objects would cost more than the whole per-message budget at 1 kHz. Inputs are
taken on a thread of their own (:mod:`ujoint_ros.input_thread`), not by the executor, whose
per-message cost at 1 kHz is larger than the node's own work, and with them the input's QoS
events; the executor on the main thread serves parameters and diagnostics. Each of these
choices was measured; the figures are in benchmarks/NOTES.md.
"""

import importlib
import math
from operator import attrgetter
import sys
import time
from typing import Any, Callable, Optional, Sequence, Union

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from ujoint_ros import cdr, rclpy_private, topics
from ujoint_ros.input_thread import InputThread
from ujoint_ros.live_identify import (closest_yoke_phase, diagnostics_pairs, LiveEstimate,
                                      LiveIdentifier)
from ujoint_ros.model import CardanJoint
from ujoint_ros.node_main import check_parameter_change, run_node, spin_with_input
from ujoint_ros.os_tuning import check_cpu, tune_process
from ujoint_ros.parameters import (bounds_text, check_parameters, ESTIMATOR_PARAMETERS,
                                   estimator_settings, JOINT_PARAMETERS, NODE_NAME,
                                   parameter_help_lines, ParameterSpec, SPECS)
from ujoint_ros.pipeline import (DROP_MALFORMED, DROP_REASONS, DROP_WARMUP, JointPipeline,
                                 no_answer_reason, PipelineOutput, REPAIR_REASONS)
from ujoint_ros.topics import make_encoder
from ujoint_ros.urdf_joints import CrossJointState, is_cross_joint_states
from visualization_msgs.msg import MarkerArray

_ZERO3 = (0.0, 0.0, 0.0)
#: Longest time (s) between two looks at which outputs have a subscription (lazy publishing).
SUBSCRIPTION_POLL_PERIOD = 0.1
#: Seconds of inputs, from the first one dropped, after which a node that answered none of them,
#: all for one reason, logs that reason once (and, for a missing joint, the joints it saw).
FIRST_SECOND = 1.0
# What the input callback computes (UJointNode._work): the model's whole solution, its output
# state alone, or no model call at all.
_WORK_FULL, _WORK_STATE, _WORK_NONE = 'full solution', 'output state', 'input rules only'
#: ``emit(sec, nanosec, solution, out)``: encode and publish one output for an input (see
#: UJointNode._emitter); the solution is the model's JointSolution or OutputState.
Emit = Callable[[int, int, Any, PipelineOutput], None]


class NodeOutput:
    """One output of the node: its row of topics.OUTPUTS, its publisher, how it is emitted."""

    __slots__ = ('spec', 'publisher', 'emit')

    def __init__(self, spec: topics.Output, publisher: Publisher, emit: Emit) -> None:
        """Hold ``spec`` (a topics.Output), its ``publisher``, ``emit`` (UJointNode._emitter)."""
        self.spec = spec
        self.publisher = publisher
        self.emit = emit


def message_class(msgtype: str) -> Any:
    """Return the rclpy message class of a type name such as 'sensor_msgs/msg/JointState'."""
    package, interface, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.{interface}'), name)


class StartupError(Exception):
    """A parameter given at start-up that the node cannot run with."""


def qos_profile(reliability: str, depth: int) -> QoSProfile:
    """Return the QoS the node uses for its input and every output (volatile, keep last)."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=(ReliabilityPolicy.BEST_EFFORT if reliability == 'best_effort'
                     else ReliabilityPolicy.RELIABLE))


def parameter_descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    """Return the rclpy ParameterDescriptor of a :class:`ujoint_ros.parameters.ParameterSpec`."""
    descriptor = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
    numeric = isinstance(spec.default, (float, list)) and not isinstance(spec.default, bool)
    # Numbers accept integers too ("shaft_angle: 0" in YAML, "ros2 param set ... 1"); the
    # parameter callback checks every type itself.
    descriptor.dynamic_typing = numeric
    if spec.open_above:
        # A FloatingPointRange is closed, and rclpy would refuse a value outside it with its
        # own message before the node's check could give the reason: the constraints say it.
        # open_above: a spec with bounds (parameters.py), which mypy cannot tell.
        descriptor.additional_constraints = (
            f'in {bounds_text(spec)}: {spec.bounds[1]} excluded')  # type: ignore[index]
    elif spec.bounds is not None and isinstance(spec.default, float):
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float(spec.bounds[0]), to_value=float(spec.bounds[1]), step=0.0)]
    elif spec.bounds is not None and isinstance(spec.default, int):
        descriptor.integer_range = [IntegerRange(
            from_value=int(spec.bounds[0]), to_value=int(spec.bounds[1]), step=0)]
    if spec.choices is not None:
        descriptor.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    return descriptor


def declare_parameters(node: Node, specs: Sequence[ParameterSpec],
                       startup_error: type[Exception]) -> dict[str, Any]:
    """
    Declare every ``ParameterSpec`` of ``specs`` on ``node`` with its descriptor.

    :returns: ``{name: value}``, the values the node starts with (defaults, params files, -p).
    :raises startup_error: naming the parameter rclpy refused (a value of the wrong type).
    """
    for spec in specs:
        try:
            node.declare_parameter(spec.name, spec.default, parameter_descriptor(spec))
        except ParameterException as error:
            raise startup_error(f'parameter {spec.name}: {error}') from None
    return {spec.name: node.get_parameter(spec.name).value for spec in specs}


class UJointNode(Node):
    """The live Cardan joint node; see the module docstring for its topics."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._values = declare_parameters(self, SPECS, StartupError)
        try:
            joint, settings = check_parameters(self._values)
        except ValueError as error:
            raise StartupError(str(error)) from None
        if self._values['pin_to_cpu'] >= 0:
            _check_cpu(self._values['pin_to_cpu'])   # before 'ready', though main() pins
        self.add_on_set_parameters_callback(self._check_parameter_change)
        self.add_post_set_parameters_callback(self._apply_parameter_change)

        values = self._values
        self.pipeline = JointPipeline(joint, settings, values['input_joint'],
                                      values['shaft_angle_joint'])
        self._start_identification(values, joint)
        qos = qos_profile(values['qos_reliability'], values['qos_depth'])
        self._cross_joints = CrossJointState(joint.shaft_angle, joint.yoke_phase)
        # Inputs heard that are cross_joint_states (this node's own, when both topics are
        # remapped to one /joint_states): ignored, neither answered nor counted as received.
        self.cross_joint_states_ignored = 0
        self._seen_names: Optional[bytes] = None
        self._seen_is_cross = False
        # One publisher per output of topics.OUTPUTS (the table says its topic, type, frame,
        # encoder, what it carries and when), each with the function that encodes and publishes
        # it from the pipeline's output. The hot path publishes its bytes through the
        # publishers' handles (a private rclpy API, in rclpy_private): rclpy's Publisher.publish
        # wraps each call in Python and a handle context (measured: benchmarks/NOTES.md); the
        # input thread holds the handles in use for as long as it runs.
        self._outputs: dict[str, NodeOutput] = {}
        for output in topics.OUTPUTS:
            publisher = self.create_publisher(message_class(output.msgtype), output.name, qos)
            self._outputs[output.name] = NodeOutput(
                output, publisher, self._emitter(output, rclpy_private.bytes_publisher(publisher)))
        hot = tuple(output.publisher for output in self._outputs.values())
        # Lazy publishing: an output that no subscription matches is neither encoded nor
        # published (a volatile sample with no reader goes nowhere), which saves CPU for each
        # output nobody reads (benchmarks/NOTES.md). Which outputs have a subscription is looked at
        # on the input thread, at the first input and then at most every
        # SUBSCRIPTION_POLL_PERIOD s, so a new subscriber gets outputs within 0.1 s.
        self._hot_publishers = hot
        self._hot_handles = tuple(publisher.handle for publisher in hot)
        self._subscribed: tuple[bool, ...] = (False,) * len(hot)
        self._serving: tuple[Emit, ...] = ()
        self._serving_without_effort: tuple[Emit, ...] = ()
        self._next_subscription_poll = -math.inf
        # What the callback computes follows from the same matches: the whole solution, the
        # output state alone (output_joint_states the only output subscribed: the model's
        # cheaper path) or, with nothing subscribed, only the input rules and their counts.
        self._work = _WORK_NONE

        self.incompatible_qos_events = 0
        # No message_lost callback: in rmw_fastrtps 8.4.3 (Jazzy) taking that event while Fast
        # DDS reports a lost sample deadlocks the node (lock-order inversion fixed upstream in
        # ros2/rmw_fastrtps#890), which a flood of inputs triggers within seconds.
        events = SubscriptionEventCallbacks(incompatible_qos=self._on_incompatible_qos)
        self.input = InputThread(self, JointState, topics.INPUT_JOINT_STATES, self._on_input, qos,
                                 raw=True, event_callbacks=events,
                                 keep_in_use=[publisher.handle for publisher in hot])
        self._subscription = self.input.subscription
        self._pub_markers = self.create_publisher(MarkerArray, topics.MARKERS, 10)
        self._pub_diagnostics = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)

        self.received = 0
        self._received_at_last_report = 0
        self._last_report = time.monotonic()
        self._last_input: Optional[float] = None
        self._last_marker = -math.inf
        # The first second of dropped inputs (see _check_first_second).
        self._first_drop_at: Optional[float] = None
        self._first_second_checked = False
        self._first_second_layout: Optional[cdr.JointStateLayout] = None
        self._first_second_names: set[str] = set()
        self._diagnostics_timer = self.create_timer(1.0, self.publish_diagnostics)
        self.get_logger().info(
            f'ready: {self.get_fully_qualified_name()} shaft_angle={joint.shaft_angle:.6f} rad '
            f'yoke_phase={joint.yoke_phase:.6f} rad, input '
            f'{self._subscription.topic_name}')

    def destroy_node(self) -> None:
        """Stop and join the input thread, which uses the node's handles; destroy the node."""
        self.input.stop()   # already stopped by spin(), unless start-up failed after it
        super().destroy_node()

    # -- hot path ------------------------------------------------------------------------------

    def _receive_time_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _matched_outputs(self) -> tuple[bool, ...]:
        """Return, for each of the six outputs, whether a subscription matches it."""
        return tuple(handle.get_subscription_count() > 0 for handle in self._hot_handles)

    def _poll_subscriptions(self, now: float) -> None:
        self._next_subscription_poll = now + SUBSCRIPTION_POLL_PERIOD
        self._set_subscribed(self._matched_outputs())

    def _set_subscribed(self, subscribed: tuple[bool, ...]) -> None:
        """Serve the outputs flagged in ``subscribed`` (a bool each), computing what they need."""
        self._subscribed = subscribed
        served = [output for output, on in zip(self._outputs.values(), subscribed) if on]
        # The subscribed outputs' emit functions in publishing order: all of them for an input
        # with an effort, those published always for one without.
        self._serving = tuple(output.emit for output in served)
        self._serving_without_effort = tuple(output.emit for output in served
                                             if output.spec.when != topics.WITH_EFFORT)
        if self._values['publish_markers'] or any(
                not topics.STATE_FIELDS.issuperset(output.spec.carries) for output in served):
            self._work = _WORK_FULL
        else:
            self._work = _WORK_STATE if served else _WORK_NONE

    def _emitter(self, output: topics.Output, publish: Callable[[bytes], Any]) -> Emit:
        """
        Return ``emit(sec, nanosec, solution, out)``: encode and publish ``output`` for an input.

        The solution's fields that the output carries (``output.carries``) go to its encoder in
        order, each taken by a C ``attrgetter``: three scalars (the output state) one by one, a
        vector (a quaternion, a moment) as its components, a wrench's moment through
        ``encode_torque`` (its force zero); ``cross_joints`` are the URDF macro's joints, moved
        as the solution and the bend (of ``out``, the PipelineOutput) say. The scalars go one by
        one: a star-call of a tuple of them took 0.25 us more a message (CPython 3.11).
        """
        encoder = make_encoder(output, self._values)
        encode = encoder.encode
        if output.carries == ('cross_joints',):
            node = self   # its _cross_joints follow the parameters

            def emit_cross_joints(sec: int, nanosec: int, solution: Any,
                                  out: PipelineOutput) -> None:
                if out.bend is None:
                    position, velocity = node._cross_joints.of(out.phi1, solution)
                else:   # a moving bend: the instant's alpha and alpha-dot
                    position, velocity = node._cross_joints.of(out.phi1, solution,
                                                               *out.bend[:2])
                publish(encode(sec, nanosec, position, velocity))
            return emit_cross_joints
        if len(output.carries) == 3:   # three scalars: the output state
            first, second, third = (attrgetter(name) for name in output.carries)

            def emit_state(sec: int, nanosec: int, solution: Any, out: PipelineOutput) -> None:
                publish(encode(sec, nanosec, first(solution), second(solution), third(solution)))
            return emit_state
        vector, = (attrgetter(name) for name in output.carries)
        if output.encoder is cdr.WrenchStampedEncoder:
            encode = encoder.encode_torque

        def emit_vector(sec: int, nanosec: int, solution: Any, out: PipelineOutput) -> None:
            publish(encode(sec, nanosec, *vector(solution)))
        return emit_vector

    def _on_input(self, data: bytes) -> None:
        layout: Union[cdr.JointStateLayout, cdr.CdrError]   # an annotation: no work at run time
        try:
            layout, sec, nanosec, values = cdr.read_joint_state(data)
        except cdr.CdrError as error:
            layout = error
        else:
            if layout.names != self._seen_names:   # the frame_id and joint names, as bytes
                self._seen_names = layout.names
                self._seen_is_cross = (is_cross_joint_states(layout.name)
                                       and self._values['input_joint'] not in layout.name)
            if self._seen_is_cross:
                self.cross_joint_states_ignored += 1
                return
        self.received += 1
        now = self._last_input = time.monotonic()
        if now >= self._next_subscription_poll:
            self._poll_subscriptions(now)
        if isinstance(layout, cdr.CdrError):
            self.pipeline.drop(DROP_MALFORMED)
            self.get_logger().warn(f'dropped a malformed JointState: {layout}',
                                   throttle_duration_sec=5.0)
            self._check_first_second(None)
            return
        if self.identifier is not None:   # appends one sample; the fit runs on the executor
            self.identifier.record_read(layout, sec, nanosec, values)
        work = self._work
        if work is _WORK_NONE:
            if self.pipeline.accept_read(layout, sec, nanosec, values,
                                         self._receive_time_ns) is None:
                self._warn_drop(layout)
            return
        out = self.pipeline.process_read(layout, sec, nanosec, values, self._receive_time_ns,
                                         work is _WORK_STATE)
        if out is None:   # every input without outputs is counted as a drop
            self._warn_drop(layout)
            return
        sec, nanosec, s = out.sec, out.nanosec, out.solution
        for emit in (self._serving if s.output_torque is not None
                     else self._serving_without_effort):
            emit(sec, nanosec, s, out)
        if self._values['publish_markers']:
            self._publish_markers(out)

    def _warn_drop(self, layout: cdr.JointStateLayout) -> None:
        self._check_first_second(layout)
        drops = self.pipeline.drops
        if len(drops) == 1 and DROP_WARMUP in drops:
            return   # warm-up is expected, not worth a warning
        self.get_logger().warn(f'dropping inputs, so far by reason: {dict(drops)}',
                               throttle_duration_sec=5.0)

    def _check_first_second(self, layout: Optional[cdr.JointStateLayout]) -> None:
        """
        Once the first second of inputs is all dropped for one reason, WARN once, saying why.

        Called for dropped inputs only (``layout`` their cdr layout, None if malformed); the
        joints they name are kept over that second, for the advice on ``input_joint``.
        """
        if self._first_second_checked:
            return
        now = time.monotonic()
        if self._first_drop_at is None:
            self._first_drop_at = now
        if layout is not None and layout is not self._first_second_layout:
            self._first_second_layout = layout
            self._first_second_names.update(layout.name)
        if now - self._first_drop_at < FIRST_SECOND:
            return
        self._first_second_checked = True
        pipeline = self.pipeline
        if pipeline.accepted or len([r for r, n in pipeline.drops.items() if n]) != 1:
            return   # something was answered, or the reasons are several: the counts say it
        self.get_logger().warn(no_answer_reason(
            pipeline.drops, self._subscription.topic_name, self._values['input_joint'],
            sorted(self._first_second_names)))

    def _publish_markers(self, out: PipelineOutput) -> None:
        now = time.monotonic()
        if now - self._last_marker < 1.0 / self._values['marker_rate']:
            return
        self._last_marker = now
        from ujoint_ros.markers import joint_markers   # only nodes that draw pay the import
        stamp = Time(sec=out.sec, nanosec=out.nanosec)
        self._pub_markers.publish(joint_markers(
            self.pipeline.joint, out.solution, self._values['base_frame'], stamp,
            torque_scale=self._values['marker_torque_scale'],
            shaft_angle=None if out.bend is None else out.bend[0]))

    # -- events --------------------------------------------------------------------------------

    def _on_incompatible_qos(self, info: Any) -> None:
        self.incompatible_qos_events += 1
        self.get_logger().warn(
            f'a publisher on {self._subscription.topic_name} offers incompatible QoS '
            f'(policy {info.last_policy_kind}); its messages do not arrive',
            throttle_duration_sec=5.0)

    # -- parameters ----------------------------------------------------------------------------

    def _check_parameter_change(self, parameters: list[Parameter]) -> SetParametersResult:
        return check_parameter_change(self._values, parameters, check_parameters)

    def _apply_parameter_change(self, parameters: list[Parameter]) -> None:
        names = set()
        for parameter in parameters:
            if parameter.name in self._values:
                self._values[parameter.name] = parameter.value
                names.add(parameter.name)
        if not self._writing_identified and names & {'shaft_angle', 'yoke_phase'}:
            self._configured_geometry = (self._values['shaft_angle'], self._values['yoke_phase'])
        joint, settings = check_parameters(self._values)
        with self.input.lock:   # the input thread sees the old joint or the new, never a mix
            self._apply_checked(names, joint)

    def _apply_checked(self, names: set[str], joint: CardanJoint) -> None:
        if names & set(JOINT_PARAMETERS):
            self.pipeline.set_joint(joint)
            self._cross_joints = CrossJointState(joint.shaft_angle, joint.yoke_phase)
            self.get_logger().info(
                f'joint changed: shaft_angle={joint.shaft_angle:.6f} rad '
                f'yoke_phase={joint.yoke_phase:.6f} rad inertia={list(joint.inertia)} kg*m^2')
        if names & set(ESTIMATOR_PARAMETERS):
            self.pipeline.set_estimator_settings(estimator_settings(self._values))
            self.get_logger().info('estimator restarted with new settings')
        if 'publish_markers' in names:
            self._set_subscribed(self._subscribed)   # markers need the whole solution

    # -- diagnostics ---------------------------------------------------------------------------

    def diagnostics_status(self) -> DiagnosticStatus:
        """Return the node's DiagnosticStatus: rates, ages, counts, the joint's limits."""
        now = time.monotonic()
        period = max(now - self._last_report, 1e-9)
        rate = (self.received - self._received_at_last_report) / period
        self._last_report, self._received_at_last_report = now, self.received
        pipeline, values = self.pipeline, self._values
        alpha = pipeline.shaft_angle   # the live bend when it moves
        cos_a = math.cos(alpha)
        age = None if self._last_input is None else now - self._last_input

        level, problems = DiagnosticStatus.OK, []
        if age is None:
            level, problems = DiagnosticStatus.WARN, ['no input yet']
        elif age > values['stale_timeout']:
            level = DiagnosticStatus.WARN
            problems.append(f'input stale for {age:.1f} s')
        if alpha >= values['lock_warning_angle']:
            level = DiagnosticStatus.WARN
            problems.append(f'shaft angle {math.degrees(alpha):.1f} deg nears the lock at 90')
        if self.incompatible_qos_events:
            level = DiagnosticStatus.WARN
            problems.append('incompatible QoS offered on the input')
        real_drops = pipeline.drops.total() - pipeline.drops['warmup']
        if real_drops:
            level = max(level, DiagnosticStatus.WARN)
            problems.append(f'{real_drops} inputs dropped')
        identified: list[tuple[str, str]] = []
        if self.identifier is not None:
            identified, drifted = diagnostics_pairs(
                self.identifier.estimate, *self._configured_geometry,
                values['identify_drift_tolerance'])
            identified.append(('identify.missing_joint', str(self.identifier.missing)))
            if drifted:
                level = max(level, DiagnosticStatus.WARN)
                problems.append(drifted)

        pairs = [
            ('input_rate_hz', f'{rate:.1f}'),
            ('last_input_age_s', 'never' if age is None else f'{age:.3f}'),
            ('received', str(self.received)),
            ('accepted', str(pipeline.accepted)),
        ]
        pairs += [(f'dropped.{reason}', str(pipeline.drops[reason])) for reason in DROP_REASONS]
        pairs += [(f'repaired.{reason}', str(pipeline.repairs[reason]))
                  for reason in REPAIR_REASONS]
        subscribed = [publisher.topic_name for publisher, matched
                      in zip(self._hot_publishers, self._matched_outputs()) if matched]
        pairs += [
            ('outputs.subscribed', ', '.join(subscribed) or 'none'),
            ('qos.incompatible_events', str(self.incompatible_qos_events)),
            ('ignored.cross_joint_states', str(self.cross_joint_states_ignored)),
            ('qos.lost_messages', 'not counted'),
            ('shaft_angle_rad', f'{alpha:.9g}'),
            ('speed_ratio_min', f'{cos_a:.9g}'),
            ('speed_ratio_max', f'{1.0 / cos_a:.9g}'),
        ] + identified
        return DiagnosticStatus(
            level=bytes([level]) if isinstance(level, int) else level,
            name=self.get_fully_qualified_name(),
            message='; '.join(problems) if problems else 'OK',
            hardware_id=self.hardware_id(),
            values=[KeyValue(key=k, value=v) for k, v in pairs])

    def hardware_id(self) -> str:
        """
        Return the joint's own identity for /diagnostics: its namespace and output joint.

        ``/rear_joint/output_shaft`` for the rear joint of a double Cardan shaft; the input
        joint would name the shaft it shares with the joint before it.
        """
        return f'{self.get_namespace().rstrip("/")}/{self._values["output_joint"]}'

    # -- identification ------------------------------------------------------------------------

    def _start_identification(self, values: dict[str, Any], joint: CardanJoint) -> None:
        """With ``identify_output_joint`` set, record both shafts and fit them on a timer."""
        # The geometry set by the user (at start-up or with ros2 param set), which the drift
        # warning compares with; the node's own writes of the estimates do not change it.
        self._configured_geometry = (joint.shaft_angle, joint.yoke_phase)
        self._writing_identified: bool = False
        self.identifier: Optional[LiveIdentifier] = None
        if not values['identify_output_joint']:
            return
        self.identifier = LiveIdentifier(values['input_joint'], values['identify_output_joint'],
                                         values['identify_window'],
                                         values['identify_converged_sigma'])
        self._identify_timer = self.create_timer(1.0 / values['identify_rate'],
                                                 self.identify_once)

    def identify_once(self) -> LiveEstimate:
        """Fit the window (executor thread); with use_identified_geometry, adopt the estimate."""
        # Its timer exists only with an identifier (see _start_identification).
        identifier: LiveIdentifier = self.identifier  # type: ignore[assignment]
        identifier.converged_sigma = self._values['identify_converged_sigma']
        estimate = identifier.update()
        result = estimate.result   # not None when it converged
        if result is None or not (estimate.converged and self._values['use_identified_geometry']):
            return estimate
        # beta is known modulo pi: keep the representative nearest the one in use.
        beta = closest_yoke_phase(result.yoke_phase, self._values['yoke_phase'])
        if (abs(result.shaft_angle - self._values['shaft_angle']) <= result.shaft_angle_sigma
                and abs(beta - self._values['yoke_phase']) <= result.yoke_phase_sigma):
            return estimate   # no change the estimate can tell from its own noise
        self._writing_identified = True
        try:
            outcome = self.set_parameters([Parameter('shaft_angle', value=result.shaft_angle),
                                           Parameter('yoke_phase', value=beta)])
        finally:
            self._writing_identified = False
        for answer in outcome:
            if not answer.successful:
                self.get_logger().warn(f'identified geometry not applied: {answer.reason}',
                                       throttle_duration_sec=10.0)
        return estimate

    def publish_diagnostics(self) -> None:
        """Publish one DiagnosticArray on /diagnostics."""
        with self.input.lock:   # counts of one instant, not of a message half counted
            status = self.diagnostics_status()
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._pub_diagnostics.publish(array)


def spin(node: UJointNode, stop_requested: Callable[[], bool] = lambda: False) -> None:
    """
    Serve ``node`` until a stop or a shutdown: its input thread takes inputs, an executor the rest.

    A ``SingleThreadedExecutor`` waits for parameter requests and the diagnostics timer (see
    :func:`ujoint_ros.input_thread.spin`); the input thread also takes the input's QoS events.
    When ``stop_requested()`` is true (the executor woken), the input thread is stopped and
    joined and the executor shut down before this returns. If the input thread dies of an
    exception, it is raised here.
    """
    spin_with_input(node, node.input, stop_requested)


def _check_cpu(cpu: int) -> None:
    try:
        check_cpu(cpu)
    except ValueError as error:
        raise StartupError(str(error)) from None


def help_text() -> str:
    """Return what ``ujoint_node --help`` prints: how to run it, and every parameter."""
    lines = ['usage: ros2 run ujoint_ros ujoint_node [--help] [--ros-args --params-file FILE '
             '-p NAME:=VALUE -r FROM:=TO ...]',
             '',
             "The Cardan joint on live ROS 2 topics: the input shaft's JointState in, the "
             'cross and the output shaft out.',
             f'Node {NODE_NAME}; subscribes {topics.INPUT_JOINT_STATES}, publishes '
             + ', '.join(topics.OUTPUT_NAMES) + f', {topics.MARKERS}, {topics.DIAGNOSTICS}.',
             '']
    return '\n'.join(lines + parameter_help_lines(SPECS))


def main(args: Optional[list[str]] = None) -> int:
    """
    Run ``ujoint_node``; exit 1 with a message for a parameter it cannot run with.

    ``--help`` or ``-h`` prints :func:`help_text` and exits 0 before ROS is initialised: no
    context, no DDS participant. SIGINT and SIGTERM stop it in order, exit 0: the input thread
    stopped and joined, then the node destroyed, then the context shut down
    (:func:`ujoint_ros.node_main.run_node`; :mod:`ujoint_ros.stop_signals` says why rclpy's
    own signal handlers are not installed).
    """
    return run_node(args, NODE_NAME, help_text, UJointNode, _tune_and_spin, (StartupError,))


def _tune_and_spin(node: UJointNode, stop_requested: Callable[[], bool]) -> None:
    """Apply ``pin_to_cpu`` and ``event_thread_batch`` to the process, then :func:`spin`."""
    try:
        tune_process(node.get_logger(), node.get_parameter('pin_to_cpu').value,
                     node.get_parameter('event_thread_batch').value)
    except ValueError as error:   # a CPU taken away since the node checked it
        raise StartupError(str(error)) from None
    spin(node, stop_requested)


if __name__ == '__main__':
    sys.exit(main())
