# SPDX-License-Identifier: Apache-2.0
"""The README documents what the package declares: parameters, executables, topics."""

from pathlib import Path
import re

from conftest import console_scripts
import pytest
from ujoint_ros.parameters import markdown_table, SPECS

REPO_ROOT = Path(__file__).resolve().parent.parent
README = (REPO_ROOT / 'README.md').read_text()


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


def test_readme_is_at_most_320_lines():
    """
    The README stays a document a newcomer reads in minutes; details go to doc/ (issue 22).

    250 until issue 28 (the example logs, what runs for real, the placeholder rule): 270;
    320 with the command node, the driveline and the table (issues 29, 30, 32).
    """
    lines = README.count('\n') + (not README.endswith('\n'))
    assert lines <= 320, \
        f'README.md has {lines} lines; move details to doc/ or benchmarks/NOTES.md'


def _relative_link_targets(text):
    """Return the relative targets of the Markdown links and images in ``text``, anchors cut."""
    targets = re.findall(r'\]\(([^)\s]+)(?:\s+"[^"]*")?\)', text)
    return [target.split('#')[0] for target in targets
            if not re.match(r'[a-z][a-z0-9+.-]*:', target) and not target.startswith('#')]


@pytest.mark.parametrize('page', ['README.md'] + sorted(
    str(path.relative_to(REPO_ROOT)) for path in (REPO_ROOT / 'doc').glob('*.md')))
def test_every_relative_link_points_to_a_file_that_exists(page):
    """A link of README.md or doc/*.md that names a missing file is a dead end for a reader."""
    path = REPO_ROOT / page
    targets = _relative_link_targets(path.read_text())
    if page == 'README.md':
        assert targets, 'found no relative link in README.md: is the pattern right?'
    missing = [target for target in targets if not (path.parent / target).exists()]
    assert not missing, f'{page} links to files that do not exist: {missing}'


def test_the_link_pattern_finds_links_and_skips_urls_and_anchors():
    text = ('[a](doc/model.md) ![b](doc/x.png) [c](https://example.com/y.md) [d](#top) '
            '[e](doc/tuning.md#threads) [f](mailto:a@b.c)')
    assert _relative_link_targets(text) == ['doc/model.md', 'doc/x.png', 'doc/tuning.md']
