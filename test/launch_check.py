# SPDX-License-Identifier: Apache-2.0
"""
Static check of the package's launch files: read with ``ast``, never imported nor run.

ROS's ``launch`` and ``launch_ros`` are not installed here (the PyPI package named ``launch`` is
an unrelated program), so a launch file is evaluated by a small interpreter that understands
exactly the part of the API the package's launch files use: ``LaunchDescription``,
``DeclareLaunchArgument``, ``LaunchConfiguration``, ``PathJoinSubstitution``,
``FindPackageShare``, ``IfCondition``/``UnlessCondition`` and ``launch_ros.actions.Node``,
with literals, names bound to them, ``math`` constants and arithmetic. Anything else is reported
as not checkable rather than skipped.

Every launch argument takes its declared default. What each ``Node`` starts is then checked
against the package itself:

- ``package`` is this package and ``executable`` a console_script of setup.py;
- every parameter given in a dict is one the executable declares (``use_sim_time`` too), and
  every parameter a params file sets for the node is one as well; for ``ujoint_node`` the
  effective values pass ``ujoint_ros.parameters.check_parameters``;
- every params file resolves inside the install prefix to a file that setup.py's
  ``data_files`` installs from a file that exists in the repository;
- remaps follow the ROS 2 rules (both sides of ``from:=to`` are expanded to fully qualified
  names in the node's namespace, ``~`` is the node's own name, the first rule that matches
  wins), and each rule matches one of the topics the executable's module creates.

The topics an executable uses are read from its module (``create_publisher`` and
``create_subscription`` calls), the parameters it declares from ``ujoint_ros.parameters`` and
``ujoint_ros.drive``. Every problem is one line: ``<file>: <Node> ...: <what is wrong>``.
"""

import ast
from dataclasses import dataclass, field
import glob
import math
import posixpath
import re
from typing import Optional

from conftest import console_scripts, PACKAGE_NAME, REPO_ROOT
from ujoint_ros.drive import parameter_declarations
from ujoint_ros.parameters import check_parameters, flatten_parameters, SPEC_BY_NAME
import yaml

#: Stands for the install prefix that FindPackageShare looks in (``<prefix>/share/<pkg>``).
INSTALL_PREFIX = '<install-prefix>'

#: Fully qualified names of the launch API that :class:`_Interpreter` understands.
LAUNCH_DESCRIPTION = 'launch.LaunchDescription'
DECLARE_LAUNCH_ARGUMENT = 'launch.actions.DeclareLaunchArgument'
IF_CONDITION = 'launch.conditions.IfCondition'
UNLESS_CONDITION = 'launch.conditions.UnlessCondition'
LAUNCH_CONFIGURATION = 'launch.substitutions.LaunchConfiguration'
PATH_JOIN_SUBSTITUTION = 'launch.substitutions.PathJoinSubstitution'
NODE = 'launch_ros.actions.Node'
FIND_PACKAGE_SHARE = 'launch_ros.substitutions.FindPackageShare'

#: The same classes under the submodules that define them, as some launch files import them.
_ALIASES = {
    'launch.launch_description.LaunchDescription': LAUNCH_DESCRIPTION,
    'launch.actions.declare_launch_argument.DeclareLaunchArgument': DECLARE_LAUNCH_ARGUMENT,
    'launch.conditions.if_condition.IfCondition': IF_CONDITION,
    'launch.conditions.unless_condition.UnlessCondition': UNLESS_CONDITION,
    'launch.substitutions.launch_configuration.LaunchConfiguration': LAUNCH_CONFIGURATION,
    'launch.substitutions.path_join_substitution.PathJoinSubstitution': PATH_JOIN_SUBSTITUTION,
    'launch_ros.actions.node.Node': NODE,
    'launch_ros.substitutions.find_package_share.FindPackageShare': FIND_PACKAGE_SHARE,
}

#: Node keyword arguments the checker reads; any other keyword is reported.
_NODE_KEYWORDS = frozenset({
    'package', 'executable', 'name', 'namespace', 'parameters', 'remappings', 'output',
    'condition', 'emulate_tty', 'respawn', 'respawn_delay', 'arguments'})

#: The words IfCondition/UnlessCondition accept (launch's evaluate_condition_expression).
_CONDITION_WORDS = {'true': True, '1': True, 'false': False, '0': False}

#: One token of a ROS name: letters, digits and underscores, not starting with a digit.
_TOKEN = re.compile(r'[A-Za-z_][A-Za-z0-9_]*\Z')

#: Every rclpy node declares this one itself.
USE_SIM_TIME = 'use_sim_time'


class NotCheckable(Exception):
    """Launch-file code that the static interpreter does not understand (with its line)."""


