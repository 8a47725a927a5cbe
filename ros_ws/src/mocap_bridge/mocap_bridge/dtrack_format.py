"""DTrack2 ASCII text of a frame (tests, the sender, recorded files): what DTrack itself sends."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from mocap_bridge.dtrack_types import DTrackFrame


def _fmt(values: Iterable[float], digits: int) -> str:
    return ' '.join(f'{v:.{digits}f}' for v in values)


def _pose_blocks(position_m: np.ndarray | None, rotation: np.ndarray | None) -> str:
    if position_m is None or rotation is None or not np.isfinite(position_m).all():
        return '[0.000 0.000 0.000][' + _fmt([0.0] * 9, 6) + ']'
    cols = np.asarray(rotation, float).T.reshape(9)  # column-wise b0..b8
    return f'[{_fmt(np.asarray(position_m, float) * 1e3, 3)}][{_fmt(cols, 6)}]'


def format_frame(frame_number: int, timestamp: float | None = None, *,
                 bodies: Iterable[tuple[int, float, np.ndarray | None, np.ndarray | None]] = (),
                 markers: Iterable[tuple[int, float, np.ndarray]] = (),
                 hybrids: Iterable[tuple[int, int, float, np.ndarray | None, np.ndarray | None]] = (),
                 calibrated_bodies: int | None = None, latency: float | None = None,
                 use_ts2: bool = False) -> str:
    """DTrack2 text of one frame (positions in m in, mm out; rotations body-to-room, written column-wise).

    ``bodies``: (id, quality, position (3,) m, rotation (3, 3)); quality -1 (or a None pose) writes a
    not-tracked body with zeros, as DTrack does.
    """
    lines = [f'fr {int(frame_number)}']
    if timestamp is not None:
        if use_ts2:
            sec = int(timestamp)
            usec = round((timestamp - sec) * 1e6)
            if usec >= 1_000_000:
                sec, usec = sec + 1, usec - 1_000_000
            lat = '' if latency is None else f' {round(latency * 1e6)}'
            lines.append(f'ts2 {sec} {usec}{lat}')
        else:
            lines.append(f'ts {timestamp:.6f}')
    bodies = list(bodies)
    if calibrated_bodies is not None:
        lines.append(f'6dcal {int(calibrated_bodies)}')
    if bodies:
        recs = []
        for body_id, quality, position, rotation in bodies:
            tracked = quality >= 0 and position is not None
            recs.append(f'[{int(body_id)} {quality:.3f}]'
                        + _pose_blocks(position if tracked else None, rotation if tracked else None))
        lines.append(f'6d {len(recs)} ' + ' '.join(recs))
    hybrids = list(hybrids)
    if hybrids:
        recs = [f'[{int(i)} {int(st)} {err:.3f}]' + _pose_blocks(p if st > 0 else None, r if st > 0 else None)
                for i, st, err, p, r in hybrids]
        lines.append(f'6di {len(recs)} ' + ' '.join(recs))
    markers = list(markers)
    if markers:
        recs = [f'[{int(i)} {qu:.3f}][{_fmt(np.asarray(p, float) * 1e3, 3)}]' for i, qu, p in markers]
        lines.append(f'3d {len(recs)} ' + ' '.join(recs))
    return '\r\n'.join(lines) + '\r\n'


def format_parsed(frame: DTrackFrame) -> str:
    """The DTrack2 text of a parsed frame (round trip: parse_frame(format_parsed(f)) equals f)."""
    return format_frame(
        frame.frame_number or 0, frame.timestamp,
        bodies=[(b.id, b.quality, b.position, b.rotation) for b in frame.bodies],
        markers=[(m.id, m.quality, m.position) for m in frame.markers],
        hybrids=[(h.id, h.state, h.error, h.position, h.rotation) for h in frame.hybrid_bodies],
        calibrated_bodies=frame.calibrated_bodies, latency=frame.latency,
        use_ts2=frame.latency is not None)
