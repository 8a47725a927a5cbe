"""Text marker tables: TRC (OpenSim's tab-separated marker format) and CSV (``time`` then
``<marker>_x, <marker>_y, <marker>_z`` columns, metres, empty or NaN where missing)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from mocap_bridge.recording import UNIT_SCALE, MocapFileError, Recording, unit_scale

# ----------------------------------------------------------------------------------------------
# TRC (OpenSim)

def read_trc(path: str | Path) -> Recording:
    """An OpenSim .trc marker file (tab separated; units from the header; empty cells = missing)."""
    lines = Path(path).read_text(errors='replace').splitlines()
    if len(lines) < 5:
        raise MocapFileError(f'{path}: not a TRC file (fewer than 5 lines)')
    keys = lines[1].split('\t')
    values = lines[2].split('\t')
    header = dict(zip([k.strip() for k in keys], [v.strip() for v in values], strict=False))
    scale = unit_scale(header.get('Units', 'mm'), str(path))
    names_row = lines[3].split('\t')
    labels = [name.strip() for name in names_row[2::3] if name.strip()]
    if not labels:
        raise MocapFileError(f'{path}: not a TRC file (no marker names in line 4)')
    try:
        rate = float(header.get('DataRate', 'nan'))
    except ValueError:
        raise MocapFileError(f'{path}: DataRate {header["DataRate"]!r} is not a number') from None
    rows = []
    for line in lines[5:]:
        if not line.strip():
            continue
        cells = line.split('\t')
        row = np.full(2 + 3 * len(labels), np.nan)
        for j, cell in enumerate(cells[:len(row)]):
            try:
                row[j] = float(cell) if cell.strip() else np.nan
            except ValueError:
                row[j] = np.nan
        rows.append(row)
    data = np.array(rows).reshape(-1, 2 + 3 * len(labels))
    markers = {label: data[:, 2 + 3 * j:5 + 3 * j] * scale for j, label in enumerate(labels)}
    frames = np.nan_to_num(data[:, 0], nan=-1).astype(np.int64)
    return Recording(data[:, 1], {}, markers, frames, {'source': 'trc', 'path': str(path), 'rate': rate})


def write_trc(path: str | Path, recording: Recording, units: str = 'mm') -> None:
    scale = 1.0 / UNIT_SCALE[units]
    digits = max(3, 9 + round(math.log10(UNIT_SCALE[units])))  # 1 nm in any unit
    labels = list(recording.markers)
    n = len(recording)
    rate = recording.rate
    out = [f'PathFileType\t4\t(X/Y/Z)\t{Path(path).name}',
           'DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames',
           f'{rate:.6f}\t{rate:.6f}\t{n}\t{len(labels)}\t{units}\t{rate:.6f}\t1\t{n}',
           'Frame#\tTime\t' + '\t'.join(f'{label}\t\t' for label in labels).rstrip('\t'),
           '\t\t' + '\t'.join(f'X{j + 1}\tY{j + 1}\tZ{j + 1}' for j in range(len(labels)))]
    for i in range(n):
        cells = [str(int(recording.frame_numbers[i])), f'{recording.t[i]:.6f}']
        for label in labels:
            p = recording.markers[label][i]
            cells += [f'{v * scale:.{digits}f}' if np.isfinite(v) else '' for v in p]
        out.append('\t'.join(cells))
    Path(path).write_text('\n'.join(out[:5]) + '\n\n' + '\n'.join(out[5:]) + '\n')


# ----------------------------------------------------------------------------------------------
# CSV

def read_csv(path: str | Path) -> Recording:
    """``time,<m>_x,<m>_y,<m>_z,...`` (metres; optional ``frame`` column; empty/NaN = missing)."""
    lines = [line for line in Path(path).read_text(errors='replace').splitlines() if line.strip()]
    if not lines:
        raise MocapFileError(f'{path}: empty CSV file (a "time" column header is required)')
    header = [h.strip() for h in lines[0].split(',')]
    if 'time' not in header:
        raise MocapFileError(f'{path}: a "time" column is required')
    data = np.full((len(lines) - 1, len(header)), np.nan)
    for i, line in enumerate(lines[1:]):
        for j, cell in enumerate(line.split(',')[:len(header)]):
            try:
                data[i, j] = float(cell) if cell.strip() else np.nan
            except ValueError:
                data[i, j] = np.nan
    col = {h: j for j, h in enumerate(header)}
    labels = [h[:-2] for h in header if h.endswith('_x') and f'{h[:-2]}_y' in col and f'{h[:-2]}_z' in col]
    markers = {label: data[:, [col[f'{label}_x'], col[f'{label}_y'], col[f'{label}_z']]] for label in labels}
    frames = data[:, col['frame']] if 'frame' in col else None
    if frames is not None and not np.isfinite(frames).all():
        raise MocapFileError(f'{path}: line {2 + int(np.flatnonzero(~np.isfinite(frames))[0])}: '
                             'no frame number')
    return Recording(data[:, col['time']], {}, markers, frames, {'source': 'csv', 'path': str(path)})


def write_csv(path: str | Path, recording: Recording) -> None:
    labels = list(recording.markers)
    out = ['frame,time,' + ','.join(f'{m}_x,{m}_y,{m}_z' for m in labels)]
    for i in range(len(recording)):
        cells = [str(int(recording.frame_numbers[i])), repr(float(recording.t[i]))]
        for label in labels:
            cells += ['' if not np.isfinite(v) else repr(float(v)) for v in recording.markers[label][i]]
        out.append(','.join(cells))
    Path(path).write_text('\n'.join(out) + '\n')
