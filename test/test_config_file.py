# SPDX-License-Identifier: Apache-2.0
"""config/ujoint.yaml lists every declared parameter with its default, read-only ones marked."""

import re

from conftest import REPO_ROOT
import pytest
from ujoint_ros.parameters import SPEC_BY_NAME, SPECS
import yaml

CONFIG = REPO_ROOT / 'config' / 'ujoint.yaml'


def test_config_holds_the_default_of_every_declared_parameter_and_nothing_else():
    values = yaml.safe_load(CONFIG.read_text())['/**']['ros__parameters']
    assert sorted(values) == sorted(spec.name for spec in SPECS)
    for spec in SPECS:
        assert values[spec.name] == spec.default, spec.name
        assert type(values[spec.name]) is type(spec.default), spec.name


def _groups():
    """Return {parameter: the comment lines above its group} of the config's text."""
    groups, comment, in_group = {}, [], False
    for line in CONFIG.read_text().splitlines():
        match = re.match(r'    (#.*|(\w+):.*)$', line)
        if match is None:
            continue
        if match.group(1).startswith('#'):
            comment = comment + [match.group(1)] if not in_group else [match.group(1)]
            in_group = False
        else:
            groups[match.group(2)] = ' '.join(comment)
            in_group = True
    return groups


@pytest.mark.parametrize('name', [spec.name for spec in SPECS])
def test_config_marks_a_parameter_read_only_exactly_when_it_is(name):
    """Each group of parameters is headed by a comment; it says (read-only) for read-only ones."""
    heading = _groups()[name]
    assert ('(read-only)' in heading) == SPEC_BY_NAME[name].read_only, (name, heading)
