"""A Recording as a NumPy .npz archive (lossless, numpy only).

Keys: ``t`` (N,), ``frame_numbers`` (N,), per body ``body/<name>/position`` (N, 3),
``body/<name>/rotation`` (N, 3, 3), ``body/<name>/tracked`` (N,), ``body/<name>/quality`` (N,),
``body/<name>/id`` (scalar, -1 when unknown), per marker ``marker/<name>`` (N, 3).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mocap_bridge.recording import BodyTrack, Recording


def save_npz(rec: Recording, path: str | Path) -> Path:
    arrays: dict[str, np.ndarray] = {'t': rec.t, 'frame_numbers': rec.frame_numbers}
    for name, b in rec.bodies.items():
        arrays[f'body/{name}/position'] = b.position
        arrays[f'body/{name}/rotation'] = b.rotation
        arrays[f'body/{name}/tracked'] = b.tracked
        arrays[f'body/{name}/quality'] = b.quality
        arrays[f'body/{name}/id'] = np.array(-1 if b.id is None else b.id)
    for name, m in rec.markers.items():
        arrays[f'marker/{name}'] = m
    path = Path(path)
    with path.open('wb') as f:  # np.savez would append .npz to a name without it
        np.savez_compressed(f, **arrays)
    return path


def load_npz(path: str | Path) -> Recording:
    """Read an archive written by :func:`save_npz` (ValueError if it is not one)."""
    with np.load(path, allow_pickle=False) as z:
        if 't' not in z.files:
            raise ValueError(f'{path}: not a recording archive (no "t")')
        bodies, markers = {}, {}
        for key in z.files:
            parts = key.split('/')
            if len(parts) == 3 and parts[0] == 'body' and parts[2] == 'position':
                name = parts[1]
                ident = int(z[f'body/{name}/id']) if f'body/{name}/id' in z.files else -1
                bodies[name] = BodyTrack(z[key], z[f'body/{name}/rotation'], z[f'body/{name}/tracked'],
                                         z[f'body/{name}/quality'], None if ident < 0 else ident)
            elif len(parts) == 2 and parts[0] == 'marker':
                markers[parts[1]] = z[key]
        frames = z['frame_numbers'] if 'frame_numbers' in z.files else None
        return Recording(z['t'], bodies, markers, frames, {'source': str(path)})
