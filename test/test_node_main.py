# SPDX-License-Identifier: Apache-2.0
"""
The main every node executable shares (``ujoint_ros.node_main.run_node``), run as each one.

For each of the four: ``--help`` after ``--ros-args`` prints the usage and exits 0 before ROS
starts; a params file that rcl cannot parse ends it with exit 1 and one ``cannot start`` line
that names the file, no traceback. (Exit 0 on SIGINT and SIGTERM, and a second SIGINT, are in
test_stop_signals.py, test_drive.py and test_ros2_launch.py.) DDS: run it inside ``unshare -n``.
"""

import os
from pathlib import Path
import subprocess
import sys

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent

#: (module, the node name its messages carry, its executable's name in the usage line)
EXECUTABLES = [('node', 'ujoint', 'ujoint_node'),
               ('command_node', 'ujoint_command', 'ujoint_command'),
               ('driveline_node', 'ujoint_driveline', 'ujoint_driveline_node'),
               ('drive', 'ujoint_drive', 'ujoint_drive')]


def run_module(module, ros_domain, *ros_args):
    """Run ``python -m ujoint_ros.<module> --ros-args ...``; return the finished process."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain), PYTHONUNBUFFERED='1')
    env['PYTHONPATH'] = os.pathsep.join([str(REPO_ROOT), env.get('PYTHONPATH', '')])
    return subprocess.run([sys.executable, '-m', f'ujoint_ros.{module}', '--ros-args',
                           *ros_args], cwd=REPO_ROOT, env=env, stdin=subprocess.DEVNULL,
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize('module, name, executable', EXECUTABLES,
                         ids=[e[0] for e in EXECUTABLES])
def test_help_after_ros_args_exits_0_before_ros_starts(module, name, executable, ros_domain):
    done = run_module(module, ros_domain, '-h')
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f'usage: ros2 run ujoint_ros {executable} '), done.stdout
    assert done.stderr == ''   # rcl, had it started, would have refused the -h


@pytest.mark.parametrize('module', [e[0] for e in EXECUTABLES])
def test_help_into_a_pipe_whose_reader_has_gone_exits_0_without_a_traceback(module):
    """``ujoint_node --help | head -3``: the reader exits first; the help must not raise."""
    read_end, write_end = os.pipe()
    os.close(read_end)   # the reader has gone before the first byte: EPIPE on the first write
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO_ROOT),
                                                       os.environ.get('PYTHONPATH', '')]))
    try:
        done = subprocess.run([sys.executable, '-m', f'ujoint_ros.{module}', '--help'],
                              cwd=REPO_ROOT, env=env, stdin=subprocess.DEVNULL, stdout=write_end,
                              stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(write_end)
    assert done.returncode == 0, done.stderr
    assert 'Traceback' not in done.stderr and 'BrokenPipeError' not in done.stderr, done.stderr


#: Params files rcl cannot parse; rcl's message about the second spans two lines.
BROKEN = {'unclosed list': '{name}:\n  ros__parameters:\n    rate: [0.5\n',
          'unclosed list at the top': 'rate: [\n'}


@pytest.mark.parametrize('broken', BROKEN)
@pytest.mark.parametrize('module, name, executable', EXECUTABLES,
                         ids=[e[0] for e in EXECUTABLES])
def test_a_params_file_rcl_cannot_parse_is_one_line_and_exit_1(module, name, executable,
                                                               broken, tmp_path, ros_domain):
    params = tmp_path / 'broken.yaml'
    params.write_text(BROKEN[broken].format(name=name))
    done = run_module(module, ros_domain, '--params-file', str(params))
    assert done.returncode == 1, done.stderr
    ours = [line for line in done.stderr.splitlines() if f'[{name}]: cannot start: ' in line]
    assert len(ours) == 1, done.stderr
    assert ours[0].startswith(f'[ERROR] [{name}]: cannot start: ')
    assert str(params) in ours[0], ours[0]
    # Every line a logger's (rcl logs one of its own first): rcl's message spans lines, which
    # came out as they were before they were joined.
    assert all(line.startswith('[ERROR] [') for line in done.stderr.splitlines()), done.stderr
    assert 'Traceback' not in done.stderr + done.stdout, done.stderr
