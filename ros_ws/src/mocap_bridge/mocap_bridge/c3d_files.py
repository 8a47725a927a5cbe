"""C3D marker files (the ``c3d`` library, imported only when a C3D file is read or written)."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np

from mocap_bridge.recording import MocapFileError, Recording, unit_scale


def _c3d_units(reader, count: int, where: str) -> np.ndarray:
    """Metres per unit of each of the ``count`` points: POINT:UNITS is one string, or an array of
    strings, one per point (Optotrak writes 'mm' per marker); absent: mm, as the C3D spec's default."""
    param = reader.get('POINT:UNITS')
    if param is None:
        return np.full(count, 1e-3)
    names = [str(u) for u in np.ravel(param.string_array)] if len(param.dimensions) == 2 \
        else [param.string_value]
    scales = np.array([unit_scale(u, where) for u in names])
    if len(set(scales.tolist())) <= 1:
        return np.full(count, scales[0] if len(scales) else 1e-3)
    if len(scales) < count:
        raise MocapFileError(f'{where}: POINT:UNITS gives {len(scales)} different units for {count} points')
    return scales[:count]


def _c3d_reader(handle):
    """A c3d.Reader that also takes float files whose header scale and POINT:SCALE differ in size
    but not in sign (ezc3d writes the header's -1.0 beside a POINT:SCALE of -0.01): for float data
    only the sign matters, the library's consistency check asserts equality."""
    import c3d

    class Reader(c3d.Reader):
        def _check_metadata(self) -> None:
            header_scale, scale = float(self._header.scale_factor), float(self.point_scale)
            if header_scale < 0 and scale < 0:
                self._header.scale_factor = self.point_scale
            super()._check_metadata()

    return Reader(handle)


def _c3d_labels(reader) -> list[str]:
    """One unique label per stored point (POINT:LABELS; ``marker<i>`` where missing or blank)."""
    param = reader.get('POINT:LABELS')
    given = [str(label).strip() for label in np.ravel(param.string_array)] if param is not None else []
    labels: list[str] = []
    for i in range(reader.point_used):
        label = (given[i] if i < len(given) else '') or f'marker{i + 1}'
        labels.append(label if label not in labels else f'{label}_{i + 1}')
    return labels


def read_c3d(path: str | Path) -> Recording:
    """Markers of a C3D file in metres (POINT:UNITS honoured; residual < 0 means missing).

    A file whose data ends early gives the frames up to there (meta ``log_errors`` says so)."""
    with Path(path).open('rb') as handle, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        reader = _c3d_reader(handle)
        caught.clear()  # the library's notes on the header ('No analog data found in file.')
        labels = _c3d_labels(reader)
        scale = _c3d_units(reader, len(labels), str(path))[:, None]
        rate = float(reader.point_rate)
        if not (math.isfinite(rate) and rate > 0):
            raise MocapFileError(f'{path}: POINT:RATE {rate} is not a frame rate')
        first = int(reader.first_frame)
        frames = []
        for _, points, _ in reader.read_frames(copy=True):
            xyz = points[:, :3].astype(float) * scale
            xyz[points[:, 3] < 0] = np.nan
            frames.append(xyz)
    errors = [' '.join(str(w.message).split()) for w in caught]
    data = np.stack(frames) if frames else np.zeros((0, len(labels), 3))
    n = len(data)
    markers = {label: data[:, j] for j, label in enumerate(labels)}
    return Recording(np.arange(n) / rate, {}, markers, np.arange(first, first + n),
                     {'source': 'c3d', 'path': str(path), 'rate': rate, 'log_errors': errors})


def write_c3d(path: str | Path, recording: Recording, rate: float | None = None) -> None:
    """Markers of a Recording as a C3D file (mm, float; missing samples get residual -1)."""
    import c3d

    rate = rate or recording.rate
    labels = list(recording.markers)
    writer = c3d.Writer(point_rate=float(rate), point_units='mm  ')
    writer.set_point_labels(labels)
    frames = []
    for i in range(len(recording)):
        points = np.zeros((len(labels), 5), np.float32)
        for j, label in enumerate(labels):
            p = recording.markers[label][i]
            if np.isfinite(p).all():
                points[j, :3] = p * 1e3
            else:
                points[j, 3] = -1.0
        frames.append((points, np.zeros((0, 0), np.float32)))
    writer.add_frames(frames)
    with Path(path).open('wb') as handle:
        writer.write(handle)
