"""Measurements of a die-compaction run, one schema for both simulators.

The raw output a backend leaves and :func:`measure` (:mod:`~comparison.measure.results.raw`);
the metrics of a snapshot (:mod:`~comparison.measure.results.spheres`); how settling ended
(:mod:`~comparison.measure.results.settling`); results.json's keys and the record of a
failed job (:mod:`~comparison.measure.results.record`). The names below are the package's
face, with the file and format names a caller of :func:`measure` needs.
"""

from comparison.formats import SNAPSHOT_COLUMNS, SNAPSHOTS, TIMESERIES_COLUMNS
from comparison.layout import RAW_DIR, RAW_TIMESERIES, RESULTS_FILE, TIMESERIES_FILE
from comparison.measure.results.raw import measure, particle_table, read_snapshot, snapshot_path
from comparison.measure.results.record import (
    RESULT_KEYS,
    failed_results,
    results_or_failure,
    stability_of,
)
from comparison.measure.results.settling import read_settling, settled_setup, settling_results
from comparison.measure.results.spheres import (
    bed_top,
    cap_volume,
    compact_envelope,
    contact_pairs,
    count_contacts,
    die_wall_caps,
    eliminated_percent,
    largest_cluster,
    lens_volume,
    nominal_porosity,
    particles_lost,
    porosity,
    solid_volume,
    sphere_volume,
)

__all__ = [
    "RAW_DIR", "RAW_TIMESERIES", "RESULTS_FILE", "RESULT_KEYS", "SNAPSHOTS", "SNAPSHOT_COLUMNS",
    "TIMESERIES_COLUMNS", "TIMESERIES_FILE", "bed_top", "cap_volume", "compact_envelope",
    "contact_pairs", "count_contacts", "die_wall_caps", "eliminated_percent", "failed_results",
    "largest_cluster", "lens_volume", "measure", "nominal_porosity", "particle_table",
    "particles_lost", "porosity",
    "read_settling", "read_snapshot", "results_or_failure", "settled_setup", "settling_results",
    "snapshot_path", "solid_volume", "sphere_volume", "stability_of",
]
