"""The targets and tolerances exist once (comparison/targets.py): every reader takes them there."""

from __future__ import annotations

from comparison import targets
from comparison.cli import build_parser
from comparison.report import parity


def _help(command: str) -> str:
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    return " ".join(sub.choices[command].format_help().split())


def test_the_texts_state_the_numbers():
    assert targets.bulk_text() == ("max force within 2 %, eliminated contacts within 0.5 "
                                   "points, final porosity within 0.005")
    assert targets.frozen_text() == ("per particle |ΔF| <= 1e-5 of the mean contact force at "
                                     "rest, 1e-4 moving; punch and die forces 1e-4 relative")


def test_help_texts_read_the_targets():
    assert targets.bulk_text() in _help("spread")
    assert targets.frozen_text() in _help("frozen")


def test_the_report_reads_the_bulk_targets():
    assert parity.PARITY["max_punch_force"][1] == 100.0 * targets.BULK["max_punch_force"][1]
    assert parity.PARITY["porosity_final"][1] == 100.0 * targets.BULK["porosity_final"][1]
    assert parity.PARITY["eliminated_contacts_percent"][1] == \
        targets.BULK["eliminated_contacts_percent"][1]


def test_hold_reads_its_tolerance():
    from comparison.diagnostics import hold

    assert not hasattr(hold, "RATE_FACTOR") and not hasattr(hold, "GROWN")
    assert f"within a factor {targets.HOLD['rate_factor']:g}" in _help("hold")
