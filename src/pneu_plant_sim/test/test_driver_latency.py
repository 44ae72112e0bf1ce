"""Tests of pneu_plant_sim.driver.latency (percentiles, answered ticks, report periods)."""

import math

import pytest

from pneu_plant_sim.driver.latency import LatencyStats

MS = 1_000_000


def test_latency_report_counts_and_percentiles():
    """p50/p99/max in ms; a tick is answered by a command for the last published state."""
    st = LatencyStats(start_ns=0)
    for k in range(1, 101):
        st.published(k * MS)
        st.tick()
        if k % 10:
            st.command(k * MS, k * MS + k * 1000)   # latency k us
    assert not st.due(99 * MS, 100 * MS) and st.due(100 * MS, 100 * MS)
    r = st.report(100 * MS)
    assert (r.commands, r.ticks, r.unanswered) == (90, 100, 10)
    assert r.max_ms == pytest.approx(0.099) and r.span_s == pytest.approx(0.1)
    assert 'not answered before the next tick' in r.text()


def test_latency_report_starts_a_new_period_and_handles_no_commands():
    """After a report the counts restart; no commands give NaN percentiles."""
    st = LatencyStats(start_ns=0)
    st.command(0, MS)
    st.report(MS)
    st.tick()
    r = st.report(3 * MS)
    assert r.commands == 0 and math.isnan(r.p50_ms) and r.ticks == 1 and r.unanswered == 1
    assert r.span_s == pytest.approx(0.002)
