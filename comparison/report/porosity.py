"""Porosity, every definition a reader could mean, next to the paper's numbers.

Each definition of :mod:`comparison.measure.results` (and the compact's height in the
die's cross-section) in percent, with the arithmetic that says which of them
the paper's 54.5 → 44.7 % (MP) can be.
"""

from __future__ import annotations

import math
from typing import Any

import pandas as pd

from comparison.report.data import PAPER_POROSITY
from comparison.report.html import escape
from comparison.report.html import table as html_table

#: Every porosity a reader could mean: column -> (state, volume, solid, paper's number
#: it is compared with: "initial" before compaction, "final" after).
POROSITIES = {
    "porosity_factory": ("initial packing", "the factory region", "sphere volumes",
                         "initial"),
    "porosity_initial": ("poured bed", "die area × bed top", "union", "initial"),
    "porosity_nominal_initial": ("poured bed", "die area × bed top", "sphere volumes",
                                 "initial"),
    "porosity_final": ("at the 8 mm gap", "die area × punch gap", "union", "final"),
    "porosity_nominal_final": ("at the 8 mm gap", "die area × punch gap", "sphere volumes",
                               "final"),
    "porosity_nominal_retraction": ("after retraction (punch at 16 mm)",
                                    "die area × retraction gap", "sphere volumes", "final"),
    "porosity_compact": ("ejected compact at rest", "its envelope", "union", "final"),
    "porosity_nominal_compact": ("ejected compact at rest", "its envelope", "sphere volumes",
                                 "final"),
    "porosity_compact_in_die": ("ejected compact at rest", "die area × its height",
                                "sphere volumes", "final"),
}
#: How close (points) a definition must come to the paper's number to fit it.
POROSITY_FIT_POINTS = 2.0


def porosity_table(ok: pd.DataFrame) -> pd.DataFrame:
    """Per PSD and porosity definition: the mean over the finished jobs (percent) per model
    and over all models, the paper's number for that state and the difference."""
    rows = []
    for psd, g in ok.groupby("psd"):
        paper = PAPER_POROSITY.get(psd)
        for col, (state, volume, solid, which) in POROSITIES.items():
            if col not in g or g[col].isna().all():
                continue
            ref = None if paper is None else paper[0 if which == "initial" else 1]
            row: dict[str, Any] = {"psd": psd, "definition": col, "state": state,
                                   "volume": volume, "solid": solid}
            for model, m in g.groupby("model"):
                row[model] = float(m[col].mean())
            row["all models"] = float(g[col].mean())
            row["paper"] = math.nan if ref is None else ref
            row["ours − paper"] = row["all models"] - row["paper"]
            rows.append(row)
    return pd.DataFrame(rows)


def porosity_arithmetic(ok: pd.DataFrame, table: pd.DataFrame) -> list[str]:
    """Per PSD: what the paper's porosities can be, worked out from the particles."""
    out = []
    for psd, g in ok.groupby("psd"):
        paper = PAPER_POROSITY.get(psd)
        need = ["solid_volume", "cross_section_area", "porosity_final", "porosity_nominal_final",
                "porosity_nominal_initial", "compact_height", "compact_radius"]
        if paper is None or any(c not in g or g[c].isna().all() for c in need):
            continue  # jobs measured before these columns existed
        v = float(g["solid_volume"].mean())
        area = float(g["cross_section_area"].mean())
        n = int(g["n_particles"].iloc[0])
        # the height of a cylinder of the die's cross-section holding v at porosity p
        height = {k: 1e3 * v / (area * (1.0 - p / 100.0)) for k, p in zip(
            ("initial", "final"), paper, strict=True)}
        solid8 = 100.0 - float(g["porosity_nominal_final"].mean())
        union8 = 100.0 - float(g["porosity_final"].mean())
        parts = [f"{psd}: {n} spheres of {1e9 * v:.0f} mm³ in all; the die's cross-section is "
                 f"{1e6 * area:.1f} mm². At the 8 mm gap their summed volume is {solid8:.1f} % "
                 f"of the cavity: the paper's {paper[1]} % there would need the overlaps to "
                 f"take {100.0 * (1.0 - (100.0 - paper[1]) / solid8):.0f} % of the spheres' "
                 f"volume; we measure {100.0 * (1.0 - union8 / solid8):.1f} % (porosity with "
                 f"overlaps counted once {100.0 - union8:.1f} %). The paper's {paper[0]} % and "
                 f"{paper[1]} % are, in the die's cross-section, beds {height['initial']:.1f} mm "
                 f"and {height['final']:.1f} mm high (ratio "
                 f"{height['initial'] / height['final']:.3f})."]
        bed = 1e3 * v / (area * (1.0 - g["porosity_nominal_initial"] / 100.0))
        parts.append(f"Ours: the poured bed is {bed.min():.1f}–{bed.max():.1f} mm high, the "
                     f"ejected compact {1e3 * g['compact_height'].min():.1f}–"
                     f"{1e3 * g['compact_height'].max():.1f} mm high with a radius of "
                     f"{1e3 * g['compact_radius'].min():.2f}–"
                     f"{1e3 * g['compact_radius'].max():.2f} mm (a circle of the die's area: "
                     f"{1e3 * math.sqrt(area / math.pi):.2f} mm).")
        t = table[table["psd"] == psd]
        for which, ref in zip(("initial", "final"), paper, strict=True):
            cand = t[[POROSITIES[c][3] == which for c in t["definition"]]]
            if cand.empty:
                continue
            best = cand.loc[cand["ours − paper"].abs().idxmin()]
            fits = abs(best["ours − paper"]) <= POROSITY_FIT_POINTS
            parts.append(
                f"Closest to the paper's {'initial' if which == 'initial' else 'final'} "
                f"{ref} %: {best['definition']} ({best['state']}, {best['solid']} in "
                f"{best['volume']}), {best['all models']:.1f} % "
                f"({best['ours − paper']:+.1f} points): "
                + ("it fits (within " if fits else "no definition fits (none within ")
                + f"{POROSITY_FIT_POINTS:g} points).")
        out.append(" ".join(parts))
    return out


def porosity_section(ok: pd.DataFrame) -> str:
    head = "<h2>Porosity, every definition, next to the paper's</h2>"
    frame = porosity_table(ok) if len(ok) else pd.DataFrame()
    if frame.empty:
        return head + "<p>No finished jobs.</p>"
    fmt = {c: "{:.1f}" for c in frame.columns
           if c not in ("psd", "definition", "state", "volume", "solid")}
    return (head + "<p>Percent, mean over the finished jobs (every setup present; the "
            "paper's numbers are for setup 16, §3.4: "
            + ", ".join(f"{k} {a} → {b} %" for k, (a, b) in PAPER_POROSITY.items())
            + "). <i>union</i>: the spheres' union volume inside the volume (overlaps "
            "counted once, what pokes through a punch face or the die wall cut off); "
            "<i>sphere volumes</i>: their summed volume, as a porosity from mass and "
            "density is. The ejected compact's envelope is the cylinder measured from its "
            "particles (height and radius); the retraction row is the compact's spheres in "
            "the die up to the 16 mm retraction gap. Each definition is compared with the "
            "paper's initial number when it describes the bed before compaction, with its "
            "final one otherwise.</p>" + html_table(frame, fmt)
            + "".join(f"<p>{escape(t)}</p>" for t in porosity_arithmetic(ok, frame)))
