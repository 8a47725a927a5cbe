"""sim_node's real-time pacing core: the wall time is an argument, so no node, DDS or sleeping."""

from __future__ import annotations

import math

import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from mecanum_dynamics_sim.pacing import (
    MAX_CHUNKS_PER_TICK,
    MAX_TICK_S,
    MIN_TICK_S,
    TICK_BUDGET_S,
    Pacer,
    tick_period,
)

# The node's parameter ranges (mecanum_dynamics_sim.node.SIM_RANGES / PARAMETER_RANGES)
rates = st.floats(1.0, 1000.0)
factors = st.one_of(st.just(0.0), st.floats(1e-300, 1000.0))
running_factors = st.floats(1e-3, 1000.0)
jitters = st.lists(st.floats(0.5, 1.5), min_size=1, max_size=60)


def run_tick(pacer: Pacer, now: float, chunk_cost: float = 0.0) -> tuple[bool, int, float]:
    """One timer tick at ``now`` whose chunks each take ``chunk_cost`` wall s: (punctual, chunks,
    wall time the tick ended)."""
    punctual = pacer.start_tick(now)
    chunks = 0
    while pacer.chunk_due(now):
        chunks += 1
        now += chunk_cost
    return punctual, chunks, now


@given(rates, factors)
def test_the_timer_period_is_finite_bounded_and_a_valid_ros_timer(rate, factor):
    """real_time_factor 1e-300 asked for a 1e298 s timer (the int64 nanoseconds overflowed)."""
    period = tick_period(rate, factor)
    assert MIN_TICK_S <= period <= MAX_TICK_S
    assert int(period * 1e9) < 2**63
    assert Pacer(rate, factor, 0.0).timer_period == period


@given(rates, running_factors, jitters, st.floats(0.0, 1e3))
def test_real_time_factor_is_honoured_on_average(rate, factor, jitter, t0):
    """Punctual ticks (timer period, jittered) and free physics: the simulated time is the wall time
    times the factor, less what is owed (under one publish period)."""
    pacer = Pacer(rate, factor, t0)
    timer = pacer.timer_period
    # the chunk cap limits what one tick may simulate: here it is never reached
    assume(1.5 * timer * factor <= MAX_CHUNKS_PER_TICK * pacer.period)
    now, simulated = t0, 0.0
    for fraction in jitter:
        now += fraction * timer
        _, chunks, _ = run_tick(pacer, now)
        simulated += chunks * pacer.period
    owed = factor * (now - t0) - simulated
    tolerance = 1e-6 * pacer.period  # rounding of the wall times
    assert -tolerance <= owed < pacer.period + tolerance


@given(rates, factors, st.lists(st.floats(0.0, 1e4), min_size=1, max_size=30),
       st.one_of(st.just(0.0), st.floats(1e-6, 0.1)))
def test_no_tick_exceeds_the_chunk_cap_or_starts_a_chunk_after_its_budget(rate, factor, gaps, cost):
    pacer = Pacer(rate, factor, 0.0)
    now = 0.0
    for gap in gaps:
        start = now + gap
        _, chunks, end = run_tick(pacer, start, cost)
        assert 0 <= chunks <= MAX_CHUNKS_PER_TICK
        if chunks:  # the last chunk started inside the budget
            assert (end - cost) - start < TICK_BUDGET_S or cost == 0.0
        if cost > 0.0:
            assert chunks <= math.ceil(TICK_BUDGET_S / cost)
        now = end


@given(rates, st.lists(st.floats(0.0, 1e6), min_size=1, max_size=30))
def test_factor_zero_is_one_period_per_tick_on_the_fastest_timer(rate, gaps):
    """As fast as possible: one publish period per tick whatever the wall time did (a stall owes
    nothing), on a 0.1 ms timer."""
    pacer = Pacer(rate, 0.0, 0.0)
    assert pacer.timer_period == MIN_TICK_S
    now = 0.0
    for gap in gaps:
        now += gap
        _, chunks, _ = run_tick(pacer, now)
        assert chunks == 1


@given(rates, running_factors, st.floats(0.0, 1e9), st.integers(1, 20))
def test_a_stall_catches_up_a_bounded_amount_then_the_pace_resumes(rate, factor, stall, after):
    """A stalled process's next tick is reported late (the command timeout is not judged on it),
    catches up at most the chunk cap, and drops the rest: the following punctual ticks owe only
    their own wall time."""
    pacer = Pacer(rate, factor, 0.0)
    timer = pacer.timer_period
    punctual, chunks, now = run_tick(pacer, timer)
    assert punctual
    punctual, chunks, now = run_tick(pacer, now + stall)
    assert chunks <= MAX_CHUNKS_PER_TICK
    assert punctual == (stall <= max(3.0 * timer, 0.1))
    for _ in range(after):
        punctual, chunks, now = run_tick(pacer, now + timer)
        assert punctual
        # a timer period's worth (at most the chunk cap), plus one period owed from before
        assert chunks <= min(math.floor(timer * factor / pacer.period * (1 + 1e-9)) + 1, MAX_CHUNKS_PER_TICK)


@given(rates, running_factors, st.integers(1, 40))
def test_work_the_budget_cut_off_is_dropped_never_queued(rate, factor, slow_ticks):
    """Physics slower than real time (each chunk costs more than the budget): one chunk per tick,
    and the backlog never builds up, so once the physics is fast again the pace is normal."""
    pacer = Pacer(rate, factor, 0.0)
    start = end = 0.0
    for _ in range(slow_ticks):
        start = end + pacer.timer_period
        _, chunks, end = run_tick(pacer, start, TICK_BUDGET_S * 2)
        assert chunks <= 1
    final = end + pacer.timer_period
    _, chunks, _ = run_tick(pacer, final)
    # what the wall time since the last tick owes (the slow chunk's time too), plus less than one
    # period from before: nothing of the earlier ticks' backlog
    owed = (final - start) * factor / pacer.period
    assert chunks <= min(math.floor(owed * (1 + 1e-9)) + 1, MAX_CHUNKS_PER_TICK)


def test_retune_keeps_the_owed_time_and_refuses_what_no_timer_can_pace():
    pacer = Pacer(50.0, 1.0, 0.0)
    pacer.start_tick(0.03)  # 0.03 s owed, one 0.02 s period due
    pacer.retune(100.0, 1.0)  # 0.01 s periods now: three due
    assert sum(1 for _ in iter(lambda: pacer.chunk_due(0.03), False)) == 3
    for rate, factor in ((0.0, 1.0), (math.inf, 1.0), (math.nan, 1.0), (50.0, -1.0), (50.0, math.nan)):
        with pytest.raises(ValueError):
            pacer.retune(rate, factor)
    pacer.start_tick(10.0)  # 0.5 s owed at 1x (the catch-up cap), not simulated yet ...
    pacer.retune(100.0, 0.0)  # ... then as fast as possible: one period per tick, the debt forgotten
    pacer.start_tick(10.1)
    assert sum(1 for _ in iter(lambda: pacer.chunk_due(10.1), False)) == 1
