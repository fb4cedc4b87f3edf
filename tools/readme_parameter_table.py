# SPDX-License-Identifier: Apache-2.0
"""
Write the README's parameter table from ``SPECS``, the one place parameters are declared.

    .venv/bin/python tools/readme_parameter_table.py          # print the table
    .venv/bin/python tools/readme_parameter_table.py --write  # replace it in README.md

``test/test_readme.py`` checks that README.md holds exactly this table.
"""

import argparse
from pathlib import Path
import sys

REPO_ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO_ROOT))

from ujoint_ros.parameters import markdown_table  # noqa: E402


def replace_table(readme_text):
    """Return ``readme_text`` with its parameter table (up to the next blank line) replaced."""
    table = markdown_table()
    start = readme_text.index(table[0])
    end = readme_text.index('\n\n', start)
    return readme_text[:start] + '\n'.join(table) + readme_text[end:]


def main(argv=None):
    """Print the table, or write it into README.md with --write."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--write', action='store_true', help='replace the table in README.md')
    args = parser.parse_args(argv)
    readme = REPO_ROOT / 'README.md'
    if args.write:
        readme.write_text(replace_table(readme.read_text()))
    else:
        print('\n'.join(markdown_table()))
    return 0


if __name__ == '__main__':
    sys.exit(main())
