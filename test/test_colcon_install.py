# SPDX-License-Identifier: Apache-2.0
"""
The colcon install that ``ros2 run`` and ``ros2 launch`` rely on.

``ros2 run ujoint_ros X`` looks for an executable ``X`` in ``<prefix>/lib/ujoint_ros/`` of a
prefix that the ament index lists; ``ros2 launch`` and ``get_package_share_directory`` look in
``<prefix>/share/ujoint_ros/``. These tests build the package with colcon once per session (the
``colcon_install`` fixture in conftest.py), check those files, and start every executable.
"""

import ast
import configparser
import os
from pathlib import Path
import re
import signal
import subprocess
import time
import xml.etree.ElementTree as ElementTree

from conftest import console_scripts, PACKAGE_NAME, REPO_ROOT, setup_py_argument
import pytest
import rclpy
from rclpy.signals import SignalHandlerOptions
from ujoint_ros.child_process import child_environment
import yaml

CONSOLE_SCRIPTS = console_scripts()
# Command-line tools: they must answer --help with exit code 0 (argparse).
HELP_TOOLS = ['ujoint_replay', 'ujoint_plot', 'ujoint_demo', 'ujoint_identify']
# rclpy nodes, each started on a DDS domain of its own.
NODE_EXECUTABLES = ('ujoint_node', 'ujoint_drive')
# Generous bounds for a loaded 2-core machine; they only stop a hung test, nothing is timed.
STARTUP_DEADLINE_S = 60.0
SHUTDOWN_DEADLINE_S = 30.0


def test_setup_py_declares_the_command_line_tools_and_nodes():
    assert set(HELP_TOOLS) | set(NODE_EXECUTABLES) <= set(CONSOLE_SCRIPTS)


def test_setup_cfg_puts_scripts_where_ros2_run_looks():
    config = configparser.ConfigParser(interpolation=None)
    config.read(REPO_ROOT / 'setup.cfg')
    expected = f'$base/lib/{PACKAGE_NAME}'
    assert config.get('install', 'install_scripts', fallback=None) == expected
    # colcon build --symlink-install runs `setup.py develop`, which reads this one.
    assert config.get('develop', 'script_dir', fallback=None) == expected


def test_colcon_test_runs_pytest_not_unittest():
    # colcon's python test task picks pytest only if setup.py declares it as a test dependency;
    # otherwise it falls back to unittest, which finds none of these tests and passes.
    test_requirements = setup_py_argument('extras_require').get('test', [])
    names = [re.split(r' |<|=|>|!|\[', requirement)[0] for requirement in test_requirements]
    assert 'pytest' in names
    # rosdep installs what package.xml names, so the same dependency must be there.
    root = ElementTree.parse(REPO_ROOT / 'package.xml').getroot()
    assert 'python3-pytest' in [element.text.strip() for element in root.iter('test_depend')]


@pytest.mark.parametrize('executable', sorted(CONSOLE_SCRIPTS))
def test_console_script_is_an_executable_in_lib_package(colcon_install, executable):
    path = colcon_install / 'lib' / PACKAGE_NAME / executable
    assert path.is_file(), f'{path} missing; ros2 run would not find {executable}'
    assert os.access(path, os.X_OK)


@pytest.mark.parametrize('executable', sorted(CONSOLE_SCRIPTS))
def test_console_script_target_is_installed(colcon_install, colcon_install_env, executable):
    module, _, function = CONSOLE_SCRIPTS[executable].partition(':')
    site_packages = Path(colcon_install_env['PYTHONPATH'].split(os.pathsep)[0])
    module_file = site_packages.joinpath(*module.split('.')).with_suffix('.py')
    assert module_file.is_file(), f'{executable}: {module_file} is not installed'
    tree = ast.parse(module_file.read_text(), filename=str(module_file))
    functions = {node.name for node in tree.body if isinstance(node, ast.FunctionDef)}
    assert function in functions, f'{executable}: {module} has no top-level {function}()'


def test_package_xml_is_installed(colcon_install):
    installed = colcon_install / 'share' / PACKAGE_NAME / 'package.xml'
    assert installed.read_bytes() == (REPO_ROOT / 'package.xml').read_bytes()


