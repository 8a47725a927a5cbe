"""Test support for the recording readers, shared by the tests of mocap_bridge and of
wheelchair_propulsion (which depends on this package). Imports hypothesis, a test dependency:
nothing of the bridge imports this module at run time."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from mocap_bridge.recording import Recording


def marker_recording(n: int = 6) -> Recording:
    """``n`` frames at 60 Hz of two labelled markers (LHAND, RHAND) moving on straight lines."""
    t = np.arange(n) / 60.0
    return Recording(t, {}, {'LHAND': np.stack([t, t, t], 1), 'RHAND': np.stack([-t, t, 1 + t], 1)})


@st.composite
def damaged_bytes(draw: st.DrawFn, content: bytes) -> bytes:
    """``content`` truncated anywhere, with 1 to 8 bytes overwritten, or replaced by random bytes."""
    damaged = bytearray(content)
    how = draw(st.sampled_from(['truncate', 'flip', 'random']))
    if how == 'truncate':
        return bytes(damaged[:draw(st.integers(0, len(damaged)))])
    if how == 'flip' and damaged:
        for _ in range(draw(st.integers(1, 8))):
            damaged[draw(st.integers(0, len(damaged) - 1))] = draw(st.integers(0, 255))
        return bytes(damaged)
    return draw(st.binary(max_size=3000))
