"""bag_record ends on Ctrl-C and SIGTERM through the shared stop path (mecanum_ros_common.start):
exit 0, no traceback, a bag that reads back whole, also when a second signal comes while it closes
(an impatient Ctrl-C, then the supervisor's SIGTERM): a KeyboardInterrupt raised inside the close
used to print a traceback and end the process with an error."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest
import yaml
from geometry_msgs.msg import Twist

from mecanum_ros_common.bagio import deserialize_all

pytestmark = pytest.mark.ros

TALKER = str(Path(__file__).with_name('talker.py'))
SIGNALS = {'SIGINT': [signal.SIGINT], 'SIGTERM': [signal.SIGTERM],
           'SIGINT then SIGTERM': [signal.SIGINT, signal.SIGTERM],
           'SIGINT twice': [signal.SIGINT, signal.SIGINT]}


@pytest.mark.parametrize('name', sorted(SIGNALS))
def test_bag_record_stops_on_signals_with_exit_0_and_a_whole_bag(tmp_path, processes, ros_probe, name):
    bag = tmp_path / 'bag'
    seen = ros_probe.collect(Twist, '/cmd_vel')
    recorder = processes.start('bag_record', 'cmd_vel', 'odom', 'diag', '-o', str(bag))
    processes.start(TALKER, '100000', '2')  # keeps talking while the recorder stops
    ros_probe.wait_for(lambda: len(seen) >= 20, 60, 'messages flowing to the recorder')
    for sig in SIGNALS[name]:
        if recorder.poll() is None:
            recorder.send_signal(sig)
        time.sleep(0.02)
    assert recorder.wait(60) == 0
    log = processes.started[0][1].read_text()
    assert 'Traceback' not in log and 'KeyboardInterrupt' not in log, log
    assert 'bag_record: wrote' in log
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    recorded = deserialize_all(bag)  # every message reads back
    assert sum(len(v) for v in recorded.values()) == info['message_count'] > 0
    speeds = [m.linear.x for _, m in recorded['/cmd_vel']]
    assert speeds == [float(k) for k in range(len(speeds))]  # none lost or half-written
