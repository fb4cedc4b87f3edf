# SPDX-License-Identifier: Apache-2.0
"""
The type checker over the typed modules (mypy.ini says which), and proof that it would catch.

mypy runs in a child process from the repository root with the repository's mypy.ini; its
cache is ``.mypy_cache`` there (a warm run takes a few seconds, a cold one about 20 s on a busy
machine). The other tests give mypy a changed copy of a module (``--shadow-file``) and check
that it fails: a wrong argument type in a call from one module of ``ujoint_ros/bag/`` to another,
from ``command.py`` into ``model.py`` and from ``replay.py`` into ``replay_engine.py``; and a
function without annotations.
"""

from pathlib import Path
import subprocess
import sys

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
READER = REPO_ROOT / 'ujoint_ros' / 'bag' / 'mcap_reader.py'
COMMAND = REPO_ROOT / 'ujoint_ros' / 'command.py'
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


def assert_wrong_argument_caught(tmp_path, old, new, module, called):
    """Assert that mypy reports [arg-type] in ``module``'s call of ``called`` with ``new``."""
    code, report = mypy(*shadowed(tmp_path, old, new, module))
    assert code == 1, report
    assert module.name in report and called in report, report
    assert '[arg-type]' in report, report


def test_a_wrong_argument_type_between_modules_is_caught(tmp_path):
    assert_wrong_argument_caught(tmp_path, 'parse_chunk_header(mm, offset, self._size)',
                                 'parse_chunk_header(mm, str(offset), self._size)', READER,
                                 'parse_chunk_header')


def test_a_wrong_argument_type_from_command_into_the_model_is_caught(tmp_path):
    assert_wrong_argument_caught(tmp_path, 'joint.solve_input(p, v, a, effort,',
                                 'joint.solve_input(p, v, a, str(effort),', COMMAND,
                                 'solve_input')


# The replay's command line handing the engine the error itself, not its one line (the summary's
# 'error' would be an exception object): passed unseen while replay_engine was untyped.
def test_a_wrong_argument_type_from_the_command_line_into_the_engine_is_caught(tmp_path):
    assert_wrong_argument_caught(tmp_path, 'settings, one_line(error), time.monotonic()',
                                 'settings, error, time.monotonic()', REPLAY, 'failed_summary')


def test_a_function_without_annotations_is_caught(tmp_path):
    code, report = mypy(*shadowed(tmp_path, 'def _touch(self, length: int) -> None:',
                                  'def _touch(self, length):'))
    assert code == 1, report
    assert '[no-untyped-def]' in report, report
