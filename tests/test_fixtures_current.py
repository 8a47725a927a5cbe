"""The golden fixtures are what tests/fixtures/make_fixtures.py makes (regenerate them with it)."""

from __future__ import annotations

import sys

from syslib import FIXTURES

from mecanum_ros_common.bagio import read_bag

sys.path.insert(0, str(FIXTURES))
import make_fixtures


def test_golden_bags_match_their_generator():
    for name, messages in make_fixtures.fixtures().items():
        stored = list(read_bag(FIXTURES / name))
        assert [(m.topic, m.msgtype, m.stamp_ns, m.data) for m in stored] == \
            [(m.topic, m.msgtype, m.stamp_ns, m.data) for m in messages], f'{name} is stale'


def test_mocap_stream_matches_its_generator(tmp_path):
    fresh = tmp_path / 'stream.dtrack'
    make_fixtures.write_mocap_fixture(fresh)
    assert fresh.read_bytes() == (FIXTURES / 'mocap_two_bodies.dtrack').read_bytes()


def test_c3d_matches_its_generator(tmp_path):
    fresh = tmp_path / 'markers.c3d'
    make_fixtures.write_c3d_fixture(fresh)
    assert fresh.read_bytes() == (FIXTURES / 'mocap_markers.c3d').read_bytes()