@dataclass(frozen=True)
class LaunchConfigurationValue:
    """``LaunchConfiguration(name)``: the value of a launch argument."""

    name: str
    line: int


@dataclass(frozen=True)
class PathJoinValue:
    """``PathJoinSubstitution([...])``: its parts joined like ``os.path.join``."""

    parts: tuple


@dataclass(frozen=True)
class PackageShareValue:
    """``FindPackageShare(package)``: ``<prefix>/share/<package>``."""

    package: str


@dataclass(frozen=True)
class ConditionValue:
    """``IfCondition(expression)`` (``negate`` False) or ``UnlessCondition`` (True)."""

    expression: object
    negate: bool


@dataclass
class ArgumentAction:
    """``DeclareLaunchArgument(name, default_value=..., choices=...)``."""

    name: str
    default: object
    choices: Optional[list]
    line: int


@dataclass
class NodeAction:
    """``Node(...)``: its keyword arguments, evaluated but not resolved."""

    keywords: dict
    line: int


@dataclass
class LaunchDescriptionValue:
    """``LaunchDescription([...])``: the entities it starts with."""

    entities: list
    line: int


@dataclass
class NodeReport:
    """One Node of a launch file, resolved with every launch argument at its default."""

    index: int
    line: int
    executable: Optional[str] = None
    name: Optional[str] = None
    namespace: Optional[str] = None
    #: launch argument defaults applied: is the node started by default?
    enabled: bool = True
    #: effective parameter values: declared defaults, then params files, then dicts
    parameters: dict = field(default_factory=dict)
    #: params files as paths relative to the install prefix (``share/<pkg>/...``)
    params_files: list = field(default_factory=list)
    #: the executable's topics: name in its code -> fully qualified name after remaps
    topics: dict = field(default_factory=dict)
    #: fully qualified names of its sensor_msgs/JointState subscription and publisher
    input_topic: Optional[str] = None
    output_topic: Optional[str] = None

    @property
    def fully_qualified_name(self):
        """Return ``/namespace/name``, or None while either is unknown."""
        if self.name is None or self.namespace is None:
            return None
        return self.namespace.rstrip('/') + '/' + self.name

    @property
    def label(self):
        """Say which Node this is in a problem message."""
        text = f'Node #{self.index} (line {self.line}'
        if self.executable is not None:
            text += f', {self.executable}'
        if self.fully_qualified_name is not None:
            text += f' {self.fully_qualified_name}'
        return text + ')'


@dataclass
class LaunchFileReport:
    """What a launch file starts, and every problem found in it."""

    filename: str
    arguments: dict = field(default_factory=dict)
    nodes: list = field(default_factory=list)
    problems: list = field(default_factory=list)

    def problem(self, what, node=None):
        """Record one problem, prefixed with the file and, if given, the Node."""
        where = self.filename if node is None else f'{self.filename}: {node.label}'
        self.problems.append(f'{where}: {what}')


# --- The package: executables, their parameters and topics, installed data files. ---


def installed_data_files(setup_py=None):
    """
    Return ``{path relative to the install prefix: source Path}`` of setup.py's data_files.

    Read with ``ast``: literals, module-level names, ``+`` and ``glob('pattern')`` (evaluated
    in the repository root, as setup.py runs there).
    """
    path = REPO_ROOT / 'setup.py' if setup_py is None else setup_py
    tree = ast.parse(path.read_text(), filename=str(path))
    names = {}

    def value(node):
        if isinstance(node, ast.Constant):
            return node.value
        if isinstance(node, ast.Name) and node.id in names:
            return names[node.id]
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Add):
            return value(node.left) + value(node.right)
        if isinstance(node, (ast.List, ast.Tuple)):
            return [value(element) for element in node.elts]
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                and node.func.id == 'glob' and len(node.args) == 1):
            pattern = value(node.args[0])
            return sorted(posixpath.relpath(found, REPO_ROOT.as_posix())
                          for found in glob.glob(str(REPO_ROOT / pattern)))
        raise ValueError(f'setup.py line {node.lineno}: not understood: {ast.unparse(node)}')

    for statement in tree.body:
        if (isinstance(statement, ast.Assign) and len(statement.targets) == 1
                and isinstance(statement.targets[0], ast.Name)):
            try:
                names[statement.targets[0].id] = value(statement.value)
            except ValueError:
                pass
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, 'id', None) == 'setup':
            for keyword in node.keywords:
                if keyword.arg == 'data_files':
                    installed = {}
                    for destination, sources in value(keyword.value):
                        for source in sources:
                            target = posixpath.join(destination, posixpath.basename(source))
                            installed[target] = REPO_ROOT / source
                    return installed
    raise KeyError('setup() in setup.py has no data_files')


