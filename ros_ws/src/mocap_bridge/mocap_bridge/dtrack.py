"""A.R.T. DTrack2 ASCII output: a fast parser that never raises, and a formatter (the public face).

One UDP datagram per frame, one line per record type, values in ``[...]`` blocks. What this module
relies on, checked against A.R.T.'s public DTrackSDK (``DTrackParser.cpp``, ``DTrackDataTypes.hpp``):

- ``fr <n>`` frame counter; ``ts <t>`` timestamp (s since midnight, DTrack's clock);
  ``6dcal <n>`` number of calibrated bodies;
- ``6d <n> [id qu][sx sy sz][b0 .. b8]`` x n: id from 0, quality 0..1 or -1 (not tracked), location
  in mm, rotation matrix b0..b8 stored COLUMN-wise (``DTrack_Body_Type_d::rot``, "rotation matrix
  (column-wise)"); it is the body-to-room rotation, ``p_room = R p_body + loc``. Older DTrack versions
  send six values in the location block (``sx sy sz eta theta phi``): the parser takes the first three;
- ``3d <n> [id qu][x y z]`` x n: single markers, ids from 1, mm;
- ``6di <n> [id st err][sx sy sz][b0 .. b8]`` x n: hybrid (optical-inertial) bodies; ``st`` 0 means not
  tracked, 1 inertial only, 2 optical and inertial (DTrackSDK ``DTrack_Inertial_Type_d::st``);
- ``ts2 <sec> <usec> [<latency_usec>]`` (newer DTrack): timestamp as seconds and microseconds; the
  third value (latency) is taken as documented in docs/design.md#dtrack2-output but could NOT be
  confirmed in the SDK sources searched, so it is optional here;
- unknown line types are skipped (DTrackParser::parseLine returns true for them), extra values inside
  a block are ignored (``string_get_block``: "ignore additional data inside the block").

Where it lives, one concern per module (import from here; these names stay): the frame types and
the input limits in :mod:`mocap_bridge.dtrack_types`, the parser in :mod:`mocap_bridge.dtrack_parse`
(its canonical fast path in :mod:`mocap_bridge.dtrack_canonical`, the compiled scanner in
:mod:`mocap_bridge._scan`), the formatter in :mod:`mocap_bridge.dtrack_format`.
"""

from mocap_bridge.dtrack_format import format_frame, format_parsed
from mocap_bridge.dtrack_parse import (
    USE_COMPILED,
    parse_frame,
    parse_frame_python,
    parse_frame_reference,
    parse_frames,
    warm_up,
)
from mocap_bridge.dtrack_types import (
    MAX_ABS_MM,
    MAX_ID,
    MAX_RECORDS,
    ORTHO_TOL,
    UINT32_MAX,
    DTrackBody,
    DTrackFrame,
    DTrackHybridBody,
    DTrackMarker,
)

__all__ = ['MAX_ABS_MM', 'MAX_ID', 'MAX_RECORDS', 'ORTHO_TOL', 'UINT32_MAX', 'USE_COMPILED', 'DTrackBody',
           'DTrackFrame', 'DTrackHybridBody', 'DTrackMarker', 'format_frame', 'format_parsed', 'parse_frame',
           'parse_frame_python', 'parse_frame_reference', 'parse_frames', 'warm_up']
