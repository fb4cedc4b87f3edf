# SPDX-License-Identifier: Apache-2.0
"""
Static check of the launch files, for what the real ``ros2 launch`` does not check.

The real launch runs every launch file in ``test_ros2_launch.py``: it refuses an executable or
package that does not exist, a launch argument outside its choices, an undeclared
LaunchConfiguration, an invalid node name, a file that does not import. What it accepts
silently is checked here, with ``generate_launch_description()`` run against stand-ins of the
launch classes (:data:`STUBS`) that only record their arguments: each Node's params files are
installed by setup.py and every parameter they or its dicts set is declared (ujoint_node's
values pass ``check_parameters``; a node ignores an undeclared one), each remap rule matches a
topic of the executable (``ujoint_ros.topics``; launch remaps a name nobody uses without a
word), no two nodes share a name, and :func:`check_chain` follows the JointStates from node to
node.
"""

from dataclasses import dataclass, field
import os
import posixpath
import re
import runpy
import sys
import traceback
import types
from unittest import mock

from conftest import REPO_ROOT
from ujoint_ros import command_node, drive, topics
from ujoint_ros.command_parameters import check_command_parameters, COMMAND_SPECS
from ujoint_ros.parameters import check_parameters, flatten_parameters, SPEC_BY_NAME
import yaml

PREFIX = '<install-prefix>'   # FindPackageShare('p') is <prefix>/share/p
_TOKEN = re.compile(r'[A-Za-z_][A-Za-z0-9_]*\Z')
#: Per executable: its declared parameters {name: default}, its topics, its JointState in, out.
DECLARED = {'ujoint_node': {spec.name: spec.default for spec in SPEC_BY_NAME.values()},
            'ujoint_drive': {name: value for name, value, _ in drive.parameter_declarations()},
            'ujoint_command': {spec.name: spec.default for spec in COMMAND_SPECS}}
#: Per executable: parameters a params file may set for another node (its ``/**`` section
#: shared with ujoint_node), which this one ignores as ROS does an undeclared parameter.
IGNORED_FROM_FILES = {'ujoint_command': DECLARED['ujoint_node']}
TOPICS = {'ujoint_node': (topics.INPUT_JOINT_STATES, *topics.OUTPUT_NAMES, topics.MARKERS,
                          topics.DIAGNOSTICS), 'ujoint_drive': (drive.TOPIC,),
          'ujoint_command': (command_node.OUTPUT_COMMAND, command_node.INPUT_COMMAND,
                             command_node.INPUT_COMMAND_ARRAY, command_node.OUTPUT_TRAJECTORY,
                             command_node.INPUT_TRAJECTORY, command_node.INPUT_JOINT_STATES,
                             command_node.DIAGNOSTICS)}
JOINT_STATES = {'ujoint_node': (topics.INPUT_JOINT_STATES, topics.OUTPUT_JOINT_STATES),
                'ujoint_drive': (None, drive.TOPIC),
                'ujoint_command': (command_node.INPUT_JOINT_STATES, None)}
STUBS = {'launch': ['LaunchDescription'], 'launch.actions': ['DeclareLaunchArgument'],
         'launch.conditions': ['IfCondition', 'UnlessCondition'],
         'launch.substitutions': ['LaunchConfiguration', 'PathJoinSubstitution'],
         'launch_ros': [], 'launch_ros.actions': ['Node'],
         'launch_ros.substitutions': ['FindPackageShare']}


class Recorded:
    """A stand-in for a launch class: it keeps what it was given."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


@dataclass
class NodeStart:
    """One Node: parameters are the defaults, then params files, then dicts; topics remapped."""

    executable: str
    name: str
    namespace: str
    enabled: bool = True
    parameters: dict = field(default_factory=dict)
    params_files: list = field(default_factory=list)   # relative to the install prefix
    topics: dict = field(default_factory=dict)   # name in the code -> name after remaps
    input_topic: str = None   # the JointState it subscribes to and publishes, remapped
    output_topic: str = None

    @property
    def fully_qualified_name(self):
        """Return ``/namespace/name``."""
        return self.namespace.rstrip('/') + '/' + self.name


@dataclass
class Report:
    """A launch file's arguments (name -> value; their choices), its Nodes, and its problems."""

    filename: str
    arguments: dict = field(default_factory=dict)
    choices: dict = field(default_factory=dict)   # name -> the declared choices, if any
    nodes: list = field(default_factory=list)
    problems: list = field(default_factory=list)

    def problem(self, what, node=None):
        """Record ``<file>: [<executable> <node>: ]<what>``."""
        where = f'{node.executable} {node.fully_qualified_name}: ' if node else ''
        self.problems.append(f'{self.filename}: {where}{what}')