def declared_parameters(executable):
    """
    Return ``{name: default}`` of every parameter ``executable`` declares, or None if unknown.

    ``ujoint_node``: ``ujoint_ros.parameters.SPEC_BY_NAME``; ``ujoint_drive``:
    ``ujoint_ros.drive.parameter_declarations()``; both plus ``use_sim_time`` (False).
    """
    if executable == 'ujoint_node':
        declared = {name: spec.default for name, spec in SPEC_BY_NAME.items()}
    elif executable == 'ujoint_drive':
        declared = {name: default for name, default, _ in parameter_declarations()}
    else:
        return None
    declared[USE_SIM_TIME] = False
    return declared


def executable_topics(executable, scripts=None):
    """
    Return ``[(kind, message type, name in code)]`` of what ``executable``'s module creates.

    ``kind`` is ``'publisher'`` or ``'subscription'``. Read with ``ast`` from the module of the
    console_script's entry point: every ``create_publisher(Type, name, ...)``,
    ``create_subscription(Type, name, ...)`` and ``InputThread(node, Type, name, ...)`` whose
    name is a string or a module-level string constant.
    """
    scripts = console_scripts() if scripts is None else scripts
    module = scripts[executable].partition(':')[0]
    path = REPO_ROOT.joinpath(*module.split('.')).with_suffix('.py')
    tree = ast.parse(path.read_text(), filename=str(path))
    constants = {}
    for statement in tree.body:
        if (isinstance(statement, ast.Assign) and len(statement.targets) == 1
                and isinstance(statement.targets[0], ast.Name)
                and isinstance(statement.value, ast.Constant)
                and isinstance(statement.value.value, str)):
            constants[statement.targets[0].id] = statement.value.value
    topics = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        if (isinstance(node.func, ast.Attribute)
                and node.func.attr in ('create_publisher', 'create_subscription')
                and len(node.args) >= 2):
            kind = 'publisher' if node.func.attr == 'create_publisher' else 'subscription'
            type_node, name_node = node.args[0], node.args[1]
        elif (isinstance(node.func, ast.Name) and node.func.id == 'InputThread'
              and len(node.args) >= 3):
            # InputThread(node, Type, name, ...) subscribes on a thread of its own.
            kind = 'subscription'
            type_node, name_node = node.args[1], node.args[2]
        else:
            continue
        if isinstance(name_node, ast.Constant) and isinstance(name_node.value, str):
            name = name_node.value
        elif isinstance(name_node, ast.Name) and name_node.id in constants:
            name = constants[name_node.id]
        else:
            continue
        type_name = ast.unparse(type_node).rpartition('.')[2]
        topics.append((kind, type_name, name))
    return topics


# --- ROS 2 names. ---


def validate_namespace(namespace):
    """Return ``namespace`` made absolute the way launch_ros does; raise ValueError if bad."""
    absolute = namespace if namespace.startswith('/') else '/' + namespace
    if absolute != '/':
        tokens = absolute[1:].split('/')
        if not all(_TOKEN.match(token) for token in tokens):
            raise ValueError(f'namespace {namespace!r} is not a valid ROS namespace')
    return absolute


def expand_name(name, namespace, node_name):
    """
    Return the fully qualified name of a topic ``name`` used by node ``node_name``.

    ``/a/b`` stays as is; ``~`` and ``~/x`` are the node's own name (``/ns/node``, ``/ns/node/x``);
    any other name is relative and goes into ``namespace`` (absolute, ``/`` for the root).
    """
    node = namespace.rstrip('/') + '/' + node_name
    if name.startswith('/'):
        expanded = name
    elif name == '~':
        expanded = node
    elif name.startswith('~/'):
        expanded = node + name[1:]
    else:
        expanded = namespace.rstrip('/') + '/' + name
    tokens = expanded[1:].split('/')
    if not all(_TOKEN.match(token) for token in tokens):
        raise ValueError(f'{name!r} is not a valid ROS topic name')
    return expanded


def remap_name(name, namespace, node_name, remappings):
    """
    Return the fully qualified name of topic ``name`` after the node's ``remappings``.

    ``remappings`` is ``[(from, to)]`` as given to the node: both sides of each rule are expanded
    in the node's namespace, the topic's expanded name is compared with each rule's ``from`` in
    order and the first match gives the (expanded) ``to``.
    """
    expanded = expand_name(name, namespace, node_name)
    for source, target in remappings:
        if expand_name(source, namespace, node_name) == expanded:
            return expand_name(target, namespace, node_name)
    return expanded


