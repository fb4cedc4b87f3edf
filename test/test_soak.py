# SPDX-License-Identifier: Apache-2.0
"""The 30-second version of ``tools/soak.py``: up to 1 kHz into the installed node, none lost."""

from pathlib import Path
import subprocess
import sys

from dds import ros_env
import pytest

SOAK = Path(__file__).resolve().parent.parent / 'tools' / 'soak.py'


@pytest.mark.slow
@pytest.mark.serial   # 30 s at 1 kHz on the share of the machine it was written for
def test_soak_of_30_seconds_at_1_khz_drops_nothing_and_keeps_its_memory(
        colcon_install, colcon_install_env, tmp_path, ros_domain):
    """30 s at up to 1 kHz: every message answered, RSS within its margin, a clean exit."""
    executable = colcon_install / 'lib' / 'ujoint_ros' / 'ujoint_node'
    config = colcon_install / 'share' / 'ujoint_ros' / 'config' / 'ujoint.yaml'
    command = [sys.executable, str(SOAK), '--duration', '30', '--interval', '2',
               '--domain', str(ros_domain), '--node-executable', str(executable),
               # The node's default depth (a 10-minute soak here lost 85 inputs at depth 100,
               # none at 1000, which is why 1000 is the default).
               '--depth', '1000',
               # Never more than half the queue ahead of the answers: a busy machine slows the
               # node below 1 kHz, which then is a ceiling, and still nothing may be lost.
               '--max-in-flight', '500',
               '--params-file', str(config), '--log', str(tmp_path / 'node.log')]
    completed = subprocess.run(command, env=ros_env(ros_domain, colcon_install_env), timeout=300,
                               stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True)
    print(completed.stdout)
    assert completed.returncode == 0, completed.stdout
    assert 'result            PASS' in completed.stdout, completed.stdout
