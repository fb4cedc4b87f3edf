# SPDX-License-Identifier: Apache-2.0
"""
The type checker over the typed modules (mypy.ini says which), and proof that it would catch.

mypy runs in a child process from the repository root with the repository's mypy.ini; its
cache is ``.mypy_cache`` there (a warm run takes a few seconds, a cold one about 20 s on a busy
machine). The other tests give mypy a changed copy of a module (``--shadow-file``) and check
that it fails: a wrong argument type in a call from one module of ``ujoint_ros/bag/`` to another,
from ``command.py`` into ``model.py``, from ``command_node.py`` into ``node.py``, from
``driveline_node.py`` into ``input_thread.py`` and from ``replay.py`` into ``replay_engine.py``;
and a function without annotations.
"""

import configparser
from pathlib import Path
import subprocess
import sys

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
READER = REPO_ROOT / 'ujoint_ros' / 'bag' / 'mcap_reader.py'
COMMAND = REPO_ROOT / 'ujoint_ros' / 'command.py'
COMMAND_NODE = REPO_ROOT / 'ujoint_ros' / 'command_node.py'
DRIVELINE_NODE = REPO_ROOT / 'ujoint_ros' / 'driveline_node.py'
REPLAY = REPO_ROOT / 'ujoint_ros' / 'replay.py'

pytest.importorskip('mypy', reason='mypy is a test requirement (requirements.txt)')


def mypy(*args):
    """Run mypy with the repository's mypy.ini; return (exit code, its report)."""
    done = subprocess.run(
        [sys.executable, '-m', 'mypy', '--config-file', str(REPO_ROOT / 'mypy.ini'),
         '--no-error-summary', '--no-pretty', *map(str, args)],
        cwd=REPO_ROOT, capture_output=True, text=True, timeout=600)
    return done.returncode, done.stdout + done.stderr


def shadowed(tmp_path, old, new, module=READER):
    """Return mypy's arguments that check the package with ``old`` replaced in ``module``."""
    text = module.read_text(encoding='utf-8')
    assert text.count(old) == 1, old
    shadow = tmp_path / module.name
    shadow.write_text(text.replace(old, new), encoding='utf-8')
    return '--shadow-file', module, shadow


# mypy over every typed module, from cold.
@pytest.mark.slow
def test_the_typed_modules_pass():
    code, report = mypy()
    assert code == 0, report


# A wrong argument type in a call from one module into another: (the module calling, its call,
# the call made wrong, the callee the report names).
WRONG_CALLS = {
    'within bag/': (READER, 'parse_chunk_header(mm, offset, self._size)',
                    'parse_chunk_header(mm, str(offset), self._size)', 'parse_chunk_header'),
    'command.py into model.py': (COMMAND, 'joint.solve_input(p, v, a, effort,',
                                 'joint.solve_input(p, v, a, str(effort),', 'solve_input'),
    # qos_profile(reliability: str, depth: int): a depth given as text
    'command_node.py into node.py': (
        COMMAND_NODE, "qos_profile(self._values['qos_reliability'], self._values['qos_depth'])",
        "qos_profile(self._values['qos_reliability'], str(self._values['qos_depth']))",
        'qos_profile'),
    # spin_with_input(node, input_thread: InputThread, ...): the node given for its thread
    'driveline_node.py into node_main.py': (
        DRIVELINE_NODE, 'spin_with_input(node, node.input,',
        'spin_with_input(node, node,', '"spin_with_input"'),
    # failed_summary(settings, reason: str, ...): the error itself for its one line (the
    # summary's 'error' an exception object); passed unseen while replay_engine was untyped
    'replay.py into replay_engine.py': (
        REPLAY, 'settings, one_line(error), time.monotonic()',
        'settings, error, time.monotonic()', 'failed_summary'),
}


@pytest.mark.parametrize('module, call, wrong_call, callee', WRONG_CALLS.values(),
                         ids=WRONG_CALLS)
def test_a_wrong_argument_type_between_modules_is_caught(tmp_path, module, call, wrong_call,
                                                         callee):
    code, report = mypy(*shadowed(tmp_path, call, wrong_call, module))
    assert code == 1, report
    assert module.name in report and callee in report, report
    assert '[arg-type]' in report, report


def test_a_function_without_annotations_is_caught(tmp_path):
    code, report = mypy(*shadowed(tmp_path, 'def _touch(self, length: int) -> None:',
                                  'def _touch(self, length):'))
    assert code == 1, report
    assert '[no-untyped-def]' in report, report


def strict_modules(config):
    """Return the module patterns of mypy.ini's sections with ``disallow_untyped_defs = True``."""
    patterns = set()
    for section in config.sections():
        if section.startswith('mypy-') and config[section].getboolean('disallow_untyped_defs'):
            patterns.update(name.strip() for name in section[len('mypy-'):].split(','))
    return patterns


def test_every_module_of_the_package_is_checked_strictly():
    """A module added to ujoint_ros/ without joining mypy.ini's lists would go unchecked."""
    config = configparser.ConfigParser()
    config.read(REPO_ROOT / 'mypy.ini', encoding='utf-8')
    files = {name.strip() for name in config['mypy']['files'].split(',')}
    strict = strict_modules(config)
    unchecked, lax = [], []
    for path in sorted((REPO_ROOT / 'ujoint_ros').rglob('*.py')):
        relative = path.relative_to(REPO_ROOT)
        module = '.'.join(relative.with_suffix('').parts).removesuffix('.__init__')
        listed = {str(relative), *(str(parent) for parent in relative.parents)}
        if not listed & files:
            unchecked.append(str(relative))
        # mypy's `pkg.*` covers pkg itself and every module below it
        packages = {module, module + '.*', *(module.rsplit('.', depth)[0] + '.*'
                                             for depth in range(1, module.count('.') + 1))}
        if not packages & strict:
            lax.append(module)
    assert not unchecked, f'not in mypy.ini [mypy] files: {unchecked}'
    assert not lax, f'not in a disallow_untyped_defs section of mypy.ini: {lax}'