def params_file_section_applies(key, fully_qualified_name):
    """Say whether a params file's top-level ``key`` applies to the node of that name."""
    key = key if key.startswith('/') else '/' + key
    pattern = ''
    for token in key[1:].split('/'):
        if token == '**':
            pattern += '(/[^/]+)*'
        elif token == '*':
            pattern += '/[^/]+'
        else:
            pattern += '/' + re.escape(token)
    return re.fullmatch(pattern, fully_qualified_name) is not None


# --- The interpreter: launch-file AST -> the values above. ---


class _Interpreter:
    """Evaluate the expressions of one launch file into launch values, collecting uses."""

    def __init__(self, tree):
        self.imports = {}
        self.module_names = {}
        self.local_names = {}
        #: every LaunchConfiguration and every Node made while evaluating, in order
        self.configurations = []
        self.node_actions = []
        for statement in tree.body:
            if isinstance(statement, ast.Import):
                for alias in statement.names:
                    if alias.asname is not None:
                        self.imports[alias.asname] = alias.name
                    else:
                        top = alias.name.partition('.')[0]
                        self.imports[top] = top
            elif isinstance(statement, ast.ImportFrom) and statement.level == 0:
                for alias in statement.names:
                    self.imports[alias.asname or alias.name] = (
                        f'{statement.module}.{alias.name}')
            elif (isinstance(statement, ast.Assign) and len(statement.targets) == 1
                    and isinstance(statement.targets[0], ast.Name)):
                self.module_names[statement.targets[0].id] = statement.value

    def qualified_name(self, node):
        """Return the dotted name an expression like ``a.b.C`` stands for through imports."""
        if isinstance(node, ast.Name):
            if node.id not in self.imports:
                return None
            name = self.imports[node.id]
        elif isinstance(node, ast.Attribute):
            base = self.qualified_name(node.value)
            if base is None:
                return None
            name = f'{base}.{node.attr}'
        else:
            return None
        return _ALIASES.get(name, name)

    def run_function(self, function):
        """Run the statements of ``generate_launch_description``; return what it returns."""
        for statement in function.body:
            if (isinstance(statement, ast.Expr) and isinstance(statement.value, ast.Constant)
                    and isinstance(statement.value.value, str)):
                continue
            if (isinstance(statement, ast.Assign) and len(statement.targets) == 1
                    and isinstance(statement.targets[0], ast.Name)):
                self.local_names[statement.targets[0].id] = self.evaluate(statement.value)
            elif isinstance(statement, ast.Return) and statement.value is not None:
                return self.evaluate(statement.value)
            else:
                raise NotCheckable(
                    f'line {statement.lineno}: statement not checkable statically: '
                    f'{ast.unparse(statement).splitlines()[0]}')
        raise NotCheckable(f'line {function.lineno}: generate_launch_description returns nothing')

    def evaluate(self, node):
        """Return the launch value of expression ``node``; raise NotCheckable if unknown."""
        if isinstance(node, ast.Constant):
            return node.value
        if isinstance(node, ast.List):
            return [self.evaluate(element) for element in node.elts]
        if isinstance(node, ast.Tuple):
            return tuple(self.evaluate(element) for element in node.elts)
        if isinstance(node, ast.Dict):
            if any(key is None for key in node.keys):
                raise NotCheckable(f'line {node.lineno}: ** in a dict is not checkable')
            return {self.evaluate(key): self.evaluate(value)
                    for key, value in zip(node.keys, node.values)}
        if isinstance(node, ast.Name):
            if node.id in self.local_names:
                return self.local_names[node.id]
            if node.id in self.module_names:
                return self.evaluate(self.module_names[node.id])
            raise NotCheckable(f'line {node.lineno}: name {node.id!r} is not known statically')
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            operand = self.evaluate(node.operand)
            if isinstance(operand, (int, float)) and not isinstance(operand, bool):
                return -operand if isinstance(node.op, ast.USub) else operand
        if isinstance(node, ast.BinOp):
            return self._binary(node)
        if isinstance(node, ast.Attribute):
            name = self.qualified_name(node)
            if name is not None and name.startswith('math.') and name.count('.') == 1:
                constant = getattr(math, name[5:], None)
                if isinstance(constant, float):
                    return constant
        if isinstance(node, ast.Call):
            return self._call(node)
        raise NotCheckable(
            f'line {node.lineno}: expression not checkable statically: {ast.unparse(node)}')

    def _binary(self, node):
        left, right = self.evaluate(node.left), self.evaluate(node.right)
        numbers = all(isinstance(value, (int, float)) and not isinstance(value, bool)
                      for value in (left, right))
        operations = {ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b,
                      ast.Mult: lambda a, b: a * b, ast.Div: lambda a, b: a / b}
        if numbers and type(node.op) in operations:
            return operations[type(node.op)](left, right)
        if isinstance(node.op, ast.Add) and isinstance(left, str) and isinstance(right, str):
            return left + right
        raise NotCheckable(
            f'line {node.lineno}: expression not checkable statically: {ast.unparse(node)}')

    def _call(self, node):
        name = self.qualified_name(node.func)
        args = [self.evaluate(argument) for argument in node.args]
        if any(keyword.arg is None for keyword in node.keywords):
            raise NotCheckable(f'line {node.lineno}: **kwargs is not checkable statically')
        keywords = {keyword.arg: self.evaluate(keyword.value) for keyword in node.keywords}

        def argument(position, keyword, default=None):
            if len(args) > position:
                return args[position]
            return keywords.get(keyword, default)

        if name == LAUNCH_DESCRIPTION:
            return LaunchDescriptionValue(list(argument(0, 'initial_entities', [])), node.lineno)
        if name == DECLARE_LAUNCH_ARGUMENT:
            return ArgumentAction(argument(0, 'name'), keywords.get('default_value'),
                                  keywords.get('choices'), node.lineno)
        if name == LAUNCH_CONFIGURATION:
            if 'default' in keywords or len(args) > 1:
                raise NotCheckable(
                    f'line {node.lineno}: LaunchConfiguration(default=...) hides a missing '
                    'DeclareLaunchArgument; declare the argument instead')
            value = LaunchConfigurationValue(argument(0, 'variable_name'), node.lineno)
            self.configurations.append(value)
            return value
        if name == PATH_JOIN_SUBSTITUTION:
            return PathJoinValue(tuple(argument(0, 'substitutions')))
        if name == FIND_PACKAGE_SHARE:
            return PackageShareValue(argument(0, 'package'))
        if name in (IF_CONDITION, UNLESS_CONDITION):
            return ConditionValue(argument(0, 'predicate_expression'),
                                  negate=name == UNLESS_CONDITION)
        if name == NODE:
            if args:
                raise NotCheckable(f'line {node.lineno}: Node() takes keyword arguments only')
            unknown = sorted(set(keywords) - _NODE_KEYWORDS)
            if unknown:
                raise NotCheckable(
                    f'line {node.lineno}: Node keyword(s) {unknown} not checkable statically')
            action = NodeAction(keywords, node.lineno)
            self.node_actions.append(action)
            return action
        shown = name if name is not None else ast.unparse(node.func)
        raise NotCheckable(f'line {node.lineno}: call of {shown} is not checkable statically')


