# SPDX-License-Identifier: Apache-2.0
"""The README documents what the package declares: parameters, executables, topics."""

from pathlib import Path

from conftest import console_scripts
import pytest
from ujoint_ros.parameters import markdown_table, SPECS

README = (Path(__file__).resolve().parent.parent / 'README.md').read_text()


@pytest.mark.parametrize('name', [spec.name for spec in SPECS])
def test_readme_documents_every_declared_parameter(name):
    """Each declared parameter has a row in the README's parameter table."""
    assert f'| `{name}` |' in README, f'README has no row for parameter {name}'


def test_readme_parameter_table_is_the_declared_specs():
    """The table gives each parameter's default, read-only flag and description from SPECS."""
    table = markdown_table()
    start = README.index(table[0])
    assert README[start:].split('\n\n')[0].split('\n') == table, \
        ('the parameter table of README.md differs from SPECS; '
         'run tools/readme_parameter_table.py --write')


@pytest.mark.parametrize('executable', sorted(console_scripts()))
def test_readme_names_every_executable(executable):
    """Each executable that setup.py installs is named in the README."""
    assert f'`{executable}`' in README


def test_readme_gives_the_two_commands():
    """The two commands a new user runs, and the ones .ci/run relies on."""
    assert 'make demo' in README and 'make test' in README
    ci = (Path(__file__).resolve().parent.parent / '.ci' / 'run').read_text()
    assert 'make test' in ci