def expand_name(name, namespace, node_name):
    """Return the fully qualified name of topic ``name`` of node ``node_name`` in ``namespace``."""
    expanded = (name if name.startswith('/') else f'{namespace.rstrip("/")}/{node_name}{name[1:]}'
                if name.startswith('~') else f'{namespace.rstrip("/")}/{name}')
    if not all(_TOKEN.match(token) for token in expanded[1:].split('/')):
        raise ValueError(f'{name!r} is not a valid ROS topic name')
    return expanded


def remap_name(name, namespace, node_name, remappings):
    """Return topic ``name`` after ``remappings`` [(from, to)]: the first rule that matches."""
    expanded = expand_name(name, namespace, node_name)
    for source, target in remappings:
        if expand_name(source, namespace, node_name) == expanded:
            return expand_name(target, namespace, node_name)
    return expanded


def installed_files():
    """Return {install path: repository file} of setup.py's ``data_files`` (setup.py run)."""
    calls, cwd = [], os.getcwd()
    try:
        os.chdir(REPO_ROOT)   # its globs are relative
        with mock.patch('setuptools.setup', lambda **kwargs: calls.append(kwargs)):
            runpy.run_path('setup.py')
    finally:
        os.chdir(cwd)
    return {posixpath.join(folder, posixpath.basename(source)): REPO_ROOT / source
            for folder, sources in calls[0]['data_files'] for source in sources}


def check_launch_file(path, launch_arguments=None):
    """Check the launch file at ``path``; see :func:`check_launch_text`."""
    return check_launch_text(path.read_text(), path.name, launch_arguments)


def check_launch_text(text, filename, launch_arguments=None):
    """Run a launch file, ``launch_arguments`` {name: text} given; return its :class:`Report`."""
    report, given = Report(filename), dict(launch_arguments or {})
    stubs = {module: types.ModuleType(module) for module in STUBS}
    for module, names in STUBS.items():
        stubs[module].__dict__.update({name: type(name, (Recorded,), {}) for name in names})
    try:
        with mock.patch.dict(sys.modules, stubs):
            scope = {'__name__': filename}
            exec(compile(text, filename, 'exec'), scope)
            description = scope['generate_launch_description']()
        if type(description).__name__ != 'LaunchDescription':
            raise TypeError(f'generate_launch_description() returns {description!r}')
        entities = description.args[0]
        for action in [a for a in entities if type(a).__name__ == 'DeclareLaunchArgument']:
            name, choices = action.args[0], action.kwargs.get('choices')
            report.arguments[name] = given.pop(name, action.kwargs.get('default_value'))
            report.choices[name] = choices
        report.problems += [f'{filename}: launch argument {name!r} is not declared'
                            for name in given]
        for action in [a for a in entities if type(a).__name__ == 'Node']:
            _check_node(report, action.kwargs)
    except Exception as error:   # as ros2 launch would fail
        lines = [frame.lineno for frame in traceback.extract_tb(error.__traceback__)
                 if frame.filename == filename] or ['?']
        report.problem(f'line {lines[-1]}: {type(error).__name__}: {error}')
    names = [node.fully_qualified_name for node in report.nodes]
    report.problems += [f'{filename}: {names.count(name)} nodes are named {name}'
                        for name in sorted({name for name in names if names.count(name) > 1})]
    return report


def _text(report, value):
    """Return the text that a substitution, or a list of text and substitutions, gives."""
    kind = type(value).__name__
    if isinstance(value, (str, list)):
        return value if isinstance(value, str) else ''.join(_text(report, v) for v in value)
    if kind == 'LaunchConfiguration' and value.args[0] not in report.arguments:
        raise ValueError(f'LaunchConfiguration({value.args[0]!r}) has no DeclareLaunchArgument')
    return {'LaunchConfiguration': lambda: _text(report, report.arguments[value.args[0]]),
            'PathJoinSubstitution': lambda: posixpath.join(
                *(_text(report, part) for part in value.args[0])),
            'FindPackageShare': lambda: f'{PREFIX}/share/{value.args[0]}'}[kind]()


