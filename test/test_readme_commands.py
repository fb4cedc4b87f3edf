# SPDX-License-Identifier: Apache-2.0
r"""
README.md as a test: its ```sh blocks, in order, run as written, with the real ``ros2``.

One terminal session, as a new user's: a temporary ``HOME`` (so ``~/ws`` is new), ROS on PATH
(the venv's Python and the real command line, as ``source /opt/ros/jazzy/setup.bash`` would
give), DDS on its own domain and on localhost. Each command (a line, with its ``\``
continuations) is a test of its own, run by bash with the shell state the commands before it
left: variables, exported or not, and the working directory.

- A command that ends by itself must exit 0.
- A command that runs until stopped (``ujoint_node``, ``ros2 launch``) must print ``ready:``
  (under ``ros2 launch``: each node of the package it started that prints one), still run,
  and on Ctrl-C (SIGINT to its process group, as a terminal sends it) exit 0 without a
  traceback, leaving no process behind.

What the README may mark (see its "With ROS 2 Jazzy installed"): a ``<placeholder>`` in angle
brackets, which only :data:`PLACEHOLDERS` fills in (an unknown one fails), and a block headed
by ``<!-- readme-test: skip REASON -->``, which is not run. Nothing else is changed.
``colcon test`` runs the package's pytest with a plugin of this test's (``PYTEST_PLUGINS``;
colcon sets ``PYTEST_ADDOPTS`` itself) that collects test/test_readme.py alone: the whole suite
inside the suite would take its time twice, and recurse into this file.
"""

import os
from pathlib import Path
import re
import shlex
import shutil
import subprocess
import sys
import time

from conftest import _ignore_for_workspace_copy, REPO_ROOT
import pytest
from ros2_tools import find_ros2, HOW_TO_GET_THEM, Interactive

pytestmark = [pytest.mark.dds, pytest.mark.colcon, pytest.mark.slow]

README = REPO_ROOT / 'README.md'
SKIP_MARK = re.compile(r'<!-- readme-test: skip (.+?) -->')
PLACEHOLDER = re.compile(r'<[a-z][a-z ]*[a-z]>')
#: Placeholders the test fills in, and with what (``{repository}``: a git repository holding
#: the working tree's files as they are now, committed).
PLACEHOLDERS = {'<this repository>': '{repository}'}
#: Commands that run until they are stopped: the start of their text.
LONG_RUNNING = ('ros2 run ujoint_ros ujoint_node', 'ros2 run ujoint_ros ujoint_driveline_node',
                'ros2 launch ')

#: The package's nodes that print ``ready:`` once they run (``ujoint_drive`` prints none).
READY_NODES = ('ujoint_node', 'ujoint_command', 'ujoint_driveline_node')
LAUNCHED = re.compile(r'^\[INFO\] \[((?:' + '|'.join(READY_NODES) + r')-\d+)\]: process started',
                      re.M)


def not_yet_ready(output):
    """Return the processes ``ros2 launch`` started (of READY_NODES) that printed no ready:."""
    return [name for name in LAUNCHED.findall(output)
            if not re.search(r'^\[' + re.escape(name) + r'\] .*ready:', output, re.M)]


def wait_until_every_node_is_ready(running, timeout=120.0):
    """
    Wait until each node of the package that a launch started has printed ready:.

    A Ctrl-C that reaches a node before it has its own handlers is Python's: a traceback.
    """
    deadline = time.monotonic() + timeout
    while not_yet_ready(running.output()):
        assert running.process.poll() is None and time.monotonic() < deadline, (
            f'not ready: {not_yet_ready(running.output())}\n{running.output()}')
        time.sleep(0.2)


class Command:
    """One README command: its text, the block it is in, and whether it runs until stopped."""

    def __init__(self, text, block, line):
        self.text, self.block, self.line = text, block, line
        self.long_running = text.startswith(LONG_RUNNING)

    def __repr__(self):
        return f'README.md:{self.line}: {self.text}'


def readme_commands(text):
    """Return the :class:`Command`s of the ```sh blocks of ``text``, and the skipped blocks."""
    commands, skipped, lines = [], [], text.splitlines()
    k, block = 0, 0
    while k < len(lines):
        if lines[k].strip() != '```sh':
            k += 1
            continue
        block += 1
        before = '\n'.join(lines[max(0, k - 3):k])
        end = lines.index('```', k + 1)
        mark = SKIP_MARK.search(before)
        if mark:
            skipped.append((k + 1, mark.group(1)))
        else:
            pending, start = '', None
            for number in range(k + 1, end):
                line = lines[number]
                if not pending and (not line.strip() or line.lstrip().startswith('#')):
                    continue
                start = number + 1 if not pending else start
                pending += line[:-1] + ' ' if line.endswith('\\') else line
                if not line.endswith('\\'):
                    commands.append(Command(' '.join(pending.split()), block, start))
                    pending = ''
        k = end + 1
    return commands, skipped


COMMANDS, SKIPPED = readme_commands(README.read_text())


def test_the_readme_has_commands_to_run_and_says_why_it_skips_a_block():
    assert len(COMMANDS) >= 10, COMMANDS
    assert all(reason.strip() for _, reason in SKIPPED), SKIPPED
    for command in COMMANDS:
        unknown = set(PLACEHOLDER.findall(command.text)) - set(PLACEHOLDERS)
        assert not unknown, f'{command}: placeholders this test cannot fill in: {unknown}'


