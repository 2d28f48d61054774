"""The punch schedule against Table 2's totals."""

from __future__ import annotations

import pytest

from comparison.inputs.schedule import punch_schedule, steps

GAPS = dict(initial_gap=0.025, compaction_gap=0.008, retraction_gap=0.016, rest_time=0.05)


@pytest.mark.parametrize(
    ("speed", "total"),
    [(0.2, 0.175), (0.0001, 250.05), (0.0005, 50.05), (0.001, 25.05), (0.005, 5.05),
     (0.01, 2.55), (0.05, 0.55), (0.1, 0.3), (0.5, 0.1)],
)
def test_table_2_totals(speed, total):
    s = punch_schedule(settling_time=0.1, punch_speed=speed, **GAPS)
    assert s.process_time == pytest.approx(total, rel=1e-12)


def test_stage_times_and_velocities():
    s = punch_schedule(settling_time=0.1, punch_speed=0.2, **GAPS)
    names = [st.name for st in s.stages]
    assert names == ["settling", "compaction", "retraction", "rest"]
    assert s.stage("compaction").start == pytest.approx(0.1)
    assert s.stage("compaction").duration == pytest.approx(0.017 / 0.2)
    assert s.stage("retraction").duration == pytest.approx(0.008 / 0.2)
    assert s.matrix_removal == pytest.approx(0.1 + 0.125)
    assert s.end == pytest.approx(0.275)
    assert s.stage("compaction").punch_velocity == -0.2
    assert s.stage("retraction").punch_velocity == 0.2
    for a, b in zip(s.stages, s.stages[1:], strict=False):
        assert a.end == b.start


def test_impossible_travel():
    with pytest.raises(ValueError):
        punch_schedule(settling_time=0.1, punch_speed=0.2, initial_gap=0.005,
                       compaction_gap=0.008, retraction_gap=0.016, rest_time=0.05)


def test_steps():
    assert steps(0.175, 2e-6) == 87500
    assert steps(0.175, 3.125e-6) == 56000