# --- Resolution with every launch argument at its default. ---


def _is_substitution(value):
    return isinstance(value, (LaunchConfigurationValue, PathJoinValue, PackageShareValue))


def resolve_text(value, arguments, seen=()):
    """
    Return the string a text value (substitutions included) takes with default arguments.

    ``arguments`` maps launch argument names to :class:`ArgumentAction`. Raises ValueError for
    an undeclared argument or one without a default.
    """
    if isinstance(value, str):
        return value
    if isinstance(value, LaunchConfigurationValue):
        if value.name in seen:
            raise ValueError(f'launch argument {value.name!r} refers to itself')
        declared = arguments.get(value.name)
        if declared is None:
            raise ValueError(f'launch argument {value.name!r} is not declared')
        if declared.default is None:
            raise ValueError(f'launch argument {value.name!r} has no default')
        return resolve_text(declared.default, arguments, seen + (value.name,))
    if isinstance(value, PackageShareValue):
        return f'{INSTALL_PREFIX}/share/{value.package}'
    if isinstance(value, PathJoinValue):
        return posixpath.join(*[resolve_text(part, arguments, seen) for part in value.parts])
    if isinstance(value, (list, tuple)):
        return ''.join(resolve_text(part, arguments, seen) for part in value)
    raise ValueError(f'{value!r} is not text')


def resolve_parameter_value(value, arguments):
    """
    Return a parameter value as launch_ros hands it to the node, with default arguments.

    As launch_ros does: a substitution (or a list of text holding one) is performed and the
    result read as YAML (``'false'`` becomes False, ``'0.5'`` 0.5); literals stay as they are.
    """
    if _is_substitution(value):
        return yaml.safe_load(resolve_text(value, arguments))
    if isinstance(value, (list, tuple)):
        if any(_is_substitution(item) for item in value):
            return yaml.safe_load(resolve_text(value, arguments))
        return [resolve_parameter_value(item, arguments) for item in value]
    return value


def _type_matches(value, default):
    """Say whether a parameter value has the type the declared default fixes."""
    if isinstance(default, bool):
        return isinstance(value, bool)
    if isinstance(default, float):
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if isinstance(default, int):
        return isinstance(value, int) and not isinstance(value, bool)
    if isinstance(default, str):
        return isinstance(value, str)
    if isinstance(default, list):
        return isinstance(value, (list, tuple))
    return True


