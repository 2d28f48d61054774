"""``reproduce.compare``: which differences between two results count as a mismatch."""

from __future__ import annotations

import pandas as pd
import pytest

from comparison.diagnostics.reproduce import COMPARED, Verdict, compare

STORED = {"status": "ok", "max_punch_force": 4000.0, "eliminated_contacts_percent": -3.2,
          "contacts_t1": 1200, "contacts_t2": 1240, "porosity_initial": 0.58,
          "porosity_final": 0.215, "particles_lost": 0, "kinetic_energy_final": 1e-9,
          "n_steps": 100000, "wall_time": 30.0, "host": "a"}


def ts(forces, times=None):
    times = times if times is not None else [i * 1e-3 for i in range(len(forces))]
    return pd.DataFrame({"time": times, "punch_force": forces})


def test_identical_results_agree_bitwise():
    assert compare(STORED, dict(STORED), ts([0.0, 1.0, 2.0]), ts([0.0, 1.0, 2.0]),
                   bitwise=True) == []


def test_labels_outside_the_compared_keys_are_ignored():
    again = {**STORED, "wall_time": 99.0, "host": "b", "started": "later"}
    assert compare(STORED, again, None, None, bitwise=True) == []


@pytest.mark.parametrize("key", COMPARED)
def test_any_compared_key_differing_in_the_last_bit_is_a_bitwise_mismatch(key):
    value = STORED[key]
    changed = value + 1 if isinstance(value, int) else value * (1 + 2 ** -52)
    assert changed != value
    out = compare(STORED, {**STORED, key: changed}, None, None, bitwise=True)
    assert len(out) == 1 and out[0].startswith(f"{key}: ")


def test_tolerance_mode_accepts_rtol_and_rejects_beyond():
    close = {**STORED, "max_punch_force": 4000.0 * (1 + 5e-7)}
    far = {**STORED, "max_punch_force": 4000.0 * (1 + 5e-6)}
    assert compare(STORED, close, None, None, bitwise=False, rtol=1e-6) == []
    out = compare(STORED, far, None, None, bitwise=False, rtol=1e-6)
    assert out == [f"max_punch_force: 4000.0 → {far['max_punch_force']!r} (rtol 1e-06)"]
    # percentages and porosities near zero use the absolute tolerance
    small = {**STORED, "kinetic_energy_final": 2e-9}
    assert compare(STORED, small, None, None, bitwise=False, atol=1e-6) == []
    assert compare(STORED, small, None, None, bitwise=False, atol=1e-10) != []


def test_a_value_missing_on_one_side_is_a_mismatch():
    again = {**STORED, "contacts_t2": None}
    for bitwise in (True, False):
        out = compare(STORED, again, None, None, bitwise=bitwise)
        assert len(out) == 1 and out[0].startswith("contacts_t2: 1240 → None")
    both = {k: v for k, v in STORED.items() if k != "contacts_t2"}
    assert compare(both, dict(both), None, None, bitwise=True) == []


def test_a_status_change_is_reported_alone_with_the_reason():
    again = {**STORED, "status": "failed", "failure_reason": "timeout after 10 s",
             "max_punch_force": None}
    assert compare(STORED, again, None, None, bitwise=True) == [
        "status ok → failed (timeout after 10 s)"]


def test_timeseries_bitwise_reports_rows_and_first_time():
    out = compare(STORED, dict(STORED), ts([0.0, 1.0, 2.0, 3.0]), ts([0.0, 1.0, 2.5, 3.5]),
                  bitwise=True)
    assert out == ["timeseries differs in 2 rows (first at t = 0.002)"]
    out = compare(STORED, dict(STORED), ts([0.0, 1.0]), ts([0.0, 1.0, 2.0]), bitwise=True)
    assert out == ["timeseries rows 2 → 3"]


def test_timeseries_tolerance_is_relative_to_the_peak():
    a, b = ts([0.0, 100.0, 50.0]), ts([0.0, 100.0, 50.00005])
    assert compare(STORED, dict(STORED), a, b, bitwise=False, rtol=1e-6) == []
    c = ts([0.0, 100.0, 50.01])
    out = compare(STORED, dict(STORED), a, c, bitwise=False, rtol=1e-6)
    assert len(out) == 1 and out[0].startswith("punch force history differs by 0.01 N")


def test_a_missing_timeseries_is_not_compared():
    assert compare(STORED, dict(STORED), ts([1.0]), None, bitwise=True) == []


def test_verdict_render():
    v = Verdict("abc", "bitwise", False, ["n_steps: 1 → 2"])
    assert v.render() == "abc: MISMATCH (bitwise comparison)\n  n_steps: 1 → 2"
    assert Verdict("abc", "tolerance", True).render() == "abc: reproduced (tolerance comparison)"


def test_sample_finished_takes_ok_jobs_only_and_survives_garbage(tmp_path):
    from comparison.diagnostics.reproduce import sample_finished

    for name, text in [("a", '{"status": "ok"}'), ("b", '{"status": "failed"}'),
                       ("c", "{not json"), ("d", None), ("e", '{"status": "ok"}')]:
        (tmp_path / name).mkdir()
        if text is not None:
            (tmp_path / name / "results.json").write_text(text)
    assert sorted(d.name for d in sample_finished(tmp_path, 5)) == ["a", "e"]
    assert len(sample_finished(tmp_path, 1)) == 1
