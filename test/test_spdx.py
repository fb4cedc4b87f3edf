# SPDX-License-Identifier: Apache-2.0
"""Every source file names its license (SPDX), and the license text is in the repository."""

from pathlib import Path
import re
import subprocess

REPO_ROOT = Path(__file__).resolve().parent.parent
SPDX_LINE = re.compile(r'SPDX-License-Identifier: Apache-2\.0\b')
HEADER_LINES = 3
SOURCE_SUFFIXES = ('.py', '.sh', '.bash', '.yaml', '.yml', '.cfg', '.ini', '.toml', '.xml')
SOURCE_NAMES = ('Makefile', 'package.xml', '.ci/run')
# Folders that are not the project's sources: the environment, colcon's output, caches.
NOT_SOURCE_DIRS = frozenset({
    '.venv', '.git', 'build', 'install', 'log', '__pycache__', '.pytest_cache', '.hypothesis',
    '.eggs',
})


def _project_files():
    """Files git knows (tracked, or new and not ignored); a walk where there is no git repo."""
    if (REPO_ROOT / '.git').exists():
        completed = subprocess.run(
            ['git', 'ls-files', '--cached', '--others', '--exclude-standard', '-z'],
            cwd=REPO_ROOT, capture_output=True, check=True)
        relative = [name for name in completed.stdout.decode().split('\0') if name]
        return sorted({REPO_ROOT / name for name in relative if (REPO_ROOT / name).is_file()})
    files = []
    for path in sorted(REPO_ROOT.rglob('*')):
        relative = path.relative_to(REPO_ROOT)
        if path.is_file() and not NOT_SOURCE_DIRS.intersection(relative.parts[:-1]) \
                and not relative.parts[0].endswith('.egg-info'):
            files.append(path)
    return files


def _is_source(path):
    relative = path.relative_to(REPO_ROOT).as_posix()
    if relative in SOURCE_NAMES or path.name in SOURCE_NAMES or path.suffix in SOURCE_SUFFIXES:
        return True
    with open(path, 'rb') as stream:
        return stream.read(2) == b'#!'


def test_project_file_listing_finds_the_package_sources():
    listed = {path.relative_to(REPO_ROOT).as_posix() for path in _project_files()}
    assert {'setup.py', 'package.xml', 'ujoint_ros/__init__.py', 'test/test_spdx.py'} <= listed
    assert not any(name.startswith('.venv/') for name in listed)


def test_every_source_file_has_an_spdx_line_near_the_top():
    missing = []
    for path in filter(_is_source, _project_files()):
        with open(path, errors='replace') as stream:
            head = [stream.readline() for _ in range(HEADER_LINES)]
        if not any(SPDX_LINE.search(line) for line in head):
            missing.append(str(path.relative_to(REPO_ROOT)))
    assert not missing, (
        f'no "SPDX-License-Identifier: Apache-2.0" in the first {HEADER_LINES} lines of:\n'
        + '\n'.join(missing))


def test_license_file_is_the_apache_2_text():
    text = ' '.join((REPO_ROOT / 'LICENSE').read_text().split())
    assert text.startswith(
        'Apache License Version 2.0, January 2004 http://www.apache.org/licenses/ '
        'TERMS AND CONDITIONS FOR USE, REPRODUCTION, AND DISTRIBUTION')
    sections = ['Definitions.', 'Grant of Copyright License.', 'Grant of Patent License.',
                'Redistribution.', 'Submission of Contributions.', 'Trademarks.',
                'Disclaimer of Warranty.', 'Limitation of Liability.',
                'Accepting Warranty or Additional Liability.']
    for number, title in enumerate(sections, start=1):
        assert f'{number}. {title}' in text
    assert 'END OF TERMS AND CONDITIONS' in text
