# SPDX-License-Identifier: Apache-2.0
"""Shared pytest fixtures."""

import ast
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent

# A shell that starts the suite in the background (`make test &`, some CI runners) hands it
# SIGINT ignored, and every child inherits that: the tests that stop a child with SIGINT (as
# Ctrl-C does) would test nothing. The suite runs with Python's own SIGINT handler, which a
# child gets back as the default on exec.
signal.signal(signal.SIGINT, signal.default_int_handler)
PACKAGE_NAME = 'ujoint_ros'

# Left out of the workspace copy at the repository's top level: the Python environment, colcon's
# own output and version control. Caches are left out at every level.
_TOP_LEVEL_EXCLUDES = frozenset({'.venv', 'build', 'install', 'log', '.git'})
_CACHE_EXCLUDES = shutil.ignore_patterns(
    '__pycache__', '*.pyc', '.pytest_cache', '.hypothesis', '*.egg-info', '.eggs')

# Seconds the session's colcon build took, for reports (None until the fixture ran).
colcon_build_seconds = None


#: ROS domain ids that the ``ros_domain`` fixtures hand out. No test writes a domain id of its
#: own; the tools and benchmarks take theirs below 100. Fast DDS puts domain d on UDP ports from
#: 7400 + 250 d, which must stay below 65535: d <= 232.
ROS_DOMAIN_IDS = range(100, 231)


def worker_share(ids=ROS_DOMAIN_IDS, environ=os.environ):
    """
    Return the ids of ``ids`` this pytest process may use: all, or one xdist worker's share.

    ``make test`` runs the suite in two pytest-xdist workers (gw0, gw1) at once; worker k of n
    takes every n-th id from the k-th, so two workers never share a domain (their graphs would
    see each other).
    """
    worker = environ.get('PYTEST_XDIST_WORKER')
    if worker is None:
        return ids
    count = int(environ.get('PYTEST_XDIST_WORKER_COUNT', '1'))
    return ids[int(worker.removeprefix('gw')) % count::count]


class DomainIds:
    """
    Hand out ROS domain ids in turn; an id comes back only after every other one was handed out.

    A test's processes and contexts are gone when it ends (the tests check that nothing is left
    running), so an id handed out again a whole round of tests later meets no one; until the
    round is used up, no two requests of a run share an id.
    """

    def __init__(self, ids=None):
        self._range = worker_share() if ids is None else ids
        self._next = 0

    def take(self):
        """Return the next domain id of this process's share."""
        domain_id = self._range[self._next % len(self._range)]
        self._next += 1
        return domain_id


@pytest.fixture(scope='session')
def ros_domain_ids():
    """Return the session's ``DomainIds``: ``take()`` one per node graph that must stay apart."""
    return DomainIds()


@pytest.fixture
def ros_domain(ros_domain_ids):
    """Return a ROS domain id of this test's own (marks the test ``dds``)."""
    return ros_domain_ids.take()


#: Fixtures whose users are marked automatically: a test that takes a domain talks over DDS;
#: one that takes the colcon build needs colcon (and minutes, the first time in a session).
_MARKS_BY_FIXTURE = {
    'ros_domain': 'dds', 'ros_domain_ids': 'dds',
    'colcon_install': 'colcon', 'colcon_install_env': 'colcon',
}


def pytest_collection_modifyitems(config, items):
    """Mark tests ``dds`` and ``colcon`` from the fixtures they use (directly or not)."""
    for item in items:
        for fixture, mark in _MARKS_BY_FIXTURE.items():
            if fixture in getattr(item, 'fixturenames', ()):
                item.add_marker(mark)


def find_colcon():
    """
    Return the path of the colcon executable that belongs to this Python.

    colcon is looked for beside ``sys.executable`` (the venv's ``bin/``, or ``/usr/bin`` on a
    machine with ROS installed from packages), so the build uses the same interpreter, the same
    setuptools and the same site-packages as the tests.
    """
    beside_python = Path(sys.executable).parent / 'colcon'
    if beside_python.is_file() and os.access(beside_python, os.X_OK):
        return str(beside_python)
    on_path = shutil.which('colcon')
    if on_path is None:
        raise FileNotFoundError(
            f'colcon is neither beside {sys.executable} nor on PATH; '
            'install colcon-core and colcon-ros')
    return on_path


def _ignore_for_workspace_copy(directory, names):
    ignored = set(_CACHE_EXCLUDES(directory, names))
    if Path(directory).resolve() == REPO_ROOT:
        ignored.update(_TOP_LEVEL_EXCLUDES.intersection(names))
    return ignored


