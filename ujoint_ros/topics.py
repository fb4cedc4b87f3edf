# SPDX-License-Identifier: Apache-2.0
"""
The node's topics in one place: names, and the table of its outputs.

:data:`OUTPUTS` declares each output the model gives for an input once: its topic (relative to
the node's namespace), message type, header frame, CDR encoder, the solution fields it carries
and when it is published. The node (``ujoint_ros.node``) creates its publishers from it and maps
a solution onto them, the replay (``ujoint_ros.replay_engine``) writes a channel for each, the
plot (``ujoint_ros.plot``) and the fixture recorder read them. A new output is a row here and,
when its encoder takes arguments of a new shape, a line in the node's and the replay's mapping.

The plot and the replay find the input topic and the node's namespaces in a bag with
:func:`find_input_topic` and :func:`output_namespaces`; both name a namespace as
:func:`normalize_namespace` does. Nothing here needs ROS.
"""

import re
from typing import Any, Dict, List, Mapping, NamedTuple, Optional, Tuple

from ujoint_ros import cdr
from ujoint_ros.urdf_joints import joint_names

INPUT_JOINT_STATES = 'input_joint_states'
OUTPUT_JOINT_STATES = 'output_joint_states'
CROSS_ORIENTATION = 'cross_orientation'
CROSS_WRENCH = 'cross_wrench'
INPUT_SHAFT_WRENCH = 'input_shaft_wrench'
OUTPUT_SHAFT_WRENCH = 'output_shaft_wrench'
CROSS_JOINT_STATES = 'cross_joint_states'
MARKERS = 'markers'
DIAGNOSTICS = '/diagnostics'
#: The input topic tried after ``<namespace>/input_joint_states``: joint_state_broadcaster's.
JOINT_STATES = '/joint_states'

JOINT_STATE = 'sensor_msgs/msg/JointState'
QUATERNION_STAMPED = 'geometry_msgs/msg/QuaternionStamped'
WRENCH_STAMPED = 'geometry_msgs/msg/WrenchStamped'

#: Every output published when the input has a usable position; ``WITH_EFFORT`` only when it
#: also has a finite effort (the shaft moments need the torque).
ALWAYS, WITH_EFFORT = 'always', 'with an input effort'


class Output(NamedTuple):
    """One output of the node: what it is, how it is encoded, when it is published."""

    #: topic name, relative to the node's namespace
    name: str
    #: ROS 2 message type
    msgtype: str
    #: the node parameter whose value is the header's frame_id; None: an empty frame_id
    frame: Optional[str]
    #: the :mod:`ujoint_ros.cdr` encoder class
    encoder: type
    #: the node parameter that gives the JointState's joint names (None: no joints)
    joints: Optional[str]
    #: the :class:`ujoint_ros.model.JointSolution` fields it carries, in the encoder's order;
    #: 'cross_joints' is the URDF macro's joint state (:mod:`ujoint_ros.urdf_joints`)
    carries: tuple
    #: :data:`ALWAYS` or :data:`WITH_EFFORT`
    when: str


#: The outputs the model computes for each input, in the node's publishing order: what the node
#: publishes lazily, the replay writes and a fixture records; not markers nor diagnostics.
#: The wrenches carry their moment as the torque, with a zero force.
OUTPUTS = (
    Output(OUTPUT_JOINT_STATES, JOINT_STATE, None, cdr.SingleJointStateEncoder, 'output_joint',
           ('output_angle', 'output_speed', 'output_torque'), ALWAYS),
    Output(CROSS_ORIENTATION, QUATERNION_STAMPED, 'base_frame', cdr.QuaternionStampedEncoder,
           None, ('cross_quaternion',), ALWAYS),
    Output(CROSS_WRENCH, WRENCH_STAMPED, 'cross_frame', cdr.WrenchStampedEncoder, None,
           ('cross_moment',), ALWAYS),
    Output(INPUT_SHAFT_WRENCH, WRENCH_STAMPED, 'base_frame', cdr.WrenchStampedEncoder, None,
           ('input_shaft_moment',), WITH_EFFORT),
    Output(OUTPUT_SHAFT_WRENCH, WRENCH_STAMPED, 'base_frame', cdr.WrenchStampedEncoder, None,
           ('output_shaft_moment',), WITH_EFFORT),
    Output(CROSS_JOINT_STATES, JOINT_STATE, None, cdr.MultiJointStateEncoder, 'urdf_prefix',
           ('cross_joints',), ALWAYS),
)
#: The names alone of :data:`OUTPUTS`.
OUTPUT_NAMES = tuple(output.name for output in OUTPUTS)
#: The fields of the model's output state alone (``CardanJoint.output_state``): an output that
#: carries no other needs no full solution.
STATE_FIELDS = frozenset(('output_angle', 'output_speed', 'output_torque'))

