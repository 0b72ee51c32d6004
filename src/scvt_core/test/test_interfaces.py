"""
Tests of scvt_core.interfaces and the hardware telemetry schedule.

The graph contract is consistent, and the hardware schedule publishes every pivot-switch
event.
"""
import math

import pytest

from scvt_core import interfaces as graph
from scvt_core.hardware import HardwareSample, TelemetrySchedule


def test_names_are_relative_or_standard_absolute_and_unique():
    names = [t.name for t in graph.TOPICS]
    assert len(names) == len(set(names))
    for t in graph.TOPICS:
        assert not t.name.startswith('/') or t.name in ('/tf', '/diagnostics', '/clock')
        assert t.own_name.startswith('~/') == bool(t.owner)


def test_recorded_topics_cover_the_energy_account_and_leave_out_the_clock():
    rec = graph.recorded_topics()
    for need in ('motor/state', 'scvt/state', 'joint_states', 'odom', 'mission/state',
                 'shift_controller/status', 'pivot_sequencer/state'):
        assert need in rec
    assert '/clock' not in rec


def test_rates_fit_the_loop():
    assert graph.SLOW_RATE < graph.REFERENCE_RATE < graph.CONTROL_RATE
    assert graph.topic('scvt/state').qos == graph.SENSOR
    assert graph.topic('odom').qos.reliability == 'reliable'


def test_odometry_covariance_is_symmetric_positive_on_the_diagonal():
    for cov in (graph.ODOM_POSE_COVARIANCE, graph.ODOM_TWIST_COVARIANCE):
        assert len(cov) == 36
        assert all(cov[i * 7] > 0 for i in range(6))
        assert all(cov[i * 6 + j] == cov[j * 6 + i] for i in range(6) for j in range(6))


def _sample(t, mode=0, on=False, direction=0, end_stop=False):
    nan = math.nan
    return HardwareSample(t, 0, 0, 700, 0, 0, 12, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
                          mode, on, direction, 0.5, end_stop, False, nan, nan, nan)


def test_schedule_decimates_and_never_loses_an_end_stop():
    sch = TelemetrySchedule(0.02)
    slow = pivot = 0
    end_stops = []
    for k in range(100):                         # 1 kHz samples, 0.1 s
        s = _sample(k * 0.001, mode=2, on=True, direction=1, end_stop=(k == 37))
        a, b, e = sch.observe(s)
        slow += a
        pivot += b
        if b:
            end_stops.append(e)
    assert slow == 5                             # 50 Hz of sample time
    assert end_stops.count(True) == 1            # the one-sample end stop went out
    assert pivot >= slow


@pytest.mark.parametrize('period', [0.0, -1.0, math.nan])
def test_schedule_refuses_a_bad_period(period):
    with pytest.raises(ValueError):
        TelemetrySchedule(period)