def test_ament_index_lists_the_package(colcon_install):
    marker = colcon_install / 'share' / 'ament_index' / 'resource_index' / 'packages'
    assert (marker / PACKAGE_NAME).is_file()


def test_parameter_file_is_installed_as_a_ros_parameter_file(colcon_install):
    installed = colcon_install / 'share' / PACKAGE_NAME / 'config' / 'ujoint.yaml'
    assert installed.is_file()
    assert installed.read_bytes() == (REPO_ROOT / 'config' / 'ujoint.yaml').read_bytes()
    document = yaml.safe_load(installed.read_text())
    # The shape `ros2 run ... --ros-args --params-file` accepts: node name -> ros__parameters.
    assert isinstance(document, dict) and document
    for node_name, section in document.items():
        assert isinstance(section, dict) and isinstance(section.get('ros__parameters'), dict), (
            f'{node_name}: no ros__parameters mapping')


def test_every_config_file_is_installed(colcon_install):
    sources = sorted(path for path in (REPO_ROOT / 'config').glob('*') if path.is_file())
    installed = colcon_install / 'share' / PACKAGE_NAME / 'config'
    missing = [path.name for path in sources if not (installed / path.name).is_file()]
    assert not missing, f'not installed by setup.py data_files: {missing}'


def test_every_launch_file_is_installed(colcon_install):
    sources = sorted(path for path in (REPO_ROOT / 'launch').glob('*') if path.is_file())
    assert sources, 'launch/ has no launch file'
    installed = colcon_install / 'share' / PACKAGE_NAME / 'launch'
    for source in sources:
        target = installed / source.name
        assert target.is_file(), f'{source.name} not installed by setup.py data_files'
        assert target.read_bytes() == source.read_bytes()


@pytest.mark.parametrize('executable', HELP_TOOLS)
def test_command_line_tool_answers_help(colcon_install, colcon_install_env, tmp_path, executable):
    completed = subprocess.run(
        [str(colcon_install / 'lib' / PACKAGE_NAME / executable), '--help'],
        env=colcon_install_env, cwd=tmp_path, stdin=subprocess.DEVNULL,
        capture_output=True, text=True, timeout=STARTUP_DEADLINE_S)
    output = completed.stdout + completed.stderr
    assert completed.returncode == 0, output
    assert 'usage' in completed.stdout.lower(), output
    assert 'Traceback' not in output, output


def _other_node_names(probe):
    return sorted(name for name, _ in probe.get_node_names_and_namespaces()
                  if name != probe.get_name())


@pytest.mark.parametrize('executable', NODE_EXECUTABLES)
def test_node_starts_and_exits_cleanly_on_sigint(
        colcon_install, colcon_install_env, tmp_path, monkeypatch, executable, ros_domain):
    domain_id = ros_domain
    env = child_environment(domain_id, colcon_install_env)
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain_id))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    stdout_path, stderr_path = tmp_path / 'stdout.txt', tmp_path / 'stderr.txt'

    def output():
        return stdout_path.read_text(errors='replace') + stderr_path.read_text(errors='replace')

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    probe = rclpy.create_node('ujoint_install_probe', context=context)
    with open(stdout_path, 'wb') as stdout, open(stderr_path, 'wb') as stderr:
        process = subprocess.Popen(
            [str(colcon_install / 'lib' / PACKAGE_NAME / executable)],
            env=env, cwd=tmp_path, stdin=subprocess.DEVNULL, stdout=stdout, stderr=stderr)
    try:
        # Up means: its node is in the ROS graph of this test's private domain.
        deadline = time.monotonic() + STARTUP_DEADLINE_S
        node_names = []
        while not node_names and process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
            node_names = _other_node_names(probe)
        assert process.poll() is None, f'{executable} exited early:\n{output()}'
        assert node_names, f'{executable} did not join the ROS graph:\n{output()}'
        process.send_signal(signal.SIGINT)
        return_code = process.wait(timeout=SHUTDOWN_DEADLINE_S)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
        probe.destroy_node()
        rclpy.shutdown(context=context)
    assert return_code == 0, f'{executable} (node {node_names}) exit code {return_code}:\n' \
        f'{output()}'
    assert 'Traceback' not in output(), output()