def _read_colcon_logs(workspace):
    texts = []
    for log_file in sorted((workspace / 'log').glob('latest_build/**/*.log')):
        texts.append(f'--- {log_file.relative_to(workspace)} ---\n'
                     + log_file.read_text(errors='replace'))
    return '\n'.join(texts)


@pytest.fixture(scope='session')
def colcon_install(tmp_path_factory):
    """
    Build the package with colcon once per session and return its install prefix.

    The repository is copied (without .venv, build, install, log, .git and caches) into
    ``<ws>/src/ujoint_ros`` of a fresh workspace, so the build sees the files as they are now,
    never writes into the repository, and ``--paths`` selects exactly this package (it works
    without colcon-package-selection too, which brings ``--packages-select``).

    :returns: ``Path`` of ``<ws>/install/ujoint_ros``.
    """
    global colcon_build_seconds
    workspace = tmp_path_factory.mktemp('colcon_ws')
    source = workspace / 'src' / PACKAGE_NAME
    shutil.copytree(REPO_ROOT, source, symlinks=True, ignore=_ignore_for_workspace_copy)
    command = [
        find_colcon(), 'build',
        '--paths', str(Path('src') / PACKAGE_NAME),
        '--event-handlers', 'console_direct-', 'console_start_end-',
    ]
    started = time.monotonic()
    completed = subprocess.run(
        command, cwd=workspace, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True, timeout=600)
    colcon_build_seconds = time.monotonic() - started
    prefix = workspace / 'install' / PACKAGE_NAME
    assert completed.returncode == 0 and prefix.is_dir(), (
        f'{" ".join(command)} failed with exit code {completed.returncode} in {workspace}\n'
        f'{completed.stdout}\n{_read_colcon_logs(workspace)}')
    return prefix


def installed_site_packages(prefix):
    """
    Return the site-packages directory of an install prefix made by colcon.

    Read from the prefix's own ``share/<pkg>/hook/pythonpath.dsv`` (what ``source
    install/setup.bash`` prepends), else the first ``lib/python3*/site-packages`` found.
    """
    prefix = Path(prefix)
    hook = prefix / 'share' / PACKAGE_NAME / 'hook' / 'pythonpath.dsv'
    if hook.is_file():
        for line in hook.read_text().splitlines():
            parts = line.strip().split(';')
            if len(parts) == 3 and parts[1] == 'PYTHONPATH':
                return prefix / parts[2]
    candidates = sorted(prefix.glob('lib/python3*/site-packages'))
    candidates += sorted(prefix.glob('lib/python3*/dist-packages'))
    if not candidates:
        raise FileNotFoundError(f'no site-packages under {prefix}')
    return candidates[0]


def _prepend_path(value, existing):
    parts = [part for part in (existing or '').split(os.pathsep) if part and part != value]
    return os.pathsep.join([value] + parts)


def installed_env(prefix, base=None):
    """
    Return an environment for subprocesses that run the package installed under ``prefix``.

    What sourcing ``install/setup.bash`` would give: PYTHONPATH starts with the prefix's
    site-packages (so the installed ``ujoint_ros`` shadows the source tree) and AMENT_PREFIX_PATH
    starts with the prefix (so ``get_package_share_directory('ujoint_ros')`` finds the installed
    share directory). When this Python's prefix is an ament prefix too (the venv, with the
    message packages from PyPI wheels) and AMENT_PREFIX_PATH does not name it, it is appended.

    :param prefix: the install prefix, e.g. what the ``colcon_install`` fixture returns.
    :param base: the environment to start from (default: a copy of ``os.environ``).
    :returns: a new ``dict``.
    """
    prefix = Path(prefix)
    env = dict(os.environ if base is None else base)
    env['PYTHONPATH'] = _prepend_path(str(installed_site_packages(prefix)), env.get('PYTHONPATH'))
    ament_prefix_path = _prepend_path(str(prefix), env.get('AMENT_PREFIX_PATH'))
    if (Path(sys.prefix) / 'share' / 'ament_index').is_dir():
        if sys.prefix not in ament_prefix_path.split(os.pathsep):
            ament_prefix_path += os.pathsep + sys.prefix
    env['AMENT_PREFIX_PATH'] = ament_prefix_path
    return env


@pytest.fixture(scope='session')
def colcon_install_env(colcon_install):
    """Return ``installed_env(colcon_install)``: the environment to run installed executables."""
    return installed_env(colcon_install)


