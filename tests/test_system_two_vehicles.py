"""Two simulated vehicles in namespaces /robot1 and /robot2 of one DDS domain: no cross-talk.

Two sim_stack processes (``-r __ns:=/robot1`` and ``/robot2``), one bag_play of the golden
tests/fixtures/teleop_two_vehicles bag (/robot1/cmd_vel: forward 0.3 m/s for 4 s; /robot2/cmd_vel:
left strafe 0.3 m/s for 4 s; then stop), one bag_record of both namespaces. Stated tolerances:
robot1's ground truth ends 1.2 m ahead (within 0.1 m) with |y| < 0.03 m; robot2's 1.2 m to the left
with |x| < 0.03 m; neither turns (|yaw| < 0.03 rad); each vehicle's wheel_commands only ever show its
own pattern (robot1: four equal wheels, robot2: FL = RR = -FR = -RL); every publisher of a
vehicle's topic is a node of that vehicle's namespace; /clock has one publisher (robot1's sim_node:
robot2 runs with publish_clock:=false, as the README says for several vehicles).
"""

from __future__ import annotations

import numpy as np
import pytest
from syslib import first_motion_ns, play_and_record, session, stalled_seconds

from mecanum_bringup.pathplot import path_from_messages

ROBOTS = ('robot1', 'robot2')
TOPICS = [f'/{r}/{t}' for r in ROBOTS for t in ('cmd_vel', 'odom', 'ground_truth', 'wheel_commands')]
SIM_ARGS = ('-p', 'cmd_timeout:=2.0')  # see test_system_sim.SIM_ARGS


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    with session(tmp_path_factory.mktemp('two')) as (processes, probe, tmp):
        for robot in ROBOTS:
            clock = () if robot == ROBOTS[0] else ('-p', 'publish_clock:=false')
            processes.start('sim_stack', '--ros-args', '-r', f'__ns:=/{robot}', *SIM_ARGS, *clock)
        bag = play_and_record(
            processes, probe, tmp / 'bag', 'teleop_two_vehicles', TOPICS,
            ready_publishers=[f'/{r}/{t}' for r in ROBOTS
                              for t in ('odom', 'ground_truth', 'wheel_commands')],
            cmd_subscribers={f'/{r}/cmd_vel': 2 for r in ROBOTS})
        bag['_publishers'] = {t: [(p.node_namespace, p.node_name)
                                  for p in probe.node.get_publishers_info_by_topic(t)]
                              for t in [*TOPICS, '/clock'] if not t.endswith('cmd_vel')}
        return bag


@pytest.mark.ros
def test_each_vehicle_moves_only_as_its_own_commands_say(recorded):
    one = path_from_messages(recorded['/robot1/ground_truth'])
    two = path_from_messages(recorded['/robot2/ground_truth'])
    # plus 0.3 m/s for each second a stack stood still (its world catches up, see syslib)
    slack = {r: 0.3 * stalled_seconds(recorded[f'/{r}/wheel_commands'],
                                      first_motion_ns(recorded[f'/{r}/cmd_vel'])) for r in ROBOTS}
    assert one.final[0] == pytest.approx(1.2, abs=0.1 + slack['robot1'])
    assert abs(one.final[1]) < 0.03
    assert two.final[1] == pytest.approx(1.2, abs=0.1 + slack['robot2'])
    assert abs(two.final[0]) < 0.03
    assert max(np.max(np.abs(one.yaw)), np.max(np.abs(two.yaw))) < 0.03


@pytest.mark.ros
def test_wheel_commands_do_not_mix(recorded):
    for _, msg in recorded['/robot1/wheel_commands']:
        fl, fr, rl, rr = msg.velocity
        assert fl == pytest.approx(fr, abs=1e-9) and fl == pytest.approx(rl, abs=1e-9) and fl >= 0
    for _, msg in recorded['/robot2/wheel_commands']:
        fl, fr, rl, rr = msg.velocity
        assert fl == pytest.approx(rr, abs=1e-9) and fr == pytest.approx(-fl, abs=1e-9)
        assert rl == pytest.approx(-fl, abs=1e-9) and fr >= 0
    assert max(max(m.velocity) for _, m in recorded['/robot1/wheel_commands']) > 5.0
    assert max(max(m.velocity) for _, m in recorded['/robot2/wheel_commands']) > 5.0


@pytest.mark.ros
def test_every_publisher_of_a_vehicle_topic_lives_in_that_vehicle_namespace(recorded):
    assert recorded['_publishers'].pop('/clock') == [('/robot1', 'sim_node')]
    for topic, publishers in recorded['_publishers'].items():
        namespace = '/' + topic.split('/')[1]
        assert publishers, topic
        assert {ns for ns, _ in publishers} == {namespace}, f'{topic}: {publishers}'