# --- The check. ---


def check_launch_text(text, filename, launch_arguments=None, scripts=None, data_files=None):
    """
    Check one launch file's source ``text``; return its :class:`LaunchFileReport`.

    ``filename`` names it in every problem. ``launch_arguments`` (``{name: text}``, as
    ``ros2 launch ... name:=text`` gives) replace the declared defaults; every other argument
    takes its default. ``scripts`` (console_scripts) and ``data_files``
    (:func:`installed_data_files`) default to what setup.py says.
    """
    report = LaunchFileReport(filename)
    scripts = console_scripts() if scripts is None else scripts
    data_files = installed_data_files() if data_files is None else data_files
    try:
        tree = ast.parse(text, filename=filename)
    except SyntaxError as error:
        report.problem(f'line {error.lineno}: syntax error: {error.msg}')
        return report
    functions = [statement for statement in tree.body
                 if isinstance(statement, ast.FunctionDef)
                 and statement.name == 'generate_launch_description']
    if not functions:
        report.problem('defines no generate_launch_description()')
        return report
    function = functions[-1]
    if function.args.args or function.args.posonlyargs or function.args.kwonlyargs:
        report.problem(f'line {function.lineno}: generate_launch_description() takes arguments')
    interpreter = _Interpreter(tree)
    try:
        description = interpreter.run_function(function)
    except NotCheckable as error:
        report.problem(str(error))
        return report
    if not isinstance(description, LaunchDescriptionValue):
        report.problem(f'generate_launch_description() returns {type(description).__name__}, '
                       'not a LaunchDescription')
        return report

    node_actions = []
    for entity in description.entities:
        if isinstance(entity, ArgumentAction):
            if entity.name in report.arguments:
                report.problem(f'line {entity.line}: launch argument {entity.name!r} '
                               'declared twice')
            report.arguments[entity.name] = entity
            if entity.name in (launch_arguments or {}):
                report.arguments[entity.name] = ArgumentAction(
                    entity.name, launch_arguments[entity.name], entity.choices, entity.line)
        elif isinstance(entity, NodeAction):
            node_actions.append(entity)
        else:
            report.problem(f'line {description.line}: LaunchDescription entity {entity!r} is '
                           'not an action the checker knows')
    for action in interpreter.node_actions:
        if not any(action is entity for entity in description.entities):
            report.problem(f'line {action.line}: Node is made but not in the LaunchDescription')
    for name in sorted(set(launch_arguments or {}) - set(report.arguments)):
        report.problem(f'launch argument {name!r} given but not declared')
    _check_arguments(report, interpreter.configurations)
    for index, action in enumerate(node_actions, start=1):
        node = NodeReport(index=index, line=action.line)
        report.nodes.append(node)
        _check_node(report, node, action.keywords, scripts, data_files)
    names = [node.fully_qualified_name for node in report.nodes
             if node.fully_qualified_name is not None]
    for name in sorted({name for name in names if names.count(name) > 1}):
        report.problem(f'{names.count(name)} nodes are named {name}')
    return report


def check_launch_file(path, **kwargs):
    """Check the launch file at ``path`` (named relative to the repository in problems)."""
    try:
        filename = str(path.relative_to(REPO_ROOT))
    except ValueError:
        filename = str(path)
    return check_launch_text(path.read_text(), filename, **kwargs)


def _check_arguments(report, configurations):
    used = set()
    for configuration in configurations:
        used.add(configuration.name)
        if configuration.name not in report.arguments:
            report.problem(f'line {configuration.line}: LaunchConfiguration('
                           f'{configuration.name!r}) has no DeclareLaunchArgument in the '
                           'LaunchDescription')
    for name, argument in report.arguments.items():
        if not isinstance(name, str) or not name:
            report.problem(f'line {argument.line}: launch argument name {name!r} is not a '
                           'string')
            continue
        if name not in used:
            report.problem(f'line {argument.line}: launch argument {name!r} is declared but '
                           'never used')
        if argument.default is None:
            continue
        try:
            default = resolve_text(argument.default, report.arguments)
        except ValueError as error:
            report.problem(f'line {argument.line}: default of launch argument {name!r}: '
                           f'{error}')
            continue
        if argument.choices is not None and default not in argument.choices:
            report.problem(f'line {argument.line}: default {default!r} of launch argument '
                           f'{name!r} is not one of its choices {argument.choices}')