def _node_starter(colcon_install, colcon_install_env, tmp_path, executable, params_file):
    """
    Yield ``start(domain_id, *ros_args, ready='ready:', env=None, prefix=())`` for fixtures.

    ``start`` runs the installed ``executable`` with ``--ros-args`` (after the installed
    ``config/<params_file>`` when one is named) and returns the ``dds.NodeProcess``. At the end
    every node still running is stopped with SIGINT and must exit 0 without a traceback.
    """
    from dds import NodeProcess, ros_env   # rclpy only for the tests that start a node
    started = []

    def start(domain_id, *ros_args, ready='ready:', env=None, prefix=()):
        command = [*prefix, str(colcon_install / 'lib' / PACKAGE_NAME / executable),
                   '--ros-args']
        if params_file is not None:
            config = colcon_install / 'share' / PACKAGE_NAME / 'config' / params_file
            command += ['--params-file', str(config)]
        node = NodeProcess([*command, *ros_args],
                           {**ros_env(domain_id, colcon_install_env), **(env or {})},
                           ready=ready, log_path=tmp_path / f'{executable}{len(started)}.log')
        started.append(node)
        return node

    yield start
    for node in started:
        with node:
            if node.process.poll() is None:
                code = node.interrupt()
                output = node.output()
                assert code == 0, f'exit code {code} after SIGINT:\n{output}'
                assert 'Traceback' not in output, output


@pytest.fixture
def start_node(colcon_install, colcon_install_env, tmp_path):
    """
    Start the installed ``ujoint_node`` with its installed defaults and extra ``--ros-args``.

    ``start_node(domain_id, *ros_args, ready='ready:', env=None, prefix=())`` returns the
    ``dds.NodeProcess``; each node must exit 0 without a traceback on SIGINT.
    """
    yield from _node_starter(colcon_install, colcon_install_env, tmp_path, 'ujoint_node',
                             'ujoint.yaml')


@pytest.fixture
def start_driveline(colcon_install, colcon_install_env, tmp_path):
    """Start the installed ``ujoint_driveline_node`` with ``--ros-args``, as ``start_node``."""
    yield from _node_starter(colcon_install, colcon_install_env, tmp_path,
                             'ujoint_driveline_node', None)


def _setup_py_value(node, names):
    """Evaluate a literal setup.py expression; module-level names and ``+`` are allowed."""
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, ast.Name) and node.id in names:
        return names[node.id]
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Add):
        return _setup_py_value(node.left, names) + _setup_py_value(node.right, names)
    if isinstance(node, (ast.List, ast.Tuple)):
        values = [_setup_py_value(element, names) for element in node.elts]
        return values if isinstance(node, ast.List) else tuple(values)
    if isinstance(node, ast.Dict):
        return {_setup_py_value(key, names): _setup_py_value(value, names)
                for key, value in zip(node.keys, node.values)}
    raise ValueError(f'setup.py line {node.lineno}: not a literal: {ast.unparse(node)}')


def setup_py_argument(keyword, setup_py=None):
    """
    Return one keyword argument of the ``setup()`` call in setup.py, read without running it.

    Only literals, module-level names bound to literals and ``+`` are understood, which is all
    that ``name``, ``version``, ``entry_points`` and ``extras_require`` use.

    :raises KeyError: if ``setup()`` has no such keyword.
    """
    path = Path(setup_py) if setup_py is not None else REPO_ROOT / 'setup.py'
    tree = ast.parse(path.read_text(), filename=str(path))
    names = {}
    for statement in tree.body:
        if (isinstance(statement, ast.Assign) and len(statement.targets) == 1
                and isinstance(statement.targets[0], ast.Name)):
            try:
                names[statement.targets[0].id] = _setup_py_value(statement.value, names)
            except ValueError:
                pass
    for node in ast.walk(tree):
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                and node.func.id == 'setup'):
            for argument in node.keywords:
                if argument.arg == keyword:
                    return _setup_py_value(argument.value, names)
    raise KeyError(f'setup() in {path} has no keyword {keyword!r}')


def console_scripts(setup_py=None):
    """Return ``{executable name: 'module:function'}`` from setup.py's console_scripts."""
    entry_points = setup_py_argument('entry_points', setup_py)
    scripts = {}
    for line in entry_points.get('console_scripts', []):
        name, _, target = line.partition('=')
        scripts[name.strip()] = target.strip()
    return scripts
