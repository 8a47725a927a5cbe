"""Where motion-capture data comes from: DTrack2 over UDP, recorded DTrack streams, C3D, TRC, CSV.

One module per source (import from here; these names stay): :mod:`mocap_bridge.udp` (live DTrack2),
:mod:`mocap_bridge.dtrack_log` (recorded DTrack streams and their playback),
:mod:`mocap_bridge.c3d_files`, :mod:`mocap_bridge.trc_csv`. C3D, TRC and CSV carry markers only.
Here: :func:`read_recording`, the one entry point that reads any of them (by suffix or ``fmt``).
"""

from __future__ import annotations

import struct
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from mocap_bridge.c3d_files import read_c3d, write_c3d
from mocap_bridge.dtrack_log import (
    LOG_MAGIC,
    MAX_STAMP,
    DTrackLogWriter,
    LogReadResult,
    frames_to_recording,
    iter_log_playback,
    parse_dtrack_capture,
    parse_dtrack_log,
    read_dtrack_log,
    recording_from_dtrack_log,
    recording_to_datagrams,
    write_dtrack_log,
)
from mocap_bridge.dtrack_types import MAX_DATAGRAM
from mocap_bridge.recording import MocapFileError, Recording, unit_scale
from mocap_bridge.trc_csv import read_csv, read_trc, write_csv, write_trc
from mocap_bridge.udp import UdpSender, UdpSource

__all__ = ['LOG_MAGIC', 'MAX_DATAGRAM', 'MAX_STAMP', 'DTrackLogWriter', 'LogReadResult', 'MocapFileError',
           'UdpSender', 'UdpSource', 'check_input_file', 'detect_format', 'frames_to_recording',
           'iter_log_playback', 'parse_dtrack_capture', 'parse_dtrack_log', 'read_c3d', 'read_csv',
           'read_dtrack_log', 'read_recording', 'read_trc', 'recording_from_dtrack_log',
           'recording_to_datagrams', 'unit_scale', 'write_c3d', 'write_csv', 'write_dtrack_log', 'write_trc']


def detect_format(path: str | Path) -> str:
    suffix = Path(path).suffix.lower()
    if suffix in ('.c3d', '.trc', '.csv'):
        return suffix[1:]
    return 'dtrack'


_READER_ERRORS = (ValueError, IndexError, KeyError, struct.error, AssertionError, UnicodeError,
                  EOFError, OverflowError, TypeError)


def read_recording(path: str | Path, fmt: str = 'auto', names: Mapping[int, str] | None = None) -> Recording:
    """Any supported file as a Recording (``fmt``: auto, dtrack, c3d, trc, csv).

    MocapFileError (naming the file and what is wrong) for a path that is not a readable file, a
    file its reader cannot take, or frames without a finite time; never another exception."""
    fmt = detect_format(path) if fmt == 'auto' else fmt
    readers = {'dtrack': lambda p: recording_from_dtrack_log(p, names), 'c3d': read_c3d, 'trc': read_trc,
               'csv': read_csv}
    if fmt not in readers:
        raise MocapFileError(f'unknown format {fmt!r} (auto, dtrack, c3d, trc, csv)')
    check_input_file(path)
    try:
        rec = readers[fmt](path)
    except MocapFileError:
        raise
    except OSError as exc:
        raise MocapFileError(f'{path}: cannot read: {exc.strerror or exc}') from None
    except Exception as exc:
        # the c3d library on a corrupt file raises whatever its code meets (struct.error,
        # AssertionError, UnboundLocalError, ...): all "not a C3D file"; our own readers' bugs stay bugs
        if fmt != 'c3d' and not isinstance(exc, _READER_ERRORS):
            raise
        kind = 'struct.error: truncated or corrupt' if isinstance(exc, struct.error) else type(exc).__name__
        raise MocapFileError(f'{path}: not a valid {fmt} file ({kind}: {exc})') from None
    bad = np.flatnonzero(~np.isfinite(rec.t))
    if bad.size:
        raise MocapFileError(f'{path}: frame {int(bad[0])} has no finite time')
    return rec


def check_input_file(path: str | Path) -> None:
    """MocapFileError unless ``path`` is an existing regular file (a directory, a missing path)."""
    p = Path(path)
    if p.is_dir():
        raise MocapFileError(f'{path}: is a directory, not a file')
    if not p.is_file():
        raise MocapFileError(f'{path}: no such file')
