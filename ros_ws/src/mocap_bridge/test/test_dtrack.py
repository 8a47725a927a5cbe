"""DTrack2 parser and formatter: every line type, units, rotation convention, hostile input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mocap_bridge import dtrack, dtrack_parse
from mocap_bridge.dtrack import format_frame, format_parsed, parse_frame
from mocap_bridge.transforms import matrix_to_quaternion, quaternion_to_matrix

# A frame as DTrack2 documents it (older 6-value location block, which must also work).
MANUAL_6D = ('6d 1 [0 1.000][326.848 -187.216 109.503 -160.4704 -3.6963 -7.0913]'
             '[-0.940508 -0.339238 0.019025 0.333599 -0.932599 -0.137735 0.064467 -0.122158 0.990414]')


def rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_x(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


reference_parse = dtrack.parse_frame_reference  # the compiled scanner and the fast path switched off


def compiled_parse(data) -> dtrack.DTrackFrame | None:
    """The one-pass scanner alone (numba-compiled, or plain Python without numba); None: declined."""
    frame = dtrack.DTrackFrame()
    raw = dtrack_parse._as_bytes(frame, data)
    return frame if raw is not None and dtrack_parse._compiled_into(frame, raw) else None


def assert_same(a: dtrack.DTrackFrame, b: dtrack.DTrackFrame) -> None:
    assert a.frame_number == b.frame_number and a.timestamp == b.timestamp
    for name in ('body_ids', 'body_quality', 'body_tracked', 'body_positions', 'body_rotations',
                 'marker_ids', 'marker_quality', 'marker_positions', 'hybrid_ids', 'hybrid_state',
                 'hybrid_tracked', 'hybrid_positions', 'hybrid_rotations'):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def assert_identical(a: dtrack.DTrackFrame, b: dtrack.DTrackFrame) -> None:
    """Every field: scalars, lists, array dtypes, shapes, values bit for bit (NaN, signed zeros)."""
    for name in ('frame_number', 'timestamp', 'latency', 'calibrated_bodies', 'errors', 'skipped'):
        x, y = getattr(a, name), getattr(b, name)
        assert x == y and type(x) is type(y), (name, x, y)
    for name in dtrack.DTrackFrame.__slots__:
        x = getattr(a, name)
        if isinstance(x, np.ndarray):
            y = getattr(b, name)
            assert (x.dtype, x.shape, x.flags.c_contiguous) == (y.dtype, y.shape, y.flags.c_contiguous), name
            assert x.tobytes() == y.tobytes(), name
    assert_same(a, b)
    assert [b.quaternion is None for b in a.bodies] == [q.quaternion is None for q in b.bodies]


def check_compiled(data) -> dtrack.DTrackFrame | None:
    """When the scanner takes data, its frame is identical to the Python path's (which then has no
    errors) and equals the reference; parse_frame gives the same."""
    got = compiled_parse(data)
    if got is not None:
        assert_identical(got, dtrack.parse_frame_python(data))
        assert_same(got, reference_parse(data))
        assert_identical(parse_frame(data), got)
    return got


def test_scalar_lines():
    f = parse_frame('fr 123456\nts 39599.960938\n6dcal 4\n')
    assert (f.frame_number, f.timestamp, f.calibrated_bodies, f.errors) == (123456, 39599.960938, 4, [])
    # the frame counter is 32-bit unsigned (10 digits); beyond that it is malformed
    assert parse_frame('fr 4294967295\n').frame_number == 4294967295
    big = parse_frame('fr 4294967296\n')
    assert big.frame_number is None and big.errors == ['fr: malformed frame counter']
    g = parse_frame(b'fr 7\r\nts2 39599 960938 1250\r\n')
    assert g.timestamp == pytest.approx(39599.960938, abs=1e-9)
    assert g.latency == pytest.approx(1.25e-3)


def test_6d_from_the_manual_mm_to_m_and_column_wise_rotation():
    f = parse_frame(MANUAL_6D)
    assert f.errors == []
    body = f.bodies[0]
    assert body.id == 0 and body.quality == 1.0 and body.tracked
    np.testing.assert_allclose(body.position, [0.326848, -0.187216, 0.109503], rtol=0, atol=1e-12)
    # b0 b1 b2 is the FIRST COLUMN: R[:, 0] = (-0.940508, -0.339238, 0.019025)
    np.testing.assert_allclose(body.rotation[:, 0], [-0.940508, -0.339238, 0.019025])
    np.testing.assert_allclose(body.rotation[0], [-0.940508, 0.333599, 0.064467])


def test_known_rotation_gives_the_same_quaternion():
    rotation = rot_z(0.7) @ rot_x(-0.3)
    text = format_frame(1, 0.0, bodies=[(3, 0.9, np.array([0.1, 0.2, 0.3]), rotation)])
    body = parse_frame(text).bodies[0]
    c, s = math.cos(0.35), math.sin(0.35)  # q = qz(0.7) * qx(-0.3)
    qz = np.array([0.0, 0.0, s, c])
    qx = np.array([math.sin(-0.15), 0.0, 0.0, math.cos(-0.15)])
    x1, y1, z1, w1 = qz
    x2, y2, z2, w2 = qx
    expected = np.array([w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2, w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                         w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2, w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2])
    np.testing.assert_allclose(body.quaternion, expected, atol=2e-6)
    np.testing.assert_allclose(body.rotation, rotation, atol=1e-6)
    np.testing.assert_allclose(body.position, [0.1, 0.2, 0.3], atol=1e-9)


def test_rotation_helpers_round_trip_everywhere_including_180_degrees():
    rng = np.random.default_rng(4)
    q = rng.normal(size=(500, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 3] < 0] *= -1
    q[:3] = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]]  # 180 degrees about x, y, z
    np.testing.assert_allclose(matrix_to_quaternion(quaternion_to_matrix(q)), q, atol=1e-12)


def test_quality_minus_one_is_never_a_pose():
    f = parse_frame('fr 1\n6d 2 [0 -1.000][100.0 200.0 300.0][1 0 0 0 1 0 0 0 1] '
                    '[1 0.500][1.000 2.000 3.000][1.000000 0.000000 0.000000 0.000000 1.000000 0.000000 '
                    '0.000000 0.000000 1.000000]\n')
    assert [b.id for b in f.bodies] == [0, 1]
    untracked, tracked = f.bodies
    assert untracked.quality == -1.0 and not untracked.tracked
    assert untracked.position is None and untracked.rotation is None and untracked.quaternion is None
    assert np.isnan(f.body_positions[0]).all()
    assert tracked.tracked and tracked.quality == 0.5
    assert [b.id for b in f.tracked_bodies] == [1]


def test_3d_markers_and_6di_hybrid_bodies():
    f = parse_frame('fr 2\n3d 2 [1 1.000][1000.0 -2000.0 500.5] [7 0.800][1.000 2.000 3.000]\n'
                    '6di 2 [0 2 0.120][1000.0 0.0 0.0][1 0 0 0 1 0 0 0 1] '
                    '[1 0 0.000][0 0 0][1 0 0 0 1 0 0 0 1]\n')
    assert f.errors == []
    assert [m.id for m in f.markers] == [1, 7]
    np.testing.assert_allclose(f.markers[0].position, [1.0, -2.0, 0.5005])
    assert f.markers[1].quality == 0.8
    tracked, idle = f.hybrid_bodies
    assert tracked.state == 2 and tracked.error == pytest.approx(0.12) and tracked.tracked
    np.testing.assert_allclose(tracked.position, [1.0, 0.0, 0.0])
    assert idle.state == 0 and not idle.tracked and idle.position is None


def test_unknown_lines_skipped_and_extra_values_in_a_block_ignored():
    text = ('fr 3\n6df2 1 1 [0 1.000 3 2][0 0 0][1 0 0 0 1 0 0 0 1][0 0.5 0.5]\ngl 0\n'
            '6d 1 [4 1.000 99 98][10.0 20.0 30.0 7 7 7 7][1 0 0 0 1 0 0 0 1 5 5]\n'
            '3d 1 [2 1.000 9][1.0 2.0 3.0 4.0]\nfuture_line whatever [1 2 3]\n')
    f = parse_frame(text)
    assert f.errors == []
    assert f.skipped == ['6df2', 'gl', 'future_line']
    np.testing.assert_allclose(f.bodies[0].position, [0.01, 0.02, 0.03])
    np.testing.assert_allclose(f.markers[0].position, [0.001, 0.002, 0.003])


def test_malformed_records_are_reported_and_the_rest_kept():
    text = ('fr 9\n6d 3 [0 1.000][1 2 3][1 0 0 0 1 0 0 0 1] [1 1.000][1 2][1 0 0 0 1 0 0 0 1] '
            '[2 1.000][4 5 6][1 0 0 0 1 0 0 0 1]\n3d 2 [1 1.000][1 x 3] [2 1.000][4.0 5.0 6.0]\n')
    f = parse_frame(text)
    assert [b.id for b in f.bodies] == [0, 2]
    assert [m.id for m in f.markers] == [2]
    assert len(f.errors) >= 2


def test_a_tracked_body_whose_matrix_is_not_a_rotation_gets_no_pose():
    mirror = '[-1 0 0 0 1 0 0 0 1]'  # det -1
    sheared = '[1 0.5 0 0 1 0 0 0 1]'
    f = parse_frame(f'6d 3 [0 1.0][0 0 0]{mirror} [1 1.0][0 0 0]{sheared} [2 1.0][0 0 0][1 0 0 0 1 0 0 0 1]')
    assert [b.tracked for b in f.bodies] == [False, False, True]
    assert f.errors


def test_canonical_fast_path_equals_the_reference_path():
    rng = np.random.default_rng(1)
    bodies = [(i, float(rng.uniform(0, 1)), rng.uniform(-3, 3, 3), rot_z(rng.uniform(-3, 3)) @ rot_x(1.0))
              for i in range(20)]
    bodies[5] = (5, -1.0, None, None)
    markers = [(j + 1, 1.0, rng.uniform(-3, 3, 3)) for j in range(50)]
    text = format_frame(77, 123.25, bodies=bodies, markers=markers, calibrated_bodies=20)
    fast = parse_frame(text)
    assert fast.errors == []
    assert_same(fast, reference_parse(text))
    assert format_parsed(fast) == text
    assert check_compiled(text) is not None


@pytest.mark.parametrize('text', [
    _CANONICAL := 'fr 12\r\nts 39599.960938\r\n6dcal 2\r\n'
    '6d 2 [0 1.000][326.848 -187.216 109.503][-0.940508 -0.339238 0.019025 0.333599 -0.932599 -0.137735 '
    '0.064467 -0.122158 0.990414] [1 -1.000][0.000 0.000 0.000][0.000000 0.000000 0.000000 0.000000 '
    '0.000000 0.000000 0.000000 0.000000 0.000000]\r\n3d 3 [1 1.000][-0.000 2.5 3.] [2 -1.000][1.0 2.0 3.0] '
    '[5 0.500][-.5 0.0 1e0.0]\r\n'.replace(' 1e0.0', ' 10.0'),
    'fr 1\nts2 39599 960938 1250\ngl 0\n6df2 1 1 [0]\n' + MANUAL_6D + '\n',
    'fr 1\nts2 5 7\n6di 2 [0 2 0.120][1000.0 0.0 0.0][1. 0. 0. 0. 1. 0. 0. 0. 1.]'
    '[1 0 0.000][0.0 0.0 0.0][0.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0]\n6d 0\n3d 0 junk\n',
    '  fr 3 extra\t\n\x0bts 7\n\n',
    '',
])
def test_compiled_scanner_takes_canonical_frames(text):
    got = check_compiled(text)
    assert got is not None and got.errors == []


@pytest.mark.parametrize('text', [
    'fr 1\nfr 2\n', 'ts 1e3\n', 'ts -1.0\n', 'ts2 1\n', '6dcal x\n',
    '6d 1 [0 1.000][1 2 3][1 0 0 0 1 0 0 0 1]',  # integers where DTrack writes decimals
    '6d 2 [0 1.0][1.0 2.0 3.0][1.0 0.0 0.0 0.0 1.0 0.0 0.0 0.0 1.0]'
    '[0 1.0][1.0 2.0 3.0][1.0 0.0 0.0 0.0 1.0 0.0 0.0 0.0 1.0]',  # repeated id
    '3d 1 [1 1.0][1.0  2.0 3.0]', '3d 1 [1 2.0][1.000000000000000 2.0 3.0]', '3d 1 [-1 1.0][1.0 2.0 3.0]',
    '6d 1 [0 1.0][1.0 2.0 3.0][1.0 0.5 0.0 0.0 1.0 0.0 0.0 0.0 1.0]',  # tracked, not a rotation
    '6d 1 [0 1.0][1.0 2.0 3.0][-1.0 0.0 0.0 0.0 1.0 0.0 0.0 0.0 1.0]',  # mirrored
    '6d 1 [0 1.0][1.0 2.0 3.0][1.0005 0.0 0.0 0.0 1.0 0.0 0.0 0.0 1.0]',  # at the tolerance
])
def test_compiled_scanner_declines_what_the_python_path_reports_or_decides(text):
    assert compiled_parse(text) is None
    assert_identical(parse_frame(text), dtrack.parse_frame_python(text))


def test_repeated_ids_and_lines():
    f = parse_frame('fr 1\nfr 2\n6d 2 [3 1.0][0 0 0][1 0 0 0 1 0 0 0 1] [3 1.0][5 5 5][1 0 0 0 1 0 0 0 1]')
    assert f.frame_number == 1
    assert [b.id for b in f.bodies] == [3]
    np.testing.assert_array_equal(f.bodies[0].position, [0.0, 0.0, 0.0])
    assert len(f.errors) == 2


@pytest.mark.parametrize('data', [None, 12, b'', b'\x00\xff' * 50, '6d', '6d -1', '6d 99999999999 [0 1]',
                                  '6d 2 [0 1.0][1 2 3][1 0 0 0 1 0 0 0 1', 'fr -3\nts nan\nts2 1 2000000',
                                  '6d 1 [0 1.0][1e400 0 0][1 0 0 0 1 0 0 0 1]',
                                  '6d 1 [nan 1.0][0 0 0][1 0 0 0 1 0 0 0 1]',
                                  '3d 1 [1 1.0][inf 0 0]', '6d 1 [[0 1.0]][0 0 0][1 0 0 0 1 0 0 0 1]'])
def test_hostile_examples(data):
    f = parse_frame(data)
    assert not f.body_tracked.any()
    assert len(f.marker_ids) == 0


def _sane(frame: dtrack.DTrackFrame) -> None:
    for body in frame.bodies + frame.hybrid_bodies:
        if body.tracked:
            assert np.isfinite(body.position).all() and np.isfinite(body.rotation).all()
            assert np.abs(body.rotation.T @ body.rotation - np.eye(3)).max() <= dtrack.ORTHO_TOL * 1.01
            assert np.linalg.det(body.rotation) > 0
            assert np.isfinite(body.quaternion).all()
    for body in frame.bodies:
        assert body.tracked == (body.quality >= 0 and body.tracked)
        if body.quality < 0:
            assert not body.tracked
    assert np.isfinite(frame.marker_positions).all()


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=600))
def test_random_bytes_never_raise(data):
    frame = parse_frame(data)
    _sane(frame)
    assert not frame.body_tracked.any() and not frame.hybrid_tracked.any()  # noise is never a pose
    check_compiled(data)


_BASE = format_frame(
    5, 10.5,
    bodies=[(0, 1.0, np.array([0.1, -0.2, 0.3]), rot_z(0.3)), (1, -1.0, None, None),
            (2, 0.7, np.array([1.0, 2.0, 3.0]), rot_x(2.0))],
    markers=[(1, 1.0, np.array([0.5, 0.5, 0.5])), (2, 1.0, np.array([-1.0, 0.0, 2.0]))],
    hybrids=[(0, 2, 0.1, np.array([0.0, 0.0, 1.0]), rot_z(-1.0))])
_ALPHABET = [*list('0123456789.-+ e[]\n\r\tx'), 'nan', 'inf', '-1', '6d', '3d', ' [', '] ', '][',
             '- ', ']-', '-]']


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.integers(0, len(_BASE)), st.integers(0, 3), st.sampled_from(_ALPHABET)),
                min_size=1, max_size=6))
def test_mutated_frames_never_raise_and_fast_equals_reference(edits):
    text = _BASE
    for pos, cut, insert in edits:
        pos = min(pos, len(text))
        text = text[:pos] + insert + text[pos + cut:]
    fast = parse_frame(text)
    _sane(fast)
    assert_same(fast, reference_parse(text))
    check_compiled(text)


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2), st.sampled_from(['-1.000', '-1', '-0.5']))
def test_quality_set_negative_never_tracked(index, quality):
    lines = _BASE.split('\r\n')
    six = next(i for i, line in enumerate(lines) if line.startswith('6d '))
    records = lines[six].split(' [')
    head, recs = records[0], records[1:]
    rec = recs[index]  # 'id q][x y z][b0 .. b8]'
    recs[index] = f'{rec.split(" ")[0]} {quality}' + rec[rec.index(']'):]
    lines[six] = ' ['.join([head, *recs])
    f = parse_frame('\r\n'.join(lines))
    assert not f.body_tracked[f.body_ids == index].any()


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.lists(st.tuples(st.integers(0, len(_BASE)), st.integers(0, 3), st.sampled_from(_ALPHABET)),
                         max_size=3), min_size=1, max_size=8))
def test_batch_parse_equals_frame_by_frame(frames_edits):
    texts = []
    for edits in frames_edits:
        text = _BASE
        for pos, cut, insert in edits:
            pos = min(pos, len(text))
            text = text[:pos] + insert + text[pos + cut:]
        texts.append(text)
    texts.append(_BASE.replace('[2 0.700]', '[0 0.700]'))  # a repeated id inside one frame
    batch = dtrack.parse_frames(texts)
    assert len(batch) == len(texts)
    for text, got in zip(texts, batch, strict=True):
        one = parse_frame(text)
        assert_same(got, one)
        assert got.errors == one.errors  # the same errors in the same order


_NUMBER = st.one_of(st.floats(-5e3, 5e3), st.sampled_from([0.0, -0.0, -1e-7, 1e-7, 0.5, -0.5]))


_XYZ = st.lists(_NUMBER, min_size=3, max_size=3)
_BODIES = st.lists(st.tuples(st.integers(0, 40), st.sampled_from([1.0, 0.25, 0.0, -1.0]), _XYZ,
                             st.floats(-4, 4), st.floats(-4, 4)), max_size=6)
_MARKERS = st.lists(st.tuples(st.integers(1, 99), st.sampled_from([1.0, 0.5, -1.0]), _XYZ), max_size=8)
_HYBRIDS = st.lists(st.tuples(st.integers(0, 9), st.integers(0, 2), st.floats(0, 9), _XYZ), max_size=3)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_BODIES, _MARKERS, _HYBRIDS, st.booleans(), st.integers(0, 3))
def test_random_canonical_frames_compiled_equals_python(bodies, markers, hybrids, ts2, decimals):
    text = format_frame(
        3, 123.456789, use_ts2=ts2, latency=0.002 if ts2 else None, calibrated_bodies=len(bodies),
        bodies=[(i, q, np.array(p) * 1e-3, rot_z(a) @ rot_x(b)) for i, q, p, a, b in bodies],
        markers=[(i, q, np.array(p) * 1e-3) for i, q, p in markers],
        hybrids=[(i, s, e, np.array(p) * 1e-3, rot_x(e)) for i, s, e, p in hybrids])
    if decimals:  # other numbers of decimals than format_frame's
        text = text.replace('.000 ', '.' + '0' * (3 + decimals) + ' ')
    unique = all(len({r[0] for r in group}) == len(group) for group in (bodies, markers, hybrids))
    got = check_compiled(text)
    assert (got is not None) == unique


def test_empty_means_no_frame_number_no_body_and_no_marker():
    """The node and mocap_to_bag skip exactly these datagrams."""
    text = format_frame(7, 1.0, bodies=[(0, 1.0, np.array([0.1, 0.2, 0.3]), np.eye(3))],
                        markers=[(1, 1.0, np.array([0.0, 0.0, 1.0]))])
    lines = text.strip().splitlines()
    assert parse_frame(b'garbage\r\n').empty
    assert parse_frame(b'').empty
    assert not parse_frame(text).empty
    assert not parse_frame(lines[0]).empty  # a frame number alone
    without_fr = '\r\n'.join(line for line in lines if not line.startswith('fr '))
    assert not parse_frame(without_fr).empty  # bodies and markers without a frame number
    markers_only = next(line for line in lines if line.startswith('3d '))
    assert not parse_frame(markers_only).empty
