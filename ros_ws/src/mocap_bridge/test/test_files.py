"""Hostile and foreign files: C3D units and scales, DTrack streams without ts, and mocap_to_bag on
inputs that give no bag (one line naming the file, exit 2, nothing left behind). mocap_analyze's
own readers (.npz) are tested in wheelchair_propulsion."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mocap_bridge import to_bag
from mocap_bridge.dtrack import format_frame
from mocap_bridge.messages import MARKER_NAMES_TOPIC
from mocap_bridge.recording import Recording
from mocap_bridge.sources import (
    MocapFileError,
    read_c3d,
    read_dtrack_log,
    read_recording,
    recording_from_dtrack_log,
    write_c3d,
    write_csv,
    write_dtrack_log,
    write_trc,
)
from mocap_bridge.testing import damaged_bytes, marker_recording

FIXTURES = Path(__file__).resolve().parents[4] / 'tests' / 'fixtures'
sys.path.insert(0, str(FIXTURES))
from make_ezc3d_fixtures import EZC3D_FRAMES, EZC3D_LABELS, ezc3d_truth  # noqa: E402

EZC3D_CM = FIXTURES / 'ezc3d_cm.c3d'
STREAM = FIXTURES / 'mocap_two_bodies.dtrack'
UNITS = {'mm': 1e-3, 'cm': 1e-2, 'm ': 1.0}


# ---------------------------------------------------------------------------------------- C3D

@pytest.mark.parametrize('name', ['ezc3d_cm.c3d', 'ezc3d_m.c3d'])
def test_c3d_written_by_ezc3d_with_units_per_marker_reads_in_metres(name):
    """ezc3d (an independent writer): header scale -1.0 beside POINT:SCALE -0.01 (float data: only
    the sign matters; the c3d library asserted equality) and POINT:UNITS one string per marker."""
    rec = read_c3d(FIXTURES / name)
    assert list(rec.markers) == list(EZC3D_LABELS) and len(rec) == EZC3D_FRAMES
    for k in range(EZC3D_FRAMES):
        got = np.array([rec.markers[label][k] for label in EZC3D_LABELS])
        np.testing.assert_allclose(got, np.array(ezc3d_truth(k)), atol=1e-6)


def test_c3d_with_a_unit_it_does_not_know_is_refused_not_read_as_mm():
    with pytest.raises(MocapFileError, match=r"ezc3d_unknown_unit\.c3d: unknown length unit 'yd'"):
        read_recording(FIXTURES / 'ezc3d_unknown_unit.c3d')


@given(units=st.lists(st.one_of(st.sampled_from(sorted(UNITS)),
                                st.text('abcdmnyz ', min_size=2, max_size=2)), min_size=3, max_size=3))
@settings(max_examples=60)
def test_c3d_units_per_marker_scale_each_marker_or_refuse_the_file(tmp_path_factory, units):
    """POINT:UNITS as an array (the bytes of the ezc3d file's 3 x 'cm' replaced): every marker in
    its own unit, and any unit the reader does not know refuses the file (never 'mm' by default)."""
    content = EZC3D_CM.read_bytes()
    assert content.count(b'cmcmcm') == 1
    path = tmp_path_factory.mktemp('units') / 'units.c3d'
    path.write_bytes(content.replace(b'cmcmcm', ''.join(units).encode()))
    known = [UNITS.get(u.strip() + (' ' if u.strip() == 'm' else '')) for u in units]
    if None in known:
        with pytest.raises(MocapFileError, match='unknown length unit'):
            read_recording(path)
        return
    rec = read_recording(path)
    for k in range(EZC3D_FRAMES):
        for j, label in enumerate(EZC3D_LABELS):
            in_file = np.array(ezc3d_truth(k)[j]) * 100.0  # the file holds cm values
            np.testing.assert_allclose(rec.markers[label][k], in_file * known[j], rtol=1e-6, atol=1e-9)


def test_trc_with_a_unit_it_does_not_know_is_refused(tmp_path):
    path = tmp_path / 'walk.trc'
    write_trc(path, Recording(np.arange(3) / 60, {}, {'LHAND': np.ones((3, 3))}))
    path.write_text(path.read_text().replace('\tmm\t', '\tfurlong\t'))
    with pytest.raises(MocapFileError, match=r"walk\.trc: unknown length unit 'furlong'"):
        read_recording(path)


# ---------------------------------------------------------------------------- DTrack streams

def test_a_stream_where_one_datagram_lacks_ts_stays_on_the_dtrack_time_axis(tmp_path):
    """One frame without ts got its receive time (hours from the DTrack times): the analysis then
    tried to resample 1.7e9 s of recording (760 GiB)."""
    datagrams = read_dtrack_log(STREAM).datagrams
    datagrams[5] = (datagrams[5][0], re.sub(rb'ts [^\n]*\n', b'', datagrams[5][1]))
    path = tmp_path / 'no_ts.dtrack'
    write_dtrack_log(path, datagrams)
    rec = recording_from_dtrack_log(path)
    full = recording_from_dtrack_log(STREAM)
    np.testing.assert_allclose(rec.t, full.t, atol=1e-3)  # the missing one from its receive time
    assert rec.duration < 3.0


# --------------------------------------------------------------------------------- the CLIs

def run_to_bag(capsys, *argv: str) -> tuple[int, str]:
    rc = to_bag.main([str(a) for a in argv])
    return rc, capsys.readouterr().err


def test_to_bag_publishes_the_marker_labels_once_in_id_order(tmp_path, capsys):
    src = tmp_path / 'two.csv'
    write_csv(src, marker_recording())
    assert run_to_bag(capsys, src, '-o', tmp_path / 'bag')[0] == 0
    from rclpy.serialization import deserialize_message
    from rosbags.rosbag2 import Reader
    from std_msgs.msg import String

    with Reader(tmp_path / 'bag') as reader:
        stamps = {conn.topic: [] for conn in reader.connections}
        names = []
        for conn, t_ns, raw in reader.messages():
            stamps[conn.topic].append(t_ns)
            if conn.topic == '/' + MARKER_NAMES_TOPIC:
                names.append(deserialize_message(bytes(raw), String).data)
    assert names == ['LHAND\nRHAND']
    assert stamps['/' + MARKER_NAMES_TOPIC][0] == stamps['/mocap/markers'][0]  # at the first frame's stamp


def hostile_inputs(tmp: Path) -> dict[str, list[str]]:
    """Inputs that give no bag, as mocap_to_bag arguments (besides -o)."""
    c3d = tmp / 'ok.c3d'
    write_c3d(c3d, marker_recording())
    cases = {'missing': [str(tmp / 'nothing.c3d')], 'directory': [str(tmp), '--format', 'c3d']}
    for name, content in {'truncated.c3d': c3d.read_bytes()[:700], 'empty.csv': b'', 'bad.trc': b'x\ny\n',
                          'empty.dtrack': b'', 'random.dtrack': bytes(range(256)) * 8,
                          'inf.dtrack': b'# dtrack-log 1\n@ inf 5\nfr 1\n\n'}.items():
        (tmp / name).write_bytes(content)
        cases[name] = [str(tmp / name)]
    (tmp / 'bad.yaml').write_text('body_names: {a: 1}\n')
    cases['bad names yaml'] = [str(STREAM), '--names', str(tmp / 'bad.yaml')]
    cases['start inf'] = [str(c3d), '--start-time', 'inf']
    return cases


def test_to_bag_on_inputs_that_give_no_bag_says_why_in_one_line_and_leaves_nothing(tmp_path, capsys):
    inputs = tmp_path / 'in'
    inputs.mkdir()
    (tmp_path / 'out').mkdir()
    for case, argv in hostile_inputs(inputs).items():
        out = tmp_path / 'out' / case.replace(' ', '_')
        rc, err = run_to_bag(capsys, *argv, '-o', out)
        lines = err.strip().splitlines()
        assert rc == 2, (case, err)
        assert lines[-1].startswith('mocap_to_bag: ') and 'Traceback' not in err, (case, err)
        assert not out.exists() and list((tmp_path / 'out').iterdir()) == [], case  # no partial bag


def valid_files(tmp: Path) -> dict[str, bytes]:
    rec = marker_recording()
    write_c3d(tmp / 'a.c3d', rec)
    write_trc(tmp / 'a.trc', rec)
    write_csv(tmp / 'a.csv', rec)
    write_dtrack_log(tmp / 'a.dtrack', [(1000.0 + k / 60, format_frame(k + 1, k / 60)) for k in range(6)])
    files = {p.suffix[1:]: p.read_bytes() for p in tmp.iterdir()}
    files['ezc3d'] = EZC3D_CM.read_bytes()
    return files


@given(data=st.data())
@settings(max_examples=200)
def test_every_reader_on_truncated_or_damaged_bytes_raises_only_its_own_error(tmp_path_factory, data):
    """Truncated, bit-flipped or random bytes to every reader: a Recording, or MocapFileError naming
    the file; never a raw exception (struct.error, AssertionError, ...)."""
    tmp = tmp_path_factory.mktemp('fuzz')
    files = valid_files(tmp)
    kind = data.draw(st.sampled_from(sorted(files)))
    content = data.draw(damaged_bytes(files[kind]))
    fmt = 'c3d' if kind == 'ezc3d' else kind
    path = tmp / f'damaged.{fmt}'
    path.write_bytes(content)
    try:
        rec = read_recording(path)
    except MocapFileError as exc:
        assert str(path) in str(exc)
        return
    assert np.isfinite(rec.t).all()


def test_sender_on_a_file_it_cannot_read_says_why_in_one_line(tmp_path, capsys):
    from mocap_bridge import sender

    cases = hostile_inputs(tmp_path)
    for case in ('missing', 'directory', 'truncated.c3d', 'empty.csv', 'bad.trc'):
        path = cases[case][0]
        assert sender.main(['--input', path, '--port', '9', '--rate', '0']) == 2, case
        err = capsys.readouterr().err
        assert err.startswith(f'dtrack_sender: {path}: ') and len(err.strip().splitlines()) == 1, (case, err)
