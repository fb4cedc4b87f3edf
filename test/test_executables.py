# SPDX-License-Identifier: Apache-2.0
"""
The installed executables' entry points (``ujoint_ros/executables.py``, setup.py's scripts).

Each imports its module and runs its ``main``; a Ctrl-C during that import (before the main
could take SIGINT over) ends a node quietly with 0 and a command line with one line and 130.
"""

import subprocess
import sys

from conftest import console_scripts, REPO_ROOT
import pytest
from ujoint_ros import executables

#: The module whose main each executable runs, and the exit code of a Ctrl-C to it.
RUNS = {'ujoint_node': ('ujoint_ros.node', 0),
        'ujoint_drive': ('ujoint_ros.drive', 0),
        'ujoint_command': ('ujoint_ros.command_node', 0),
        'ujoint_driveline_node': ('ujoint_ros.driveline_node', 0),
        'ujoint_demo': ('ujoint_ros.demo', 0),
        'ujoint_replay': ('ujoint_ros.replay', 130),
        'ujoint_plot': ('ujoint_ros.plot', 130),
        'ujoint_identify': ('ujoint_ros.identify_cli', 130),
        'ujoint_driveline': ('ujoint_ros.driveline_cli', 130)}


def test_every_installed_executable_goes_through_this_module():
    assert console_scripts() == {name: f'ujoint_ros.executables:{name}' for name in RUNS}


class _Module:
    def __init__(self, main):
        self.main = main


@pytest.mark.parametrize('executable', RUNS)
def test_each_runs_its_modules_main_and_returns_its_code(monkeypatch, executable):
    imported = []

    def import_module(name):
        imported.append(name)
        return _Module(lambda: 7)

    monkeypatch.setattr(executables.importlib, 'import_module', import_module)
    assert getattr(executables, executable)() == 7
    assert imported == [RUNS[executable][0]]


@pytest.mark.parametrize('executable', RUNS)
def test_a_ctrl_c_during_the_import_ends_it_quietly(monkeypatch, capsys, executable):
    def import_module(name):
        raise KeyboardInterrupt

    monkeypatch.setattr(executables.importlib, 'import_module', import_module)
    assert getattr(executables, executable)() == RUNS[executable][1]
    captured = capsys.readouterr()
    assert captured.out == ''
    if RUNS[executable][1]:
        assert captured.err == f'{executable}: interrupted\n'
    else:
        assert captured.err == ''   # a node stopped before it started: nothing to say


@pytest.mark.parametrize('executable', ['ujoint_plot', 'ujoint_identify', 'ujoint_driveline'])
def test_a_ctrl_c_while_a_command_line_works_is_one_line_and_130(monkeypatch, capsys,
                                                                 executable):
    def interrupted():
        raise KeyboardInterrupt

    monkeypatch.setattr(executables.importlib, 'import_module',
                        lambda name: _Module(interrupted))
    assert getattr(executables, executable)() == 130
    assert capsys.readouterr().err == f'{executable}: interrupted\n'


def test_the_entry_module_imports_nothing_heavy():
    # What it imports runs before any handler: it must stay a few milliseconds.
    code = ('import sys, ujoint_ros.executables\n'
            "print(sorted(m for m in ('rclpy', 'numpy', 'yaml') if m in sys.modules))\n")
    done = subprocess.run([sys.executable, '-c', code], cwd=REPO_ROOT, capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == '[]'
