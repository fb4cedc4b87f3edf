# SPDX-License-Identifier: Apache-2.0
"""ament_pep257 over the whole repository, as ROS reviewers run it (ament's test template)."""

from pathlib import Path

from ament_pep257.main import main
import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
# The Python environment and colcon's output are not ours to lint (pydocstyle already skips
# folders whose name starts with '.' or '_'; .venv is listed anyway in case that changes).
EXCLUDED = [str(REPO_ROOT / name) for name in ('.venv', 'build', 'install', 'log')]


# pep257 over the whole tree.
@pytest.mark.slow
@pytest.mark.pep257
@pytest.mark.linter
def test_pep257():
    rc = main(argv=[str(REPO_ROOT), '--exclude', *EXCLUDED])
    assert rc == 0, 'Found code style errors / warnings'