def _literal_text(report, node, keywords, key):
    """Return a Node keyword resolved to text, or None (with a problem) if it cannot be."""
    try:
        return resolve_text(keywords[key], report.arguments)
    except (KeyError, ValueError) as error:
        what = 'missing' if isinstance(error, KeyError) else error
        report.problem(f'{key}: {what}', node)
        return None


def _check_node(report, node, keywords, scripts, data_files):
    executable = _literal_text(report, node, keywords, 'executable')
    if executable is not None and executable not in scripts:
        report.problem(f'executable {executable!r} is not a console_script of setup.py '
                       f'({", ".join(sorted(scripts))})', node)
        executable = None
    node.executable = executable
    if 'name' not in keywords:
        report.problem('has no name=: the node name would come from the executable', node)
    else:
        node.name = _literal_text(report, node, keywords, 'name')
        if node.name is not None and not _TOKEN.match(node.name):
            report.problem(f'name {node.name!r} is not a valid node name', node)
            node.name = None
    namespace = resolve_text(keywords.get('namespace', ''), report.arguments) \
        if _resolvable(keywords.get('namespace', ''), report.arguments) else None
    if namespace is None:
        report.problem('namespace does not resolve with the default launch arguments', node)
    else:
        try:
            node.namespace = validate_namespace(namespace)
        except ValueError as error:
            report.problem(str(error), node)
    package = _literal_text(report, node, keywords, 'package')
    if package is not None and package != PACKAGE_NAME:
        report.problem(f'package is {package!r}, not {PACKAGE_NAME!r}', node)
    condition = keywords.get('condition')
    if condition is not None:
        node.enabled = _condition_default(report, node, condition)
    if executable is None:
        return
    declared = declared_parameters(executable)
    if declared is None:
        report.problem(f'executable {executable!r} has no known parameter declarations '
                       '(add it to launch_check.declared_parameters)', node)
        return
    node.parameters = dict(declared)
    _check_parameters(report, node, keywords.get('parameters', []), declared, data_files)
    if node.name is not None and node.namespace is not None:
        _check_remappings(report, node, keywords.get('remappings', []), scripts)


def _resolvable(value, arguments):
    try:
        resolve_text(value, arguments)
    except ValueError:
        return False
    return True


def _condition_default(report, node, condition):
    if not isinstance(condition, ConditionValue):
        report.problem(f'condition {condition!r} is not an IfCondition/UnlessCondition', node)
        return True
    try:
        word = resolve_text(condition.expression, report.arguments)
    except ValueError as error:
        report.problem(f'condition: {error}', node)
        return True
    if word.strip().lower() not in _CONDITION_WORDS:
        report.problem(f'condition expression {word!r} is none of true, false, 1, 0', node)
        return True
    return _CONDITION_WORDS[word.strip().lower()] != condition.negate


def _check_parameters(report, node, parameters, declared, data_files):
    if not isinstance(parameters, list):
        report.problem('parameters= is not a list', node)
        return
    for entry in parameters:
        if isinstance(entry, dict):
            given = {}
            for name, value in flatten_parameters(entry).items():
                try:
                    given[name] = resolve_parameter_value(value, report.arguments)
                except ValueError as error:
                    report.problem(f'parameter {name!r}: {error}', node)
            source = 'dict'
        else:
            given = _params_file_values(report, node, entry, data_files)
            source = f'params file {node.params_files[-1]}' if node.params_files else None
            if given is None:
                continue
        for name, value in given.items():
            if name not in declared:
                report.problem(f'parameter {name!r} (from the {source}) is not declared by '
                               f'{node.executable}', node)
            elif not _type_matches(value, declared[name]):
                report.problem(f'parameter {name!r} = {value!r} (from the {source}) is not of '
                               f'the type of its default {declared[name]!r}', node)
            else:
                node.parameters[name] = value
    if node.executable == 'ujoint_node':
        values = {name: value for name, value in node.parameters.items()
                  if name != USE_SIM_TIME}
        try:
            check_parameters(values)
        except ValueError as error:
            report.problem(f'ujoint_node would refuse its parameters: {error}', node)


