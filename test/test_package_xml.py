# SPDX-License-Identifier: Apache-2.0
"""
package.xml: valid for catkin_pkg (what colcon and rosdep read), and in step with setup.py.

rosdep installs exactly what package.xml names, so every module the package, its launch files and
its tests import must be covered by a dependency there, spelled as a rosdep key.
"""

import ast
from pathlib import Path
import sys

from catkin_pkg.package import parse_package
from conftest import PACKAGE_NAME, REPO_ROOT, setup_py_argument
import pytest

# rosdep keys of the Python libraries that are not ROS packages (ROS packages are their own key).
PYTHON_ROSDEP_KEYS = {
    'catkin_pkg': 'python3-catkin-pkg',
    'dask': 'python3-dask',
    'distributed': 'python3-distributed',
    'duckdb': 'python3-duckdb-pip',
    'hypothesis': 'python3-hypothesis',
    'lz4': 'python3-lz4',
    'matplotlib': 'python3-matplotlib',
    'PIL': 'python3-pil',
    'mcap': 'python3-mcap',
    'mcap_ros2': 'python3-mcap-ros2-support-pip',
    'mujoco': 'python3-mujoco-pip',
    'numpy': 'python3-numpy',
    'pandas': 'python3-pandas',
    'polars': 'python3-polars-pip',
    'psutil': 'python3-psutil',
    'pyarrow': 'python3-pyarrow-pip',
    'pytest': 'python3-pytest',
    'rosbags': 'python3-rosbags',
    'scipy': 'python3-scipy',
    'tqdm': 'python3-tqdm',
    'yourdfpy': 'python3-yourdfpy-pip',
    'yaml': 'python3-yaml',
    'zstandard': 'python3-zstandard',
}
# ROS packages imported from Python whose names follow no *_msgs-like pattern.
ROS_PACKAGES = {
    'ament_flake8', 'ament_index_python', 'ament_pep257', 'launch', 'launch_ros', 'rclpy',
    'rosbag2_py', 'rosidl_runtime_py', 'rpyutils', 'xacro',
}
ROS_PACKAGE_SUFFIXES = ('_msgs', '_srvs', '_interfaces')


@pytest.fixture(scope='module')
def package():
    parsed = parse_package(str(REPO_ROOT / 'package.xml'))
    parsed.evaluate_conditions({'ROS_VERSION': '2', 'ROS_PYTHON_VERSION': '3'})
    return parsed


def _names(dependencies):
    return {dependency.name for dependency in dependencies if dependency.evaluated_condition}


def rosdep_key(module):
    """Return the rosdep key that provides top-level ``module``, or None if it is unknown."""
    if module in PYTHON_ROSDEP_KEYS:
        return PYTHON_ROSDEP_KEYS[module]
    if module in ROS_PACKAGES or module.endswith(ROS_PACKAGE_SUFFIXES):
        return module
    # A ROS package installed here (the venv is an ament prefix) is its own key too.
    if (Path(sys.prefix) / 'share' / module / 'package.xml').is_file():
        return module
    return None


def imported_modules(paths, local_modules=()):
    """Return ``{top-level module: [file:line, ...]}`` of the absolute imports in ``paths``."""
    ignored = set(sys.stdlib_module_names) | {PACKAGE_NAME, '__future__'} | set(local_modules)
    modules = {}
    for path in paths:
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top_level = name.partition('.')[0]
                if top_level not in ignored:
                    where = f'{path.relative_to(REPO_ROOT)}:{node.lineno}'
                    modules.setdefault(top_level, []).append(where)
    return modules


def _uncovered(modules, declared):
    problems = []
    for module, places in sorted(modules.items()):
        key = rosdep_key(module)
        if key is None:
            problems.append(f'{module} ({places[0]}): no rosdep key known, add it to '
                            'PYTHON_ROSDEP_KEYS in this test and to package.xml')
        elif key not in declared:
            problems.append(f'{module} ({places[0]}): package.xml lacks {key}')
    return problems


def test_package_xml_is_valid_format_3(package):
    package.validate()
    assert package.package_format == 3


def test_build_type_is_ament_python(package):
    assert package.get_build_type() == 'ament_python'


def test_name_matches_setup_py(package):
    assert package.name == setup_py_argument('name') == PACKAGE_NAME


def test_version_matches_setup_py(package):
    assert package.version == setup_py_argument('version')


def test_license_is_apache_2_in_both(package):
    assert [str(license_) for license_ in package.licenses] == ['Apache-2.0']
    assert setup_py_argument('license') == 'Apache-2.0'


def test_maintainer_matches_setup_py(package):
    maintainers = [(maintainer.name, maintainer.email) for maintainer in package.maintainers]
    expected = (setup_py_argument('maintainer'), setup_py_argument('maintainer_email'))
    assert expected in maintainers


def test_pytest_is_a_test_depend(package):
    assert 'python3-pytest' in _names(package.test_depends)


def test_rosdep_key_map_knows_the_ros_and_python_names():
    # The map must tell a ROS package (its own key) from a Python library (python3-*).
    assert rosdep_key('sensor_msgs') == 'sensor_msgs'
    assert rosdep_key('rclpy') == 'rclpy'
    assert rosdep_key('yaml') == 'python3-yaml'
    assert rosdep_key('a_module_nobody_packages') is None


def test_every_module_the_package_imports_is_an_exec_depend(package):
    sources = sorted((REPO_ROOT / PACKAGE_NAME).rglob('*.py'))
    modules = imported_modules(sources)
    assert 'rclpy' in modules or not (REPO_ROOT / PACKAGE_NAME / 'node.py').exists()
    problems = _uncovered(modules, _names(package.exec_depends))
    assert not problems, '\n'.join(problems)


def test_every_module_the_launch_files_import_is_an_exec_depend(package):
    modules = imported_modules(sorted((REPO_ROOT / 'launch').glob('*.py')))
    problems = _uncovered(modules, _names(package.exec_depends))
    assert not problems, '\n'.join(problems)


def test_every_module_the_tests_import_is_a_test_or_exec_depend(package):
    sources = sorted((REPO_ROOT / 'test').rglob('*.py'))
    local_modules = {path.stem for path in sources}
    modules = imported_modules(sources, local_modules)
    declared = _names(package.test_depends) | _names(package.exec_depends)
    problems = _uncovered(modules, declared)
    assert not problems, '\n'.join(problems)
