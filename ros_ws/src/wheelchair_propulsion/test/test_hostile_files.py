"""mocap_analyze on files it cannot read: one line naming the file, exit 2; its own .npz reader on
damaged archives raises only MocapFileError (the other formats' readers are mocap_bridge's, tested
there)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mocap_bridge.sources import MocapFileError, write_c3d
from mocap_bridge.testing import damaged_bytes, marker_recording
from wheelchair_propulsion import analyze_cli
from wheelchair_propulsion.npz_recording import save_npz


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
    content = data.draw(damaged_bytes((tmp / 'a.npz').read_bytes()))
    path = tmp / 'damaged.npz'
    path.write_bytes(content)
    try:
        rec = analyze_cli.load_recording(path)
    except MocapFileError as exc:
        assert str(path) in str(exc)
        return
    assert np.isfinite(rec.t).all()
