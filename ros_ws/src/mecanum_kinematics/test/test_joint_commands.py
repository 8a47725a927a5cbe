"""The shared check of per-joint commands: what sim_node and driver_node accept and refuse."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from mecanum_kinematics.joint_commands import MAX_COMMAND_SPEED, checked_values, pick_joints

NAMES = ['fl', 'fr', 'rl', 'rr']
LIMIT = MAX_COMMAND_SPEED
within = st.floats(-LIMIT, LIMIT, allow_nan=False)
beyond = st.one_of(st.floats(min_value=LIMIT, exclude_min=True),
                   st.floats(max_value=-LIMIT, exclude_max=True))
non_finite = st.sampled_from([math.nan, math.inf, -math.inf])


def message(names, velocity):
    return SimpleNamespace(name=list(names), velocity=list(velocity))


@given(st.permutations(range(4)), st.lists(within, min_size=4, max_size=4))
def test_every_order_of_the_four_joints_within_the_limit_is_taken(order, values):
    picked = pick_joints(message([NAMES[i] for i in order], [values[i] for i in order]), 'velocity',
                         NAMES, LIMIT)
    assert isinstance(picked, np.ndarray) and picked.tolist() == values


@given(st.lists(within, min_size=4, max_size=4), st.integers(0, 3), st.one_of(beyond, non_finite))
def test_one_value_beyond_the_limit_or_not_finite_refuses_the_whole_command(values, wheel, bad):
    values[wheel] = bad
    assert isinstance(pick_joints(message(NAMES, values), 'velocity', NAMES, LIMIT), str)
    assert isinstance(checked_values(values, 'velocity', LIMIT), str)


@given(st.lists(within, min_size=5, max_size=5), st.integers(0, 3), st.integers(0, 4))
def test_a_joint_named_twice_is_refused_whatever_the_values(values, twice, position):
    names = list(NAMES)
    names.insert(position, NAMES[twice])
    assert 'twice' in pick_joints(message(names, values), 'velocity', NAMES, LIMIT)


def test_missing_joints_and_unequal_lengths_are_refused():
    assert 'missing' in pick_joints(message(NAMES[:3], [0.0] * 3), 'velocity', NAMES, LIMIT)
    assert 'names but' in pick_joints(message(NAMES, [0.0] * 3), 'velocity', NAMES, LIMIT)
