# SPDX-License-Identifier: Apache-2.0
"""ujoint_ros.fastdds: when the node's process takes the package's Fast DDS profile."""

import pytest
from ujoint_ros.fastdds import use_package_profile
from ujoint_ros.parameters import config_path


def test_the_package_profile_is_taken_when_nothing_else_is_configured(tmp_path):
    environ = {'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp'}
    profile, why = use_package_profile(environ, tmp_path)
    assert why is None
    assert profile == config_path('fastdds_profile.xml') and profile.is_file()
    assert environ['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(profile)
    assert 'nackSupressionDuration' in profile.read_text()   # Fast DDS's own spelling
    assert use_package_profile({}, tmp_path)[1] is None, 'no RMW named: Fast DDS, the default'


@pytest.mark.parametrize('environ, file, reason', [
    ({'UJOINT_FASTDDS_PROFILE': 'off'}, None, 'UJOINT_FASTDDS_PROFILE=off'),
    ({'UJOINT_FASTDDS_PROFILE': 'False '}, None, 'UJOINT_FASTDDS_PROFILE=False'),
    ({'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}, None,
     'RMW_IMPLEMENTATION=rmw_cyclonedds_cpp'),
    ({'FASTRTPS_DEFAULT_PROFILES_FILE': '/mine.xml'}, None,
     'FASTRTPS_DEFAULT_PROFILES_FILE=/mine.xml'),
    ({'FASTDDS_DEFAULT_PROFILES_FILE': '/mine.xml'}, None,
     'FASTDDS_DEFAULT_PROFILES_FILE=/mine.xml'),
    ({}, 'DEFAULT_FASTRTPS_PROFILES.xml', 'DEFAULT_FASTRTPS_PROFILES.xml in '),
    ({'RMW_FASTRTPS_USE_QOS_FROM_XML': '1'}, None, 'RMW_FASTRTPS_USE_QOS_FROM_XML=1'),
])
def test_a_fast_dds_configuration_of_the_user_is_left_alone(tmp_path, environ, file, reason):
    if file:
        (tmp_path / file).write_text('<profiles/>')
    before = dict(environ)
    profile, why = use_package_profile(environ, tmp_path)
    assert profile is None and why.startswith(reason), why
    assert environ == before, 'the environment is not touched'


def test_any_other_switch_value_means_the_package_profile(tmp_path):
    environ = {'UJOINT_FASTDDS_PROFILE': 'on'}
    assert use_package_profile(environ, tmp_path)[0] is not None
