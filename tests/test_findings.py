"""The paper's findings per simulator, the two questions and the figures, on constructed
job tables whose answers are known by construction (no simulator, no job directories)."""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pytest

from comparison.config.sections import Margins
from comparison.report.data import FACTORS, single_simulator_levels
from comparison.report.figures import figure_factor, figure_models
from comparison.report.findings import paper_findings
from comparison.report.stats import (
    equivalence_table,
    laws_within_simulator,
    same_law_across_simulators,
)

RAYLEIGH = {1: 5.0, 2: 10.0, 3: 15.0, 4: 20.0, 5: 25.0, 6: 30.0}
TOLERANCE = {7: 1e-6, 2: 1e-5, 8: 1e-4, 9: 1e-3}
SPEED = {13: 0.005, 14: 0.01, 15: 0.05, 16: 0.1, 2: 0.2, 17: 0.5}


def _row(setup, law, sim, seed, force, elim, cost, psd="MP"):
    return {"job_id": f"{setup}{law}{sim}{seed}{psd}", "setup": setup, "psd": psd, "law": law,
            "simulator": sim, "seed": seed, "model": f"{law}/{sim}",
            "rayleigh_percent": RAYLEIGH.get(setup, 10.0),
            "tolerance": TOLERANCE.get(setup, 1e-5),
            "tolerance_mm": 1000.0 * TOLERANCE.get(setup, 1e-5),
            "punch_speed": SPEED.get(setup, 0.2), "max_punch_force": force,
            "eliminated_contacts_percent": elim, "wall_time": cost, "porosity_final": 20.0,
            "stable": True, "status": "ok", "creation": "shared"}


def paperlike(sims=("liggghts", "yade"), seeds=(1, 2)) -> pd.DataFrame:
    """Every trend of the paper built in: a force flat to 15 % Rayleigh then falling, rising
    with the tolerance (mostly from 0.1 to 1 mm), independent of the speed; cost falling
    with each factor; SJKR 300 N above SJKR2 ≈ linear; SJKR's eliminated contacts 4 %,
    lowest at 0.1 m/s."""
    law_force = {"sjkr": 300.0, "sjkr2": 0.0, "linear": 50.0}
    law_elim = {"sjkr": 4.0, "sjkr2": 1.0, "linear": 0.8}
    rows = []
    rng = np.random.default_rng(3)
    for sim, law, seed in itertools.product(sims, law_force, seeds):
        noise = lambda: float(rng.normal(0.0, 1.0))  # noqa: E731
        for s, pct in RAYLEIGH.items():
            force = 3000.0 - (0.0 if pct <= 15 else 40.0 * (pct - 15))
            rows.append(_row(s, law, sim, seed, force + law_force[law] + noise(),
                             law_elim[law] + 0.01 * (seed + s % 3), 15.0 / pct))
        for s in TOLERANCE:
            if s == 2:
                continue
            bump = {7: -10.0, 8: 10.0, 9: 400.0}[s]
            rows.append(_row(s, law, sim, seed, 3000.0 + bump + law_force[law] + noise(),
                             law_elim[law], {7: 9.0, 8: 1.4, 9: 1.3}[s]))
        for s, v in SPEED.items():
            if s == 2:
                continue
            elim = law_elim[law] + (-0.5 if (law == "sjkr" and s == 16) else
                                    0.3 * ((s * 7) % 3))
            rows.append(_row(s, law, sim, seed, 3000.0 + law_force[law]
                             + 30.0 * (-1) ** s + noise(), elim, 0.3 / v))
    return pd.DataFrame(rows)


def _by(findings, sim):
    """statement's first words (up to the colon, and "cost"/"force" for §3.4) -> finding."""
    out = {}
    for f in findings:
        if f.simulator == sim:
            key = f.statement.split(":")[0]
            if key == "§3.4":
                key += " " + f.statement.split(": ")[1].split()[0]  # max, cost, porosity
            out.setdefault(key, f)
    return out


@pytest.mark.parametrize("sim", ["liggghts", "yade"])
def test_every_paper_trend_built_in_is_found(sim):
    found = _by(paper_findings(paperlike()), sim)
    for key in ("Fig. 5a", "Fig. 5b", "Fig. 5c", "Fig. 6a", "Fig. 6c", "§3.2", "Fig. 7a",
                "Fig. 7b", "Fig. 7c"):
        assert found[key].verdict == "agree", (key, found[key].evidence)
    assert "sjkr/MP" in found["Fig. 5a"].evidence and "10→" in found["Fig. 5a"].evidence


