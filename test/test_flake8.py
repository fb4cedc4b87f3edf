# SPDX-License-Identifier: Apache-2.0
"""ament_flake8 over the whole repository, as ROS reviewers run it (ament's test template)."""

from pathlib import Path

from ament_flake8.main import main_with_errors
import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
# The Python environment and colcon's output are not ours to lint.
EXCLUDED = [str(REPO_ROOT / name) for name in ('.venv', 'build', 'install', 'log')]


# flake8 over the whole tree: about half a minute here.
@pytest.mark.slow
@pytest.mark.flake8
@pytest.mark.linter
def test_flake8(monkeypatch):
    # ament_flake8 also excludes every folder under the working directory whose name starts with
    # '.' or '_' (.git, __pycache__, .pytest_cache), so run it from the repository root.
    monkeypatch.chdir(REPO_ROOT)
    rc, errors = main_with_errors(argv=[str(REPO_ROOT), '--exclude', *EXCLUDED])
    assert rc == 0, \
        'Found %d code style errors / warnings:\n' % len(errors) + '\n'.join(errors)
