"""A tiny die-compaction study for real simulator runs in tests.

24 spheres of 2.1 mm in an 8 mm die, 10 mm initial gap compacted to 4 mm, a
0.01 s settle and a 0.01 s rest: about 18 000 steps at 2 µs, seconds per run.
"""

from __future__ import annotations

from pathlib import Path

from conftest import TEMPLATE, fixed_settling

REPLACEMENTS = [
    ("name: demo", "name: tiny"),
    ("die_diameter: 0.022", "die_diameter: 0.008"),
    ("die_height: 0.030", "die_height: 0.012"),
    ("punch_diameter: 0.022", "punch_diameter: 0.008"),
    ("initial_gap: 0.025", "initial_gap: 0.010"),
    ("  diameter: 0.020 ", "  diameter: 0.0075 "),
    ("  top: 0.025", "  top: 0.010"),
    ("settling_time: 0.1 ", "settling_time: 0.01 "),
    ("compaction_gap: 0.008", "compaction_gap: 0.004"),
    ("retraction_gap: 0.016", "retraction_gap: 0.006"),
    ("rest_time: 0.05", "rest_time: 0.01"),
    ("contact_times: [0.01, 0.05]", "contact_times: [0.002, 0.01]"),
    ("save_interval: 0.001", "save_interval: 0.0005"),
    ("count: 556", "count: 24"),
    ("tolerance: 1.0e-5, punch_speed: 0.1}", "tolerance: 1.0e-4, punch_speed: 0.25}"),
    ("tolerance: 1.0e-5, punch_speed: 0.5}", "tolerance: 1.0e-4, punch_speed: 0.5}"),
]


def tiny_study(directory: Path, extra: list[tuple[str, str]] | None = None) -> Path:
    """Write the tiny study (with optional extra text replacements) and return its path."""
    text = fixed_settling(TEMPLATE.read_text())
    for old, new in REPLACEMENTS + (extra or []):
        assert old in text, old
        text = text.replace(old, new, 1)
    path = Path(directory) / "tiny.yaml"
    path.write_text(text)
    return path