def test_trends_against_the_paper_are_found():
    df = paperlike()
    ts = df["setup"].isin(RAYLEIGH) & (df["rayleigh_percent"] > 15)
    df.loc[ts, "max_punch_force"] += 2000.0  # rises beyond 15 %: not the paper's fall
    sp = df["setup"].isin([13, 14, 15, 16, 17])
    df.loc[sp, "max_punch_force"] += 500.0 * np.log10(df.loc[sp, "punch_speed"])  # a trend
    df.loc[df["setup"] == 9, "max_punch_force"] -= 800.0  # 1 mm lower, not higher
    found = _by(paper_findings(df), "yade")
    assert found["Fig. 5a"].verdict == "disagree"
    assert found["Fig. 7a"].verdict == "disagree" and "p = " in found["Fig. 7a"].evidence
    assert found["Fig. 6a"].verdict == "disagree"


def test_law_findings_and_the_papers_pairing():
    df = paperlike()
    found = paper_findings(df)
    by = _by(found, "liggghts")
    assert by["Fig. 8a"].verdict == "agree"  # first Fig. 8a row: sjkr2 vs linear, 50 N
    pairing = [f for f in found if "pairing" in f.statement]
    assert {f.simulator for f in pairing} == {"sjkr2/liggghts vs linear/yade",
                                              "sjkr2/yade vs linear/liggghts"}
    df.loc[(df["law"] == "linear") & (df["simulator"] == "yade"), "max_punch_force"] += 400.0
    pairing = {f.simulator: f for f in paper_findings(df) if "pairing" in f.statement}
    assert pairing["sjkr2/liggghts vs linear/yade"].verdict == "disagree"
    assert "-45" in pairing["sjkr2/liggghts vs linear/yade"].evidence  # 0 − (50 + 400)...


def test_a_factor_run_in_one_simulator_is_not_testable_there():
    df = paperlike()
    df = df[~((df["simulator"] == "yade") & df["setup"].isin([2, 13, 14, 15]))]
    found = _by(paper_findings(df), "yade")
    assert found["Fig. 7a"].verdict == "not testable"
    assert "finished: 2" in found["Fig. 7a"].evidence  # setups 16 and 17
    assert _by(paper_findings(df), "liggghts")["Fig. 7a"].verdict == "agree"
    only = single_simulator_levels(df, "punch_speed")
    assert only == {"MP": ["setup 2 (liggghts)", "setup 13 (liggghts)",
                           "setup 14 (liggghts)", "setup 15 (liggghts)"]}


def test_psd_order_findings():
    rows = []
    for psd, force, cost in (("MP", 3000.0, 100.0), ("UD", 2500.0, 300.0),
                             ("ND", 2000.0, 200.0)):
        for law, seed in itertools.product(("sjkr", "linear"), (1, 2)):
            rows.append(_row(17, law, "liggghts", seed, force + seed, 1.0, cost + seed,
                             psd=psd))
    found = _by(paper_findings(pd.DataFrame(rows)), "liggghts")
    assert found["§3.4 max"].verdict == "agree"
    assert "sjkr: MP 3002, UD 2502, ND 2002 N" in found["§3.4 max"].evidence
    assert found["§3.4 cost"].verdict == "agree"
    swapped = pd.DataFrame(rows)
    swapped.loc[swapped["psd"] == "ND", "max_punch_force"] = 2600.0
    assert _by(paper_findings(swapped), "liggghts")["§3.4 max"].verdict == "disagree"


def test_question_a_is_yade_minus_liggghts_and_b_is_within_a_code():
    rows = [_row(17, law, sim, seed, 1000.0 + (100.0 if sim == "yade" else 0.0)
                 + (500.0 if law == "sjkr" else 0.0) + seed, 1.0, 10.0)
            for law, sim, seed in itertools.product(("sjkr", "linear"), ("liggghts", "yade"),
                                                    (1, 2, 3))]
    eq = equivalence_table(pd.DataFrame(rows), Margins())
    a = same_law_across_simulators(eq).set_index("law")
    # YADE 100 N above LIGGGHTS: 9.5 % of linear's ~1050 N, 6.5 % of sjkr's ~1550 N
    assert a.loc["linear", "max_punch_force"].startswith("different: +100 [+100, +100] N")
    assert a.loc["sjkr", "max_punch_force"].startswith("different: +100")
    assert a.loc["sjkr", "eliminated_contacts_percent"].startswith("equivalent: +0 ")
    b = laws_within_simulator(eq)
    assert set(b["simulator"]) == {"liggghts", "yade"}
    assert (b["laws"] == "linear − sjkr").all()
    assert b["max_punch_force"].str.startswith("different: -500").all()


def test_factor_figure_draws_each_factor_and_skips_a_single_level(tmp_path):
    df = paperlike()
    for factor in FACTORS:
        assert figure_factor(df, factor, tmp_path / f"{factor}.png")
        assert (tmp_path / f"{factor}.png").stat().st_size > 10_000
    assert not figure_factor(df[df["setup"] == 17], "punch_speed", tmp_path / "x.png")
    assert figure_models(df, tmp_path / "m.png")