_NAMESPACE_TOKEN = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')


def output_joint_names(output: Output, values: Mapping[str, Any]) -> Tuple[str, ...]:
    """Return the joint names of a JointState ``output`` for the node's parameter ``values``."""
    if output.joints == 'output_joint':
        return (values['output_joint'],)
    if output.joints == 'urdf_prefix':
        return joint_names(values['urdf_prefix'])
    return ()


def make_encoder(output: Output, values: Mapping[str, Any]) -> Any:
    """Return the cdr encoder of ``output`` for the node's parameter ``values`` (by name)."""
    frame_id = values[output.frame] if output.frame else ''
    if output.encoder is cdr.SingleJointStateEncoder:
        return output.encoder(frame_id, *output_joint_names(output, values))
    if output.encoder is cdr.MultiJointStateEncoder:
        return output.encoder(frame_id, output_joint_names(output, values))
    return output.encoder(frame_id)


def normalize_namespace(namespace: str) -> str:
    """
    Return ``namespace`` as a ROS 2 absolute namespace ('' for the root), or raise ValueError.

    'rear', '/rear' and '/rear/' all give '/rear'; each token must be a valid ROS name token
    (letters, digits, underscores, not starting with a digit).
    """
    text = namespace.strip()
    if text in ('', '/'):
        return ''
    tokens = text.strip('/').split('/')
    for token in tokens:
        if not _NAMESPACE_TOKEN.fullmatch(token):
            raise ValueError(
                f'invalid namespace {namespace!r}: {token!r} is not a ROS name token (letters, '
                'digits and underscores, not starting with a digit; no empty tokens)')
    return '/' + '/'.join(tokens)


def output_topics(namespace: str = '') -> Dict[str, str]:
    """Return {relative name: topic} of :data:`OUTPUTS` under ``namespace`` ('' = root)."""
    prefix = namespace.rstrip('/')
    return {name: f'{prefix}/{name}' for name in OUTPUT_NAMES}


def output_namespaces(topics: Mapping[str, str]) -> List[str]:
    """
    Return the namespaces ('' = root) under which ``topics`` ({name: msgtype}) hold the outputs.

    A namespace counts when it has ``output_joint_states`` as a JointState and
    ``cross_orientation``: what every answered input gives. Sorted.
    """
    suffix = '/' + OUTPUT_JOINT_STATES
    return sorted(topic[:-len(suffix)] for topic, msgtype in topics.items()
                  if topic.endswith(suffix) and msgtype == JOINT_STATE
                  and topic[:-len(suffix)] + '/' + CROSS_ORIENTATION in topics)


def find_input_topic(topics: Mapping[str, str], namespace: str = '',
                     requested: Optional[str] = None) -> Optional[str]:
    """
    Return the node's input topic among ``topics`` ({name: msgtype}), or None if none stands out.

    ``requested`` (made absolute) if given: ValueError unless it is a JointState topic there.
    Else the only JointState topic that is no output (:func:`input_candidates`), else the
    first of ``<namespace>/input_joint_states`` and ``/joint_states`` that is there; None when
    the topics hold several others or none (the caller says which, or goes without an input).
    """
    if requested is not None:
        topic = requested if requested.startswith('/') else '/' + requested
        if topic not in topics:
            have = ', '.join(f'{name} ({topics[name]})' for name in sorted(topics))
            raise ValueError(f'no topic {topic} in the bag (it has: {have or "no topics"})')
        if topics[topic] != JOINT_STATE:
            held = topics[topic] or 'messages of unknown type'
            raise ValueError(f'topic {topic} holds {held}, not {JOINT_STATE}')
        return topic
    candidates = input_candidates(topics)
    if len(candidates) == 1:
        return candidates[0]
    for topic in (namespace.rstrip('/') + '/' + INPUT_JOINT_STATES, JOINT_STATES):
        if topic in candidates:
            return topic
    return None


def input_candidates(topics: Mapping[str, str]) -> List[str]:
    """
    Return the JointState topics of ``topics`` ({name: msgtype}) that may be an input, sorted.

    Those are all but the outputs of the nodes whose outputs ``topics`` hold
    (:func:`output_namespaces`): a replay's output has ``cross_joint_states`` beside
    ``output_joint_states``, and neither is its input; the output of a joint that is not in the
    bag (the front joint feeding a rear one) may be.
    """
    outputs = {topic for namespace in output_namespaces(topics)
               for topic in output_topics(namespace).values()}
    return sorted(name for name, msgtype in topics.items()
                  if msgtype == JOINT_STATE and name not in outputs)