def _check_node(report, keywords):
    text = {key: _text(report, keywords.get(key, '')) for key in (
        'package', 'executable', 'name', 'namespace')}
    node = NodeStart(text['executable'], text['name'], '/' + text['namespace'].strip('/'))
    report.nodes.append(node)
    if 'condition' in keywords:   # IfCondition or UnlessCondition
        word = _text(report, keywords['condition'].args[0]).lower() in ('true', '1')
        node.enabled = word != (type(keywords['condition']).__name__ == 'UnlessCondition')
    node.parameters = {**DECLARED.get(node.executable, {}), 'use_sim_time': False}
    for entry in keywords.get('parameters', []):
        from_file = not isinstance(entry, dict)
        for name, value in _parameters(report, node, entry).items():
            if name not in node.parameters and from_file and name in IGNORED_FROM_FILES.get(
                    node.executable, ()):
                continue
            if name not in node.parameters:
                report.problem(f'parameter {name!r} is not declared by {node.executable}', node)
            node.parameters[name] = value
    if node.executable == 'ujoint_node':
        try:
            check_parameters({k: v for k, v in node.parameters.items() if k != 'use_sim_time'})
        except ValueError as error:
            report.problem(f'ujoint_node would refuse its parameters: {error}', node)
    if node.executable == 'ujoint_command':
        try:
            check_command_parameters({k: v for k, v in node.parameters.items()
                                      if k != 'use_sim_time'})
        except ValueError as error:
            report.problem(f'ujoint_command would refuse its parameters: {error}', node)
    rules = [tuple(_text(report, side) for side in rule) for rule in keywords.get(
        'remappings', [])]
    own = TOPICS.get(node.executable, ())
    for source, target in rules:
        if expand_name(source, node.namespace, node.name) not in {
                expand_name(name, node.namespace, node.name) for name in own}:
            report.problem(f'remapping {source}:={target} matches no topic of '
                           f'{node.executable}', node)
    node.topics = {name: remap_name(name, node.namespace, node.name, rules) for name in own}
    node.input_topic, node.output_topic = (node.topics.get(name) for name in JOINT_STATES.get(
        node.executable, (None, None)))


def _parameters(report, node, entry):
    """Return the {name: value} that one entry of ``parameters=`` sets for ``node``."""
    if isinstance(entry, dict):   # launch_ros reads a substitution's text as YAML
        return {name: yaml.safe_load(_text(report, value)) if isinstance(value, Recorded)
                else value for name, value in flatten_parameters(entry).items()}
    path = posixpath.normpath(_text(report, entry))
    node.params_files.append(path[len(PREFIX) + 1:] if path.startswith(PREFIX) else path)
    source = installed_files().get(node.params_files[-1])
    if source is None or not source.is_file():
        report.problem(f'params file {node.params_files[-1]} is not installed by setup.py', node)
        return {}
    document, values = yaml.safe_load(source.read_text()) or {}, {}
    wanted = {'/**', node.name, node.fully_qualified_name, node.fully_qualified_name[1:]}
    for key in [key for key in document if key in wanted]:   # in the file's order, as ROS
        values.update(flatten_parameters(document[key]['ros__parameters']))
    return values


def check_chain(report, nodes):
    """Check that each Node's JointState output is the next one's input."""
    for before, after in zip(nodes, nodes[1:]):
        if before.output_topic != after.input_topic:
            report.problem(f'input {after.input_topic} is not the output {before.output_topic} '
                           f'of {before.fully_qualified_name}', after)


def check_double_cardan(report):
    """Check the chain drive -> front joint -> rear joint of a double Cardan launch file."""
    joints = [node for node in report.nodes if node.executable == 'ujoint_node']
    drives = [node for node in report.nodes if node.executable == 'ujoint_drive']
    if len(joints) != 2:
        return report.problem(f'a double Cardan shaft needs 2 ujoint_node, not {len(joints)}')
    check_chain(report, drives[:1] + joints)
