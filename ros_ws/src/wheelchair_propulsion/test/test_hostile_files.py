"""mocap_analyze on files it cannot read: one line naming the file, exit 2; its own .npz reader on
damaged archives raises only MocapFileError (the other formats' readers are mocap_bridge's, tested
there)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mocap_bridge.recording import Recording
from mocap_bridge.sources import MocapFileError, write_c3d
from wheelchair_propulsion import analyze_cli
from wheelchair_propulsion.npz_recording import save_npz


def marker_recording(n: int = 6) -> Recording:
    t = np.arange(n) / 60.0
    return Recording(t, {}, {'LHAND': np.stack([t, t, t], 1), 'RHAND': np.stack([-t, t, 1 + t], 1)})


def hostile_inputs(tmp: Path) -> dict[str, list[str]]:
    c3d = tmp / 'ok.c3d'
    write_c3d(c3d, marker_recording())
    cases = {'missing': [str(tmp / 'nothing.c3d')], 'directory': [str(tmp), '--format', 'c3d']}
    for name, content in {'truncated.c3d': c3d.read_bytes()[:700], 'empty.csv': b'', 'bad.trc': b'x\ny\n',
                          'empty.dtrack': b'', 'random.dtrack': bytes(range(256)) * 8,
                          'random.npz': bytes(range(256)), 'not a zip.npz': b'PK\x03\x04junk'}.items():
        (tmp / name).write_bytes(content)
        cases[name] = [str(tmp / name)]
    return cases


def test_analyze_on_hostile_inputs_says_why_in_one_line(tmp_path, capsys):
    for case, argv in hostile_inputs(tmp_path).items():
        rc = analyze_cli.main([*argv, '--no-plots'])
        err = capsys.readouterr().err
        assert rc == 2 and err.startswith('mocap_analyze: '), (case, err)
        assert len(err.strip().splitlines()) == 1, (case, err)


@given(data=st.data())
@settings(max_examples=100)
def test_the_npz_reader_on_truncated_or_damaged_bytes_raises_only_its_own_error(tmp_path_factory, data):
    tmp = tmp_path_factory.mktemp('fuzz')
    save_npz(marker_recording(), tmp / 'a.npz')
    content = bytearray((tmp / 'a.npz').read_bytes())
    how = data.draw(st.sampled_from(['truncate', 'flip', 'random']))
    if how == 'truncate':
        content = content[:data.draw(st.integers(0, len(content)))]
    elif how == 'flip':
        for _ in range(data.draw(st.integers(1, 8))):
            at = data.draw(st.integers(0, len(content) - 1))
            content[at] = data.draw(st.integers(0, 255))
    else:
        content = bytearray(data.draw(st.binary(max_size=3000)))
    path = tmp / 'damaged.npz'
    path.write_bytes(bytes(content))
    try:
        rec = analyze_cli.load_recording(path)
    except MocapFileError as exc:
        assert str(path) in str(exc)
        return
    assert np.isfinite(rec.t).all()
