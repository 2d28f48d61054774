"""The report's view of the job table: finished jobs, units, factors, models.

Every porosity is in percent here (the records hold fractions), the tolerance
also in mm; one model is one law in one simulator.
"""

from __future__ import annotations

from collections.abc import Iterable

import pandas as pd

#: The report's folder inside a campaign directory.
REPORT_DIR = "report"
#: Metrics the report reads: column -> (name, unit).
METRICS = {
    "max_punch_force": ("max punch force", "N"),
    "eliminated_contacts_percent": ("eliminated contacts", "%"),
    "porosity_final": ("porosity at max compaction", "%"),
    "wall_time": ("computational cost", "s"),
}
#: The paper's porosities for setup 16 (§3.4), percent: initial, final.
PAPER_POROSITY = {"MP": (54.5, 44.7), "UD": (52.5, 42.0), "ND": (53.8, 43.5)}
#: The paper's factors: name -> (setups, x column, x label, log x). Table 2 varies one
#: factor at a time around setup 2 (10 % Rayleigh, 0.01 mm, 0.2 m/s).
FACTORS = {
    "timestep": ((1, 2, 3, 4, 5, 6), "rayleigh_percent", "timestep (% of the Rayleigh time)",
                 False),
    "tolerance": ((7, 2, 8, 9), "tolerance_mm", "STL conversion tolerance (mm)", True),
    "punch_speed": ((10, 11, 12, 13, 14, 15, 16, 2, 17), "punch_speed", "punch speed (m/s)",
                    True),
}
#: Display order of laws and simulators.
LAWS = ("none", "sjkr", "sjkr2", "sjkr2_paper", "linear")
SIMULATORS = ("liggghts", "yade")
SIMULATOR_NAMES = {"liggghts": "LIGGGHTS", "yade": "YADE"}


def model_name(law: str, simulator: str) -> str:
    """``sjkr2/liggghts``."""
    return f"{law}/{simulator}"


def law_order(laws: Iterable[str]) -> list[str]:
    """The laws present, in :data:`LAWS` order (unknown names last, sorted)."""
    present = set(laws)
    return [x for x in LAWS if x in present] + sorted(present - set(LAWS))


def ok_jobs(df: pd.DataFrame) -> pd.DataFrame:
    """Finished jobs with every porosity as a percentage and the tolerance in mm."""
    ok = df[df["status"] == "ok"].copy()
    porosities = [c for c in ok.columns if c.startswith("porosity_")]
    for col in ["max_punch_force", "eliminated_contacts_percent", *porosities, "wall_time",
                "rayleigh_percent", "tolerance", "punch_speed", "compact_height",
                "compact_radius", "solid_volume", "cross_section_area", "timestep",
                "n_particles", "n_facets"]:
        if col in ok:
            ok[col] = pd.to_numeric(ok[col], errors="coerce")
    for col in porosities:
        ok[col] = 100.0 * ok[col]
    if {"compact_height", "solid_volume", "cross_section_area"} <= set(ok.columns):
        ok["porosity_compact_in_die"] = 100.0 * (1.0 - ok["solid_volume"] / (
            ok["cross_section_area"] * ok["compact_height"]))
    ok["tolerance_mm"] = 1000.0 * ok["tolerance"]
    ok["model"] = [model_name(a, b) for a, b in zip(ok["law"], ok["simulator"], strict=True)]
    if "creation" in ok:
        ok["creation"] = ok["creation"].fillna("per-simulator")
    return ok


def single_simulator_levels(ok: pd.DataFrame, factor: str) -> dict[str, list[str]]:
    """Per PSD, the setups of ``factor`` that finished in one simulator only, as
    ``"setup 13 (liggghts)"`` — what every figure and table marks."""
    setups = FACTORS[factor][0]
    out: dict[str, list[str]] = {}
    data = ok[ok["setup"].isin(setups)]
    for psd, g in data.groupby("psd"):
        sims = g.groupby("setup")["simulator"].agg(lambda s: sorted(set(s)))
        out[psd] = [f"setup {k} ({v[0]})" for k, v in sims.items() if len(v) == 1]
    return out
