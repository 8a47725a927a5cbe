"""The analysis runs without ROS: reading a recording with --names must not import rclpy."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from mocap_bridge.recording import Recording
from mocap_bridge.trc_csv import write_csv

PROBE = '''
import sys
from pathlib import Path
from wheelchair_propulsion.analyze_cli import load_recording
rec = load_recording(Path(sys.argv[1]), names='chair,,hand')
assert len(rec) == 3, len(rec)
print('rclpy' in sys.modules)
'''


def test_reading_a_recording_with_names_imports_no_rclpy(tmp_path):
    path = tmp_path / 'run.csv'
    write_csv(path, Recording(np.arange(3) / 100, {}, {'m1': np.zeros((3, 3))}, np.arange(3), {}))
    done = subprocess.run([sys.executable, '-c', PROBE, str(path)], capture_output=True, text=True,
                          timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == 'False'