def test_the_parser_joins_continuations_and_honours_skip_marks():
    text = ('<!-- readme-test: skip because -->\n```sh\nmake x\n```\n\n```sh\n# a comment\n'
            'a b \\\n    c\n\nros2 launch p f.py\n```\n')
    commands, skipped = readme_commands(text)
    assert [c.text for c in commands] == ['a b c', 'ros2 launch p f.py']
    assert [c.long_running for c in commands] == [False, True]
    assert skipped == [(2, 'because')]


def test_every_launched_node_must_have_printed_ready():
    output = ('[INFO] [ujoint_node-1]: process started with pid [1]\n'
              '[INFO] [ujoint_command-2]: process started with pid [2]\n'
              '[INFO] [ujoint_drive-3]: process started with pid [3]\n'
              '[ujoint_node-1] [INFO] [1.0] [ujoint]: ready: /ujoint\n')
    assert not_yet_ready(output) == ['ujoint_command-2']
    assert not_yet_ready(output + '[ujoint_command-2] [INFO] [2.0] [c]: ready: /c\n') == []


COLCON_TEST_PLUGIN = '''\
"""Collect test/test_readme.py alone (test/test_readme_commands.py runs colcon test)."""


def pytest_ignore_collect(collection_path, config):
    if collection_path.is_file() and collection_path.name != 'test_readme.py':
        return True
    return None
'''


class Session:
    """The terminal: the environment to start bash with, and the shell state between commands."""

    def __init__(self, root, domain_id):
        self.root = root
        self.home = root / 'home'
        self.home.mkdir()
        self.state = root / 'shell_state.sh'
        self.cwd = root / 'cwd'
        self.state.write_text('')
        self.cwd.write_text(str(self.home))
        self.repository = make_repository(root / 'ujoint_ros_repository')
        path = [str(Path(find_ros2()).parent), str(Path(sys.executable).parent),
                '/usr/local/bin', '/usr/bin', '/bin']
        self.env = {
            'HOME': str(self.home), 'PATH': os.pathsep.join(dict.fromkeys(path)),
            'AMENT_PREFIX_PATH': sys.prefix, 'LANG': 'C.UTF-8', 'TERM': 'dumb',
            'ROS_DOMAIN_ID': str(domain_id), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
            'PYTHONUNBUFFERED': '1', 'MPLBACKEND': 'Agg',
            # colcon test: one quick test file, not the whole suite again (the module's doc).
            'PYTEST_PLUGINS': 'readme_test_colcon_plugin', 'PYTHONPATH': str(root / 'plugin'),
        }
        (root / 'plugin').mkdir()
        (root / 'plugin' / 'readme_test_colcon_plugin.py').write_text(COLCON_TEST_PLUGIN)
        self.number = 0

    def script(self, command, keep_state):
        """Return the bash script that runs ``command`` in the session's state."""
        text = command.text
        for placeholder, value in PLACEHOLDERS.items():
            text = text.replace(placeholder, value.format(repository=self.repository))
        lines = [f'source {shlex.quote(str(self.state))} 2>/dev/null',
                 f'cd "$(cat {shlex.quote(str(self.cwd))})"', text]
        if keep_state:
            lines[-1] = text + '\n__status=$?'
            lines += [f'declare -p > {shlex.quote(str(self.state))} 2>/dev/null',
                      f'pwd > {shlex.quote(str(self.cwd))}', 'exit $__status']
        return '\n'.join(lines) + '\n'


def make_repository(path):
    """Return a git repository of the working tree's files as they are now (one commit)."""
    shutil.copytree(REPO_ROOT, path, symlinks=True, ignore=_ignore_for_workspace_copy)
    git = ['git', '-c', 'user.name=readme test', '-c', 'user.email=readme@test.invalid',
           '-c', 'init.defaultBranch=main']
    for words in (['init', '-q'], ['add', '-A'], ['commit', '-q', '-m', 'the working tree']):
        subprocess.run(git + words, cwd=path, check=True, capture_output=True)
    return path


@pytest.fixture(scope='module')
def session(tmp_path_factory, ros_domain_ids):
    if find_ros2() is None:
        pytest.skip(HOW_TO_GET_THEM)
    if shutil.which('git') is None:
        pytest.skip('git is not installed: the README clones the repository')
    return Session(tmp_path_factory.mktemp('readme_session'), ros_domain_ids.take())


def _params(command):
    return pytest.param(command, id=f'line{command.line}')


@pytest.mark.parametrize('command', [_params(command) for command in COMMANDS])
def test_readme_command(session, command, tmp_path):
    """Run one README command, in order, in the session; see the module's docstring."""
    session.number += 1
    script = session.root / f'command_{command.line}.sh'
    script.write_text(session.script(command, keep_state=not command.long_running))
    if not command.long_running:
        completed = subprocess.run(['bash', str(script)], env=session.env,
                                   stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, text=True, timeout=600)
        assert completed.returncode == 0, (
            f'{command} exited with {completed.returncode}:\n{completed.stdout[-6000:]}')
        return
    with Interactive(['bash', str(script)], session.env, tmp_path / 'output.log') as running:
        running.wait_for('ready:', timeout=120)
        wait_until_every_node_is_ready(running)
        assert running.process.poll() is None, running.output()
        code = running.ctrl_c()
        output = running.output()
        assert code == 0, f'{command}: exit code {code} on Ctrl-C:\n{output}'
        assert 'Traceback' not in output, f'{command}:\n{output}'
        left = running.left_behind()
        assert not left, f'{command}: left running after Ctrl-C: {left}\n{output}'