def _params_file_values(report, node, entry, data_files):
    """Return the values a params file sets for this node, or None (with a problem)."""
    try:
        path = resolve_text(entry, report.arguments)
    except ValueError as error:
        report.problem(f'params file: {error}', node)
        return None
    prefix = INSTALL_PREFIX + '/'
    if not path.startswith(prefix):
        report.problem(f'params file {path!r} is not in the install prefix: use '
                       'FindPackageShare', node)
        return None
    installed = posixpath.normpath(path[len(prefix):])
    node.params_files.append(installed)
    source = data_files.get(installed)
    if source is None:
        report.problem(f'params file {installed} is not installed by setup.py data_files', node)
        return None
    if not source.is_file():
        report.problem(f'params file {installed} comes from {source}, which does not exist',
                       node)
        return None
    document = yaml.safe_load(source.read_text())
    values = {}
    if node.fully_qualified_name is None:
        return values
    matched = False
    for key, section in (document or {}).items():
        if not params_file_section_applies(str(key), node.fully_qualified_name):
            continue
        matched = True
        if not isinstance(section, dict) or not isinstance(section.get('ros__parameters'),
                                                           dict):
            report.problem(f'params file {installed}: section {key!r} has no ros__parameters',
                           node)
            continue
        values.update(flatten_parameters(section['ros__parameters']))
    if not matched:
        report.problem(f'params file {installed} has no section for '
                       f'{node.fully_qualified_name}', node)
    return values


def _check_remappings(report, node, remappings, scripts):
    rules = []
    for rule in remappings if isinstance(remappings, list) else [remappings]:
        if not (isinstance(rule, (tuple, list)) and len(rule) == 2):
            report.problem(f'remapping {rule!r} is not a (from, to) pair', node)
            continue
        try:
            source, target = (resolve_text(side, report.arguments) for side in rule)
        except ValueError as error:
            report.problem(f'remapping: {error}', node)
            continue
        if any(mark in source + target for mark in ('*', ':', '\\')):
            report.problem(f'remapping {source}:={target}: wildcards, node prefixes and '
                           'back references are not checkable statically', node)
            continue
        try:
            expand_name(source, node.namespace, node.name)
            expand_name(target, node.namespace, node.name)
        except ValueError as error:
            report.problem(f'remapping {source}:={target}: {error}', node)
            continue
        rules.append((source, target))
    topics = executable_topics(node.executable, scripts)
    expanded = {name: expand_name(name, node.namespace, node.name) for _, _, name in topics}
    for source, target in rules:
        if expand_name(source, node.namespace, node.name) not in expanded.values():
            report.problem(
                f'remapping {source}:={target} matches none of the topics of '
                f'{node.executable} ({", ".join(sorted(expanded.values()))})', node)
    for kind, type_name, name in topics:
        resolved = remap_name(name, node.namespace, node.name, rules)
        node.topics[name] = resolved
        if type_name == 'JointState':
            if kind == 'subscription':
                node.input_topic = resolved
            else:
                node.output_topic = resolved


def check_double_cardan(report):
    """
    Check that a double Cardan launch file connects its joints; add problems to ``report``.

    The first ``ujoint_node`` in the file is the input-side joint: the second must subscribe to
    its output JointState, every ``ujoint_drive`` must publish into its input, the yoke phases
    must be 0 and pi/2 rad, the shaft angles equal, and the output joint names distinct.
    """
    joints = [node for node in report.nodes if node.executable == 'ujoint_node']
    drives = [node for node in report.nodes if node.executable == 'ujoint_drive']
    if len(joints) != 2:
        report.problem(f'a double Cardan shaft needs 2 ujoint_node, found {len(joints)}')
        return
    first, second = joints
    if first.output_topic is None or second.input_topic is None:
        report.problem('the topics of the joints could not be resolved', second)
    elif second.input_topic != first.output_topic:
        report.problem(f'input {second.input_topic} is not the output of the first joint '
                       f'{first.output_topic}', second)
    for drive in drives:
        if drive.output_topic is None or first.input_topic is None:
            report.problem('the topic of the drive could not be resolved', drive)
        elif drive.output_topic != first.input_topic:
            report.problem(f'output {drive.output_topic} is not the input of the first joint '
                           f'{first.input_topic}', drive)
    for joint, expected in ((first, 0.0), (second, math.pi / 2.0)):
        phase = joint.parameters.get('yoke_phase')
        if not (isinstance(phase, (int, float))
                and math.isclose(phase, expected, rel_tol=0.0, abs_tol=1e-12)):
            report.problem(f'yoke_phase is {phase!r} rad, not {expected!r}', joint)
    front, rear = first.parameters, second.parameters
    if front.get('shaft_angle') != rear.get('shaft_angle'):
        report.problem(f'shaft_angle {rear.get("shaft_angle")!r} rad differs from the first '
                       f'joint ({front.get("shaft_angle")!r} rad)', second)
    for name in ('output_joint', 'base_frame', 'cross_frame'):
        if front.get(name) == rear.get(name):
            report.problem(f'{name} {rear.get(name)!r} is the same as in the first joint',
                           second)
    if rear.get('input_joint') not in ('', front.get('output_joint')):
        report.problem(f'input_joint {rear.get("input_joint")!r} is not the output_joint of the '
                       f'first joint ({front.get("output_joint")!r})', second)
